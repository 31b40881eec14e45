//! `harness study`: runs parts of the reproduction study (agglomerate_tools::study) and writes
//! the figures and a Markdown summary of the numbers into one folder.

use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use agglomerate_fmu::model::Params;
use agglomerate_fmu::structure::StructureKind;
use agglomerate_tools::study::{run_ensemble, run_part_on, takes_structure, Part};

/// The published parameters with the `--set NAME=VALUE` overrides applied (FMU names of the
/// Real parameters, and `seed`).
pub fn study_params(sets: &[(String, String)]) -> Result<Params, String> {
    use agglomerate_fmu::fmi::variables::{by_name, Binding};
    let mut params = Params::default();
    for (name, value) in sets {
        let number = || {
            value
                .trim()
                .parse::<f64>()
                .map_err(|_| format!("--set {name}={value}: not a number"))
        };
        match by_name(name).map(|v| v.binding) {
            Some(Binding::RealParam { set, .. }) => set(&mut params, number()?),
            Some(Binding::Seed) => {
                params.seed = value
                    .trim()
                    .parse()
                    .map_err(|_| format!("--set seed={value}: not a non-negative integer"))?
            }
            _ => {
                return Err(format!(
                    "--set {name}: not a Real model parameter of the FMU (nor seed); the study \
                     takes the model parameters only"
                ))
            }
        }
    }
    Ok(params)
}

/// Runs `parts` with the published parameters (changed by `sets`) into `out`; writes
/// `out/summary.md`. `seeds` (A, B) replaces the ensemble's default seeds by A..=B;
/// `structure` (a file path or a built-in name) replaces the built-in structures of the parts
/// that take one ([`takes_structure`]); any other part given with it is refused before a run.
pub fn run(
    parts: &[Part],
    out: &Path,
    seeds: Option<(u64, u64)>,
    sets: &[(String, String)],
    structure: Option<&str>,
) -> ExitCode {
    let params = match study_params(sets) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("harness study: {e}");
            return ExitCode::FAILURE;
        }
    };
    let kind = match structure.map(|s| StructureKind::parse(s, None)).transpose() {
        Ok(k) => k,
        Err(e) => {
            eprintln!("harness study: --structure: {e}");
            return ExitCode::FAILURE;
        }
    };
    if kind.is_some() {
        if let Some(part) = parts.iter().find(|p| !takes_structure(**p)) {
            eprintln!(
                "harness study: the {part:?} part does not take --structure (only compression, \
                 rate and breakage do)"
            );
            return ExitCode::FAILURE;
        }
    }
    let mut summary = String::from(
        "# Study summary\n\nWritten by `harness study`; published parameters (SPEC.md section 1).\n",
    );
    for (name, value) in sets {
        summary.push_str(&format!("Changed: {name} = {value}.\n"));
    }
    if let Some(s) = structure {
        summary.push_str(&format!("Structure: {s}.\n"));
    }
    for &part in parts {
        let start = Instant::now();
        eprintln!("study: running {part:?} ...");
        let mut progress = |line: &str| eprintln!("study: {line}");
        let result = match (part, seeds) {
            (Part::Ensemble, Some((a, b))) => {
                run_ensemble(&params, &(a..=b).collect::<Vec<_>>(), out, &mut progress)
            }
            _ => run_part_on(part, &params, kind.as_ref(), out, &mut progress),
        };
        match result {
            Ok(md) => {
                let secs = start.elapsed().as_secs_f64();
                eprintln!("study: {part:?} finished in {secs:.1} s");
                println!("\n## {part:?}\n\n{md}");
                summary.push_str(&format!("\n## {part:?}\n\n{md}"));
            }
            Err(e) => {
                eprintln!("harness study: error in {part:?}: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    let path = out.join("summary.md");
    if let Err(e) = std::fs::write(&path, summary) {
        eprintln!("harness study: cannot write {}: {e}", path.display());
        return ExitCode::FAILURE;
    }
    eprintln!("study: figures and summary.md in {}", out.display());
    ExitCode::SUCCESS
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(pairs: &[(&str, &str)]) -> Result<Params, String> {
        let v: Vec<(String, String)> = pairs
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect();
        study_params(&v)
    }

    /// `--structure` with a part that refuses it stops before any part runs: the
    /// compression part listed first (which takes the file) writes no figure. Catches a
    /// check made part by part, which would run compression and fail only at calibration.
    #[test]
    fn structure_refused_before_any_part_runs() {
        let dir = std::env::temp_dir().join(format!("agg-harness-study-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("doublet.csv");
        std::fs::write(&file, "0,0,-2.125e-3\n0,0,2.125e-3\n").unwrap();
        let out = dir.join("out");
        let code = run(
            &[Part::Compression, Part::Calibration],
            &out,
            None,
            &[],
            Some(file.to_str().unwrap()),
        );
        assert_eq!(code, ExitCode::FAILURE);
        assert!(!out.join("force_displacement.svg").exists());
        assert!(!out.join("summary.md").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The FMU names reach the right fields; a name that is not a Real model parameter (an
    /// output, the structure string, a typo) and a malformed number are refused.
    #[test]
    fn set_overrides_the_named_parameter() {
        let p = set(&[("platen_friction", "0.1"), ("seed", "7")]).unwrap();
        assert_eq!(p.platen_friction, 0.1);
        assert_eq!(p.seed, 7);
        assert_eq!(p.particle_friction, Params::default().particle_friction);
        let p = set(&[("bond_youngs_modulus", "1.2e8")]).unwrap();
        assert_eq!(p.bond_youngs_modulus_pa, 1.2e8);
        for bad in [
            ("reaction_force", "1"),
            ("structure", "doublet"),
            ("platen_fricton", "0.1"),
        ] {
            assert!(set(&[bad]).unwrap_err().contains(bad.0));
        }
        assert!(set(&[("platen_friction", "x")])
            .unwrap_err()
            .contains("not a number"));
    }
}
