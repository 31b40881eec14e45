//! The files of the FMU's `resources/` folder: the built-in structures as CSV files (with
//! their explicit bond lists, so a copied file reproduces the built-in agglomerate exactly)
//! and a `README.txt` describing the structure file format.
//!
//! Owns: the contents of those files. Writing them to disk is `src/bin/write_resources.rs`.

use crate::model::Params;
use crate::structure::{write_structure_csv, StructureError, StructureKind};

/// The built-in structures written to `resources/` (file stem = the `structure` name).
pub const BUILT_IN: [(&str, StructureKind); 3] = [
    ("cubic_tetrahedral", StructureKind::CubicTetrahedral),
    ("spherical_random", StructureKind::SphericalRandom),
    ("doublet", StructureKind::Doublet),
];

/// `(file name, contents)` of every resource file, built with `params` (the defaults for the
/// packaged FMU).
pub fn resource_files(params: &Params) -> Result<Vec<(String, String)>, StructureError> {
    let mut files = Vec::new();
    for (name, kind) in BUILT_IN {
        let s = kind.build(params)?;
        let bonds = s.bond_pairs(params.bond_contact_radius_m)?;
        let mut text = String::new();
        text.push_str(&format!(
            "# built-in structure `{name}` of agglomerate_fmu {} with the default parameters \
             (particle_radius = {} m, seed = {}); {} particles, {} bonds.\n\
             # To use it as a template, copy and edit it, then set the FMU parameter `structure` \
             to the path of the copy.\n",
            env!("CARGO_PKG_VERSION"),
            params.particle_radius_m,
            params.seed,
            s.len(),
            bonds.len()
        ));
        text.push_str(&write_structure_csv(&s, Some(&bonds)));
        files.push((format!("{name}.csv"), text));
    }
    files.push(("README.txt".to_string(), readme()));
    Ok(files)
}

/// `resources/README.txt`.
pub fn readme() -> String {
    "AgglomerateCompression FMU: structure files\n\
     ===========================================\n\
     \n\
     The parameter `structure` is one of the built-in names (cubic_tetrahedral,\n\
     spherical_random, doublet, diamond_block_N: the cube's lattice with N = 1 ... 50\n\
     cells per edge) or the path of a CSV structure file. Relative paths are\n\
     resolved against this resources/ folder; absolute paths are used as they are.\n\
     \n\
     The .csv files in this folder are the built-in structures with the default parameters,\n\
     written in the structure file format; copy one as a starting point for your own.\n\
     \n\
     Format (UTF-8 text, one record per line, SI units):\n\
     \n\
     # a comment: lines starting with '#' and blank lines are ignored\n\
     x,y,z,radius          optional header line: `x,y,z` or `x,y,z,radius`\n\
     0.0,0.0,-2.125e-3     a particle: centre x,y,z in m (radius = the particle_radius\n\
     \x20                     parameter)\n\
     0.0,0.0,2.125e-3,2e-3 a particle with its own radius in m\n\
     bond,0,1              optional: an explicit bond between particles 0 and 1\n\
     \x20                     (0-based indices of the particle rows, in file order)\n\
     \n\
     Without any `bond` row, every pair of particles whose centre distance is at most twice\n\
     the bonding contact radius is bonded (parameter bond_contact_radius; 0 = 2.15e-3 m for\n\
     structure files). Particles must not overlap. The platens are placed touching the\n\
     lowest and the highest particle; the top platen moves along -z.\n\
     \n\
     Errors in a file are reported through the FMU's logger (category logStatusError) with\n\
     the file name and line number when fmi2ExitInitializationMode builds the model.\n"
        .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::World;

    /// Every CSV reproduces its built-in structure (same particles, same bonds, same forces).
    #[test]
    fn csv_files_reproduce_the_built_in_structures() {
        let params = Params::default();
        let files = resource_files(&params).unwrap();
        let dir = std::env::temp_dir().join(format!("agglo_res_test_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (name, text) in &files {
            std::fs::write(dir.join(name), text).unwrap();
        }
        for (name, kind) in BUILT_IN {
            let from_file = StructureKind::parse(&format!("{name}.csv"), Some(&dir))
                .unwrap()
                .build(&params)
                .unwrap();
            let built_in = kind.build(&params).unwrap();
            assert_eq!(from_file.centres_m, built_in.centres_m, "{name}");
            assert_eq!(from_file.radii_m, built_in.radii_m, "{name}");
            let a = World::new(&params, &from_file).unwrap().observables();
            let b = World::new(&params, &built_in).unwrap().observables();
            assert_eq!(a.intact_bonds, b.intact_bonds, "{name}");
            assert_eq!(a, b, "{name}");
        }
        assert!(files.iter().any(|(n, _)| n == "README.txt"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
