//! The one rule for every path parameter (`structure` files, `vtk_output_dir`): an absolute
//! path is used as given; a relative one is taken relative to the current working directory
//! first, then to the FMU's `resources/` folder (where the shipped structure files are).
//! When the path exists in both places the working directory wins, with a warning (a
//! user's own `doublet.csv` is never silently replaced by the shipped one); when it exists
//! in neither, the working-directory path is used (a file then fails to read under that
//! name, a folder is created there). The resolved absolute path is logged by the caller.

use std::path::{Path, PathBuf};

/// Where a path parameter was found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Resolved {
    /// The absolute path to use.
    pub path: PathBuf,
    /// A warning for the user (the path exists in both places), if any.
    pub warning: Option<String>,
}

/// Resolves `value` of parameter `name` by the rule of this module. `cwd` is the current
/// working directory (absolute), `resources` the FMU's resources folder if known.
pub fn resolve(name: &str, value: &str, cwd: &Path, resources: Option<&Path>) -> Resolved {
    let given = PathBuf::from(value);
    if given.is_absolute() {
        return Resolved {
            path: given,
            warning: None,
        };
    }
    let in_cwd = cwd.join(&given);
    let in_resources = resources.map(|r| r.join(&given));
    let path = match &in_resources {
        Some(r) if !in_cwd.exists() && r.exists() => r.clone(),
        _ => in_cwd.clone(),
    };
    let warning = match &in_resources {
        Some(r) if in_cwd.exists() && r.exists() => Some(format!(
            "{name} = \"{value}\" exists both in the working directory ({}) and in the FMU's \
             resources ({}); using the one in the working directory",
            in_cwd.display(),
            r.display()
        )),
        _ => None,
    };
    Resolved { path, warning }
}

/// The current working directory, or an error message naming the parameter.
pub fn current_dir(name: &str) -> Result<PathBuf, String> {
    std::env::current_dir().map_err(|e| {
        format!("{name}: cannot determine the current working directory to resolve it: {e}")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Removes a test's folders when it goes out of scope (also when the test fails).
    struct Cleanup(PathBuf);

    impl Drop for Cleanup {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// Two fresh folders, "cwd" and "resources", under the system temp folder, removed
    /// again when the returned `Cleanup` is dropped.
    fn folders(tag: &str) -> (PathBuf, PathBuf, Cleanup) {
        let base = std::env::temp_dir().join(format!("agglo_paths_{tag}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        let (cwd, res) = (base.join("cwd"), base.join("resources"));
        std::fs::create_dir_all(&cwd).unwrap();
        std::fs::create_dir_all(&res).unwrap();
        (cwd, res, Cleanup(base))
    }

    #[test]
    fn a_file_only_in_the_working_directory() {
        let (cwd, res, _cleanup) = folders("cwd_only");
        std::fs::write(cwd.join("chain5.csv"), "x").unwrap();
        let r = resolve("structure", "chain5.csv", &cwd, Some(&res));
        assert_eq!(r.path, cwd.join("chain5.csv"));
        assert_eq!(r.warning, None);
    }

    #[test]
    fn a_shipped_file_only_in_resources() {
        let (cwd, res, _cleanup) = folders("res_only");
        std::fs::write(res.join("doublet.csv"), "x").unwrap();
        let r = resolve("structure", "doublet.csv", &cwd, Some(&res));
        assert_eq!(r.path, res.join("doublet.csv"));
        assert_eq!(r.warning, None);
    }

    #[test]
    fn the_users_own_file_wins_over_the_shipped_one_with_a_warning() {
        let (cwd, res, _cleanup) = folders("both");
        std::fs::write(cwd.join("doublet.csv"), "mine").unwrap();
        std::fs::write(res.join("doublet.csv"), "shipped").unwrap();
        let r = resolve("structure", "doublet.csv", &cwd, Some(&res));
        assert_eq!(r.path, cwd.join("doublet.csv"));
        let w = r.warning.unwrap();
        assert!(
            w.contains("structure = \"doublet.csv\"") && w.contains("both"),
            "{w}"
        );
        assert!(w.contains(&cwd.display().to_string()), "{w}");
        assert!(w.contains(&res.display().to_string()), "{w}");
    }

    #[test]
    fn nowhere_means_the_working_directory() {
        let (cwd, res, _cleanup) = folders("none");
        let r = resolve("vtk_output_dir", "out/vtk", &cwd, Some(&res));
        assert_eq!(r.path, cwd.join("out/vtk"));
        assert_eq!(r.warning, None);
        // Without a resources folder (no fmuResourceLocation) as well.
        let r = resolve("structure", "sub/a.csv", &cwd, None);
        assert_eq!(r.path, cwd.join("sub/a.csv"));
    }

    #[test]
    fn a_folder_follows_the_same_rule() {
        let (cwd, res, _cleanup) = folders("dir");
        std::fs::create_dir_all(res.join("frames")).unwrap();
        let r = resolve("vtk_output_dir", "frames", &cwd, Some(&res));
        assert_eq!(r.path, res.join("frames"));
        std::fs::create_dir_all(cwd.join("frames")).unwrap();
        let r = resolve("vtk_output_dir", "frames", &cwd, Some(&res));
        assert_eq!(r.path, cwd.join("frames"));
        assert!(r.warning.is_some());
    }

    #[test]
    fn an_absolute_path_is_used_as_given() {
        let (cwd, res, _cleanup) = folders("abs");
        let abs = res.join("doublet.csv");
        let r = resolve("structure", abs.to_str().unwrap(), &cwd, Some(&res));
        assert_eq!(r.path, abs);
        assert_eq!(r.warning, None);
    }
}
