//! Clear, typed errors (with the offending value) for bad parameters and structures.

use agglomerate_fmu::model::{ModelError, Params, PlatenPath, World};
use agglomerate_fmu::structure::{doublet, Structure, StructureError, StructureKind};
use nalgebra::Vector3;

fn build(p: &Params) -> Result<World, ModelError> {
    World::new(
        p,
        &StructureKind::Doublet.build(&Params::default()).unwrap(),
    )
}

#[test]
fn invalid_parameters_are_named() {
    let cases: Vec<(Params, &str)> = vec![
        (
            Params {
                particle_youngs_modulus_pa: 0.0,
                ..Params::default()
            },
            "particle_youngs_modulus",
        ),
        (
            Params {
                bond_youngs_modulus_pa: -5.0,
                ..Params::default()
            },
            "bond_youngs_modulus",
        ),
        (
            Params {
                particle_radius_m: -2e-3,
                ..Params::default()
            },
            "particle_radius",
        ),
        (
            Params {
                particle_density_kg_m3: 0.0,
                ..Params::default()
            },
            "particle_density",
        ),
        (
            Params {
                platen_poisson_ratio: 0.7,
                ..Params::default()
            },
            "platen_poisson_ratio",
        ),
        (
            Params {
                particle_restitution: 1.2,
                ..Params::default()
            },
            "particle_restitution",
        ),
        (
            Params {
                bond_shear_strength_pa: f64::NAN,
                ..Params::default()
            },
            "bond_shear_strength",
        ),
    ];
    for (p, name) in cases {
        match build(&p) {
            Err(ModelError::Param(e)) => {
                assert_eq!(e.name, name);
                let msg = e.to_string();
                assert!(msg.contains(name), "{msg}");
            }
            other => panic!("{name}: expected a parameter error, got {other:?}"),
        }
    }
}

#[test]
fn time_step_above_critical_is_refused_with_both_values() {
    let w = build(&Params::default()).unwrap();
    let critical = w.critical_steps().critical_s();
    assert!((w.time_step_s() - 0.2 * critical).abs() < 1e-18);
    let p = Params {
        time_step_s: 1.5 * critical,
        ..Params::default()
    };
    match build(&p) {
        Err(e @ ModelError::TimeStepTooLarge { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains(&format!("{:e}", 1.5 * critical)), "{msg}");
            assert!(msg.contains(&format!("{critical:e}")), "{msg}");
        }
        other => panic!("expected TimeStepTooLarge, got {other:?}"),
    }
    // A user step just below the critical one is accepted and used.
    let p = Params {
        time_step_s: 0.9 * critical,
        ..Params::default()
    };
    assert_eq!(build(&p).unwrap().time_step_s(), 0.9 * critical);
}

/// A structure without bonds is accepted with one warning (its particles interact by
/// contact only); overlapping particles are refused.
#[test]
fn structure_without_bonds_warns_and_overlaps_are_refused() {
    let p = Params {
        bond_contact_radius_m: 1e-3,
        ..Params::default()
    };
    let s = StructureKind::Doublet.build(&p).unwrap();
    let mut w = World::new(&p, &s).unwrap();
    assert_eq!(w.bonds().len(), 0);
    let warnings = w.take_warnings();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains("no bonds"), "{warnings:?}");
    assert!(w.take_warnings().is_empty(), "drained");
    let overlapping = Structure {
        name: "overlap".into(),
        centres_m: vec![Vector3::zeros(), Vector3::new(3e-3, 0.0, 0.0)],
        radii_m: vec![2e-3; 2],
        bonds: None,
        default_contact_radius_m: 2e-3,
    };
    match World::new(&Params::default(), &overlapping) {
        Err(ModelError::Structure(e @ StructureError::Overlap { .. })) => {
            assert!(e.to_string().contains("overlap"));
        }
        other => panic!("expected an overlap error, got {other:?}"),
    }
}

#[test]
fn bad_advance_inputs_are_refused() {
    let mut w = World::new(&Params::default(), &doublet(2e-3, 0.25e-3)).unwrap();
    let ok = PlatenPath::LinearTo {
        displacement_m: 1e-6,
    };
    assert!(w.advance(0.0, &ok).is_err());
    assert!(w.advance(-1e-3, &ok).is_err());
    assert!(w.advance(f64::NAN, &ok).is_err());
    for bad in [f64::NAN, f64::INFINITY, -1e-6] {
        let e = w
            .advance(
                1e-3,
                &PlatenPath::LinearTo {
                    displacement_m: bad,
                },
            )
            .unwrap_err();
        assert!(e.to_string().contains("platen_displacement"), "{e}");
    }
    assert_eq!(w.time_s(), 0.0);
    // A sudden jump (1 mm in 1 ms = 1 m/s, above the 0.5 m/s default limit) is refused
    // before anything moves; the same change over a longer step is accepted.
    let jump = PlatenPath::LinearTo {
        displacement_m: 1e-3,
    };
    match w.advance(1e-3, &jump) {
        Err(e @ ModelError::PlatenTooFast { .. }) => {
            assert!(e.to_string().contains("max_platen_speed"), "{e}")
        }
        other => panic!("expected PlatenTooFast, got {other:?}"),
    }
    let taylor = PlatenPath::Taylor {
        displacement_m: 0.0,
        velocity_m_s: 0.0,
        acceleration_m_s2: 2e3,
    };
    assert!(matches!(
        w.advance(1e-3, &taylor),
        Err(ModelError::PlatenTooFast { .. })
    ));
    assert_eq!((w.time_s(), w.steps()), (0.0, 0));
    w.advance(1e-3, &ok).unwrap();
    assert!((w.time_s() - 1e-3).abs() < 1e-18);
}

#[test]
fn structure_file_errors_name_file_and_line() {
    let dir = std::env::temp_dir().join(format!("agg-structure-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.csv");
    std::fs::write(&path, "# a comment\nx,y,z\n0,0,0\n0,0,4.25e-3\n0,zero,1\n").unwrap();
    let kind = StructureKind::parse("bad.csv", Some(&dir)).unwrap();
    let e = kind.build(&Params::default()).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("bad.csv:5") && msg.contains("zero"), "{msg}");
    let missing = StructureKind::parse("missing.csv", Some(&dir)).unwrap();
    assert!(matches!(
        missing.build(&Params::default()),
        Err(StructureError::Io { .. })
    ));
    std::fs::write(&path, "0,0,0\n0,0,4.25e-3\nbond,0,1\n").unwrap();
    let s = kind.build(&Params::default()).unwrap();
    assert_eq!(s.bonds, Some(vec![(0, 1)]));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn overlap_in_a_file_names_both_lines() {
    let dir = std::env::temp_dir().join(format!("agg-overlap-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("overlap.csv");
    std::fs::write(&path, "# two overlapping\n0,0,0\n\n0,0,3e-3\n").unwrap();
    let e = StructureKind::parse("overlap.csv", Some(&dir))
        .unwrap()
        .build(&Params::default())
        .unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("overlap.csv:4") && msg.contains("line 2") && msg.contains("overlaps"),
        "{msg}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
