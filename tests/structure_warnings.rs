//! Structures that are accepted with a warning (no bonds, particles without a bond, several
//! clusters), the Hertz range warning while stepping, and structure-file errors that name
//! the line (issue 9, defect 8). Warnings are read through `World::take_warnings`, the
//! channel the FMU logs at warning level.

use agglomerate_fmu::model::{Params, PlatenPath, World, HERTZ_OVERLAP_WARNING_FRACTION};
use agglomerate_fmu::structure::{cubic_tetrahedral, parse_structure_csv, Structure};
use nalgebra::Vector3;

/// The reference cube plus the four corners of its bounding block that SPEC.md section 7
/// removes (they have no neighbour at 4.25 mm): 95 particles, 4 of them without a bond.
#[test]
fn loose_corners_are_named_and_counted_as_clusters() {
    let cube = cubic_tetrahedral(2e-3);
    // Lattice constant a = 4 x 4.25 mm / sqrt(3); the block spans [-a, a]^3 about its centre.
    let a = 4.0 * 4.25e-3 / 3f64.sqrt();
    let mut s = cube.clone();
    for corner in 0..8 {
        let c = Vector3::new(
            if corner & 1 == 0 { -a } else { a },
            if corner & 2 == 0 { -a } else { a },
            if corner & 4 == 0 { -a } else { a },
        );
        if cube.centres_m.iter().all(|p| (p - c).norm() > 1e-9) {
            s.centres_m.push(c);
            s.radii_m.push(2e-3);
        }
    }
    assert_eq!(s.len(), 95);
    let mut w = World::new(&Params::default(), &s).unwrap();
    let warnings = w.take_warnings();
    println!("{warnings:#?}");
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    assert!(
        warnings[0].contains("4 of 95 particles have no bond")
            && warnings[0].contains("indices: 91, 92, 93, 94"),
        "{warnings:?}"
    );
    assert!(warnings[1].contains("5 separate clusters"), "{warnings:?}");
    assert_eq!(w.observables().fragments, 5);
    // The reference cube itself is one agglomerate: no warning.
    let mut w = World::new(&Params::default(), &cube).unwrap();
    assert!(w.take_warnings().is_empty());
}

/// Two copies of the cube side by side (10 mm apart, far beyond the 4.3 mm bonding
/// distance): accepted, with a warning naming 2 clusters and no loose particle.
#[test]
fn two_clusters_are_accepted_with_a_warning() {
    let cube = cubic_tetrahedral(2e-3);
    let width = cube.centres_m.iter().map(|p| p.x).fold(0.0, f64::max) * 2.0;
    let mut s = cube.clone();
    s.name = "two_cubes".into();
    for (c, r) in cube.centres_m.iter().zip(&cube.radii_m) {
        s.centres_m.push(c + Vector3::new(width + 10e-3, 0.0, 0.0));
        s.radii_m.push(*r);
    }
    let mut w = World::new(&Params::default(), &s).unwrap();
    let warnings = w.take_warnings();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("two_cubes") && warnings[0].contains("2 separate clusters"),
        "{warnings:?}"
    );
    assert_eq!(w.bonds().len(), 2 * 128);
    assert_eq!(w.observables().fragments, 2);
}

/// Compresses `s` to `u_max` at 0.1 m/s in steps of 1 ms and returns all warnings raised
/// while stepping.
fn compress(s: &Structure, u_max: f64) -> Vec<String> {
    let mut w = World::new(&Params::default(), s).unwrap();
    w.take_warnings();
    let mut all = Vec::new();
    let steps = (u_max / 1e-4).round() as usize;
    for k in 1..=steps {
        w.advance(
            1e-3,
            &PlatenPath::LinearTo {
                displacement_m: u_max * k as f64 / steps as f64,
            },
        )
        .unwrap();
        all.extend(w.take_warnings());
    }
    all
}

/// An impossible compression warns once per run that Hertz is out of its range: two
/// unbonded spheres (r = 2 mm) stacked between the platens, compressed by 1 mm, share it
/// among three contacts in series; the particle-particle one (R* = r/2) takes the most,
/// about 0.42 mm (21 % of r) by the Hertz series u = 2 d_platen + d_pp. At 0.3 mm it is
/// about 0.13 mm (6 % < 10 %): no warning.
#[test]
fn hertz_range_warning_once_per_run() {
    assert_eq!(HERTZ_OVERLAP_WARNING_FRACTION, 0.1);
    let pair = Structure {
        name: "stack".into(),
        centres_m: vec![Vector3::zeros(), Vector3::new(0.0, 0.0, 4e-3)],
        radii_m: vec![2e-3; 2],
        bonds: Some(vec![]),
        default_contact_radius_m: 1e-3,
    };
    assert!(compress(&pair, 0.3e-3).is_empty());
    let warnings = compress(&pair, 1e-3);
    println!("{warnings:#?}");
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("particles 0 and 1")
            && warnings[0].contains("Hertz")
            && warnings[0].contains("more than 0.1)"),
        "{warnings:?}"
    );
    // One sphere alone between the platens: two platen contacts share 1 mm, 0.5 mm each
    // (25 % of r): the platen contact warns, naming the particle.
    let single = Structure {
        name: "single".into(),
        centres_m: vec![Vector3::zeros()],
        radii_m: vec![2e-3],
        bonds: Some(vec![]),
        default_contact_radius_m: 1e-3,
    };
    let warnings = compress(&single, 1e-3);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("particle 0 and the") && warnings[0].contains("platen"),
        "{warnings:?}"
    );
}

/// A duplicate bond in a structure file names its line and the line of the first one.
#[test]
fn duplicate_bond_names_both_lines() {
    let text = "x,y,z\n0,0,-2.125e-3\n0,0,2.125e-3\nbond,0,1\nbond,1,0\n";
    let e = parse_structure_csv(text, "dup.csv", 2e-3).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.starts_with("dup.csv:5:") && msg.contains("duplicates the bond on line 4"),
        "{msg}"
    );
}
