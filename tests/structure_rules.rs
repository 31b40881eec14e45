//! The rules of `src/structure` that no physics test reaches: how a structure name is
//! parsed, where a structure file's errors point, the overlap test at any particle size,
//! the checks of an explicit bond list, the cap on the bonds of the contact-radius rule, the
//! loose-particle warning at its naming limit, and the placement of the diamond block
//! (SPEC.md section 7). Expected values are typed from the documented rules or worked out
//! by hand in the comments.

use std::path::PathBuf;

use agglomerate_fmu::structure::{
    cubic_tetrahedral, diamond_block, parse_structure_csv, Structure, StructureError,
    StructureKind, StructureParams, MAX_BONDS_PER_PARTICLE,
};
use nalgebra::Vector3;

fn params() -> StructureParams {
    StructureParams {
        particle_radius_m: 2e-3,
        doublet_gap_m: 0.25e-3,
        seed: 1,
    }
}

/// Particles of radius `r` (m) at the given centres (m), no explicit bonds.
fn structure(centres: &[[f64; 3]], r: f64) -> Structure {
    Structure {
        name: "t".into(),
        centres_m: centres
            .iter()
            .map(|c| Vector3::new(c[0], c[1], c[2]))
            .collect(),
        radii_m: vec![r; centres.len()],
        bonds: None,
        default_contact_radius_m: r,
    }
}

/// A name with a path separator is a structure file even without an extension; a bare word
/// is not (it is an unknown built-in name).
#[test]
fn a_name_with_a_separator_is_a_file() {
    assert_eq!(
        StructureKind::parse("agglomerates/cube", None).unwrap(),
        StructureKind::File(PathBuf::from("agglomerates/cube"))
    );
    assert_eq!(
        StructureKind::parse("agglomerates\\cube", None).unwrap(),
        StructureKind::File(PathBuf::from("agglomerates\\cube"))
    );
    assert!(matches!(
        StructureKind::parse("agglomerates", None),
        Err(StructureError::UnknownName(_))
    ));
    // Relative names are resolved against the base folder, absolute ones are kept.
    let base = std::path::Path::new("/fmu/resources");
    assert_eq!(
        StructureKind::parse("sub/a.csv", Some(base)).unwrap(),
        StructureKind::File(PathBuf::from("/fmu/resources/sub/a.csv"))
    );
    assert_eq!(
        StructureKind::parse("/data/a.csv", Some(base)).unwrap(),
        StructureKind::File(PathBuf::from("/data/a.csv"))
    );
}

/// Writes `bytes` to a fresh file in the temporary folder and builds it as a structure.
fn build_file(tag: &str, bytes: &[u8]) -> (String, Result<Structure, StructureError>) {
    // One folder per test (tests run in parallel), removed afterwards.
    let dir =
        std::env::temp_dir().join(format!("agg-structure-rules-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{tag}.csv"));
    std::fs::write(&path, bytes).unwrap();
    let result = StructureKind::File(path.clone()).build(params());
    std::fs::remove_dir_all(&dir).unwrap();
    (path.display().to_string(), result)
}

/// A byte that is not UTF-8 is reported at its line: 1 + the number of newlines before it
/// (two here, so line 3).
#[test]
fn a_file_that_is_not_utf8_names_the_line() {
    let (path, result) = build_file("latin1", b"0,0,0\n0,0,4.25e-3\n\xb5,0,8.5e-3\n");
    match result {
        Err(StructureError::Parse {
            path: p,
            line,
            message,
        }) => {
            assert_eq!((p.as_str(), line), (path.as_str(), 3), "{message}");
            assert!(message.contains("UTF-8"), "{message}");
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
    // On the first line: no newline before it.
    let (_, result) = build_file("latin1-first", b"\xb5,0,0\n0,0,4.25e-3\n");
    assert!(
        matches!(result, Err(StructureError::Parse { line: 1, .. })),
        "{result:?}"
    );
}

/// Two overlapping particles of a file are reported at the second one's line, naming the
/// first one's line (a comment and a blank line in between, so rows and lines differ).
#[test]
fn an_overlap_in_a_file_names_both_lines() {
    let (path, result) = build_file("overlap", b"# two spheres\n0,0,0\n\n0,0,3e-3\n");
    let msg = result.unwrap_err().to_string();
    assert!(
        msg.starts_with(&format!("{path}:4:")) && msg.contains("line 2"),
        "{msg}"
    );
}

/// The overlap test works for any radius up to the 10 m that the parameters allow: two 4 m
/// spheres 7 m apart overlap by 1 m (sum of radii 8 m).
#[test]
fn large_particles_that_overlap_are_refused() {
    let s = structure(&[[0.0, 0.0, 0.0], [7.0, 0.0, 0.0]], 4.0);
    match s.check_no_overlap() {
        Err(StructureError::Overlap {
            i,
            j,
            distance_m,
            sum_radii_m,
            ..
        }) => {
            assert_eq!((i, j, distance_m, sum_radii_m), (0, 1, 7.0, 8.0));
        }
        other => panic!("expected an overlap, got {other:?}"),
    }
    // 8 m apart they just touch, which is allowed.
    structure(&[[0.0, 0.0, 0.0], [8.0, 0.0, 0.0]], 4.0)
        .check_no_overlap()
        .unwrap();
}

/// Exactly touching particles (gap 0) are legal, at the model's own scale too; 1 um closer
/// is an overlap. A structure without particles is refused.
#[test]
fn touching_is_allowed_overlap_and_emptiness_are_not() {
    structure(&[[0.0, 0.0, 0.0], [0.0, 0.0, 4e-3]], 2e-3)
        .check_no_overlap()
        .unwrap();
    assert!(matches!(
        structure(&[[0.0, 0.0, 0.0], [0.0, 0.0, 3.999e-3]], 2e-3).check_no_overlap(),
        Err(StructureError::Overlap { i: 0, j: 1, .. })
    ));
    assert!(matches!(
        structure(&[], 2e-3).check_no_overlap(),
        Err(StructureError::Empty(_))
    ));
}

/// An explicit bond list: an index beyond the particles (in either place), a particle bonded
/// to itself and a repeated pair (in either order) are refused, naming the bond.
#[test]
fn explicit_bonds_are_checked() {
    let with_bonds = |bonds: Vec<(usize, usize)>| Structure {
        bonds: Some(bonds),
        ..structure(
            &[[0.0, 0.0, 0.0], [0.0, 0.0, 4.25e-3], [0.0, 0.0, 8.5e-3]],
            2e-3,
        )
    };
    /// (the bond list, the index of the bad bond, the reason)
    type Case = (Vec<(usize, usize)>, usize, &'static str);
    let cases: [Case; 5] = [
        (vec![(0, 1), (1, 3)], 1, "no such particle"),
        (vec![(3, 1)], 0, "no such particle"),
        (vec![(2, 2)], 0, "a particle bonded to itself"),
        (vec![(0, 1), (1, 2), (1, 0)], 2, "duplicate bond"),
        (vec![(1, 2), (1, 2)], 1, "duplicate bond"),
    ];
    for (bonds, bad, why) in cases {
        match with_bonds(bonds.clone()).bond_pairs(0.0) {
            Err(StructureError::BadBond { bond, reason, .. }) => {
                assert_eq!((bond, reason), (bad, why), "{bonds:?}")
            }
            other => panic!("{bonds:?}: expected a bad bond, got {other:?}"),
        }
    }
    assert_eq!(
        with_bonds(vec![(0, 1), (2, 1)]).bond_pairs(0.0).unwrap(),
        vec![(0, 1), (2, 1)]
    );
}

/// The contact-radius rule may create up to 64 bonds per particle (64 n in all). 20
/// particles on a line 0.1 m apart with a 1 m contact radius (bonding within 2 m; the
/// farthest pair is 1.9 m apart, so the cell search must reach across metres) bond every
/// pair: 20 x 19 / 2 = 190 bonds, well under 64 x 20 = 1280. 201 particles 10 mm apart
/// would give 201 x 200 / 2 = 20100 bonds, more than 64 x 201 = 12864: refused, naming the
/// cap.
#[test]
fn the_contact_radius_rule_caps_the_bonds_per_particle() {
    assert_eq!(MAX_BONDS_PER_PARTICLE, 64);
    let line = |n: usize, spacing_m: f64| -> Vec<[f64; 3]> {
        (0..n).map(|k| [k as f64 * spacing_m, 0.0, 0.0]).collect()
    };
    let bonds = structure(&line(20, 0.1), 2e-3).bond_pairs(1.0).unwrap();
    assert_eq!(bonds.len(), 190);
    assert_eq!((bonds[0], bonds[189]), ((0, 1), (18, 19)));
    match structure(&line(201, 10e-3), 2e-3).bond_pairs(1.0) {
        Err(e @ StructureError::Generation { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("more than 12864 bonds"), "{msg}");
        }
        other => panic!("expected the bond cap, got {other:?}"),
    }
}

/// The loose-particle warning names up to 20 particles: with exactly 20 loose ones all are
/// named and no remainder is counted; with 21 the last one is counted.
#[test]
fn the_loose_particle_warning_names_twenty() {
    // A bonded pair (4.25 mm apart, contact radius 2.15 mm) and loose particles 10 mm apart.
    let with_loose = |n: usize| {
        let mut c = vec![[0.0, 0.0, 0.0], [4.25e-3, 0.0, 0.0]];
        c.extend((0..n).map(|k| [20e-3 + k as f64 * 10e-3, 0.0, 0.0]));
        let mut s = structure(&c, 2e-3);
        s.default_contact_radius_m = 2.15e-3;
        let bonds = s.bond_pairs(0.0).unwrap();
        assert_eq!(bonds, vec![(0, 1)]);
        s.connectivity_warnings(&bonds)
    };
    let w = with_loose(20);
    assert!(
        w[0].contains("20 of 22 particles")
            && w[0].ends_with(
                "indices: 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21)"
            ),
        "{w:?}"
    );
    let w = with_loose(21);
    assert!(
        w[0].contains("21 of 23 particles") && w[0].ends_with("20, 21, and 1 more)"),
        "{w:?}"
    );
}

/// The diamond block is centred on the origin: its FCC face sites lie on the faces of the
/// N a cube (a = 4 nn / sqrt(3)), so the centres span [-N a / 2, N a / 2] on every axis; for
/// the reference cube (N = 2, nn = 4.25 mm) a = 9.8150 mm.
#[test]
fn the_diamond_block_is_centred_on_the_origin() {
    for (cells, s) in [
        (2usize, cubic_tetrahedral(2e-3)),
        (1, diamond_block(1, 4.25e-3, 2e-3)),
        (3, diamond_block(3, 4.25e-3, 2e-3)),
    ] {
        let half_width = 0.5 * cells as f64 * 4.0 * 4.25e-3 / 3f64.sqrt();
        for axis in 0..3 {
            let lo = s
                .centres_m
                .iter()
                .map(|c| c[axis])
                .fold(f64::INFINITY, f64::min);
            let hi = s
                .centres_m
                .iter()
                .map(|c| c[axis])
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(
                (lo + half_width).abs() < 1e-15 && (hi - half_width).abs() < 1e-15,
                "N = {cells}, axis {axis}: [{lo}, {hi}], expected +-{half_width}"
            );
        }
    }
    // Which of the two diamond sublattices: the shifted sites are the FCC sites with an even
    // index sum plus (a/4, a/4, a/4), so the block corner (-a, -a, -a) of the cube and the
    // site a/4 (1, 1, 1) inside it are particles, and they are bonded (nn = sqrt(3) a / 4).
    let a = 4.0 * 4.25e-3 / 3f64.sqrt();
    let cube = cubic_tetrahedral(2e-3);
    let index_of = |p: Vector3<f64>| {
        cube.centres_m
            .iter()
            .position(|c| (c - p).norm() < 1e-12)
            .unwrap_or_else(|| panic!("no particle at {p:?}"))
    };
    let corner = index_of(Vector3::repeat(-a));
    let inner = index_of(Vector3::repeat(-0.75 * a));
    let bonds = cube.bond_pairs(0.0).unwrap();
    assert!(bonds.contains(&(corner.min(inner), corner.max(inner))));
    // The default contact radius is the cube's 2.15 mm, or half the neighbour distance for a
    // wider lattice (so that its neighbours still bond).
    assert_eq!(cubic_tetrahedral(2e-3).default_contact_radius_m, 2.15e-3);
    assert_eq!(
        diamond_block(1, 5e-3, 2e-3).default_contact_radius_m,
        2.5e-3
    );
}

/// The optional header is `x,y,z` or `x,y,z,radius` (any case); any other first field
/// list starting with `x` is refused at its line.
#[test]
fn only_the_two_headers_are_accepted() {
    for header in ["x,y,z", "X, Y, Z", "x,y,z,radius", "X,Y,Z,Radius"] {
        let text = format!("# c\n{header}\n0,0,0,2e-3\n");
        let s = parse_structure_csv(&text, "h.csv", 2e-3)
            .unwrap_or_else(|e| panic!("`{header}` must be accepted: {e}"));
        assert_eq!(s.len(), 1);
    }
    for header in [
        "x",
        "x,y",
        "x,q,z",
        "x,y,q",
        "x,z,y",
        "x,y,z,r",
        "x,y,z,radius,w",
    ] {
        let text = format!("# c\n{header}\n0,0,0\n");
        match parse_structure_csv(&text, "h.csv", 2e-3) {
            Err(StructureError::Parse { line, message, .. }) => {
                assert_eq!(line, 2, "{header}: {message}");
                assert!(message.contains("header must be"), "{header}: {message}");
            }
            other => panic!("`{header}` must be refused, got {other:?}"),
        }
    }
}

/// Lines up to 4096 characters are read; a longer one is refused at its line.
#[test]
fn lines_up_to_4096_characters_are_read() {
    let long_comment = format!("#{}", "c".repeat(4095));
    assert_eq!(long_comment.len(), 4096);
    let text = format!("0,0,0\n{long_comment}\n0,0,4.25e-3\n");
    assert_eq!(parse_structure_csv(&text, "l.csv", 2e-3).unwrap().len(), 2);
    let text = format!("0,0,0\n{long_comment}c\n0,0,4.25e-3\n");
    match parse_structure_csv(&text, "l.csv", 2e-3) {
        Err(StructureError::Parse { line, message, .. }) => {
            assert_eq!(line, 2, "{message}");
            assert!(message.contains("longer than 4096"), "{message}");
        }
        other => panic!("a 4097-character line must be refused, got {other:?}"),
    }
}

/// The spherical agglomerate is spread about its centroid, which is the origin: the mean of
/// the 120 centres is zero to round-off (1e-15 m against centres of about 10 mm).
#[test]
fn the_spherical_agglomerate_is_centred_on_the_origin() {
    for seed in [1, 2] {
        let s = agglomerate_fmu::structure::spherical_random(2e-3, seed).unwrap();
        let centroid = s.centres_m.iter().sum::<Vector3<f64>>() / s.len() as f64;
        assert!(
            centroid.norm() < 1e-15,
            "seed {seed}: centroid {centroid:?}"
        );
    }
}
