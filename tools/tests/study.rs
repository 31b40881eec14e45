//! The study protocols: a breakage run (with lowered strengths to stay short) and the
//! calibration part end to end, including its figure.

use agglomerate_fmu::model::Params;
use agglomerate_fmu::structure::StructureKind;
use agglomerate_tools::study::{compress, run_part, Part, Stop};

#[test]
fn breakage_run_drops_below_half_the_peak() {
    // Strengths a fifth of the published ones: bonds start to break within ~0.5 mm.
    let p = Params {
        bond_compressive_strength_pa: 10e6,
        bond_tensile_strength_pa: 2e6,
        bond_shear_strength_pa: 2e6,
        ..Params::default()
    };
    let run = compress(
        &p,
        &StructureKind::CubicTetrahedral,
        4e-3,
        0.01e-3,
        Stop::ForceDrop {
            fraction: 0.5,
            after_m: 0.0,
            max_displacement_m: 3e-3,
        },
        &[],
    )
    .unwrap();
    let peak = run
        .samples
        .iter()
        .map(|o| o.reaction_force_n)
        .fold(0.0, f64::max);
    let last = run.samples.last().unwrap();
    println!(
        "breakage: peak {peak:.2} N, end at {:.3} mm with F = {:.2} N, {} broken bonds, {} fragments",
        last.applied_displacement_m * 1e3,
        last.reaction_force_n,
        last.broken_bonds,
        last.fragments
    );
    assert!(last.broken_bonds > 0);
    assert_eq!(last.broken_bonds + last.intact_bonds, 128);
    assert!(
        last.reaction_force_n < 0.5 * peak,
        "stopped at {} of peak {peak}",
        last.reaction_force_n
    );
    assert!(
        last.applied_displacement_m < 3e-3 - 1e-9,
        "force never dropped to half the peak"
    );
    // Broken bonds only accumulate.
    assert!(run
        .samples
        .windows(2)
        .all(|w| w[1].broken_bonds >= w[0].broken_bonds));
    assert!(run
        .samples
        .iter()
        .all(|o| o.reaction_force_n.is_finite() && o.kinetic_energy_j.is_finite()));
}

#[test]
fn calibration_part_writes_its_figure_and_table() {
    let dir = std::env::temp_dir().join(format!("agg-study-test-{}", std::process::id()));
    let md = run_part(Part::Calibration, &Params::default(), &dir, &mut |_| {}).unwrap();
    println!("{md}");
    assert!(md.contains("| 0.25 | 4.25 | 136.0 | 136.000"), "{md}");
    let svg = std::fs::read_to_string(dir.join("calibration.svg")).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    assert!(
        doc.descendants()
            .filter(|n| n.has_tag_name("polyline"))
            .count()
            >= 6
    );
    // One colour per gap: the curves (2 px wide polylines, the axes and grid are thinner)
    // use three stroke colours for six curves, and the resting ones are dashed, i.e. drawn
    // as many short pieces: more 2 px polylines than the 6 curves and 6 legend marks.
    // Catches a colour per curve (six colours) and solid resting curves (12 polylines).
    let curves: Vec<_> = doc
        .descendants()
        .filter(|n| n.has_tag_name("polyline") && n.attribute("stroke-width") == Some("2"))
        .collect();
    let colours: std::collections::BTreeSet<&str> = curves
        .iter()
        .filter_map(|n| n.attribute("stroke"))
        .collect();
    assert_eq!(colours.len(), 3, "{colours:?}");
    assert!(curves.len() > 12, "{} curve pieces", curves.len());
    // The figure's data beside it: one row per plotted point, the labels as header; 6
    // curves (3 gaps, held and resting) of 20 samples each (`calibration_study` asks
    // `simulate_doublet` for 20); names with a comma are quoted.
    let csv = std::fs::read_to_string(dir.join("calibration.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("series,platen displacement (mm),reaction force (N)")
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 6 * 20);
    assert_eq!(
        rows.iter()
            .filter(|r| r.starts_with("\"l = 0.25 mm, ends held\","))
            .count(),
        20
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Quantiles by linear interpolation between order statistics: for 1..=11 the p-quantile
/// is 1 + 10 p (hand values); NaN entries are left out.
#[test]
fn quantile_hand_values() {
    use agglomerate_tools::study::quantile;
    let v: Vec<f64> = (1..=11).rev().map(f64::from).collect();
    assert_eq!(quantile(&v, 0.1), 2.0);
    assert_eq!(quantile(&v, 0.5), 6.0);
    assert_eq!(quantile(&v, 0.9), 10.0);
    assert_eq!(quantile(&[0.0, 1.0], 0.25), 0.25);
    assert_eq!(quantile(&[f64::NAN, 3.0], 0.5), 3.0);
    assert!(quantile(&[], 0.5).is_nan());
}

/// Pearson r: +1 for y = 2x + 1, -1 for y = -x, 0 for x = (-1, 0, 1), y = (1, 0, 1).
#[test]
fn correlation_hand_values() {
    use agglomerate_tools::study::correlation;
    let x = [1.0, 2.0, 3.0, 4.0];
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    assert!(close(correlation(&x, &[3.0, 5.0, 7.0, 9.0]), 1.0));
    assert!(close(correlation(&x, &[-1.0, -2.0, -3.0, -4.0]), -1.0));
    assert!(close(correlation(&[-1.0, 0.0, 1.0], &[1.0, 0.0, 1.0]), 0.0));
}

/// Two seeds to 0.05 mm: the members carry their own seed's structure (bond count and
/// height from the structure itself, mean gap 0.25 mm by the generator's protocol), one
/// sample per 0.01 mm, no failure, and the same result when run again (parallel runs are
/// deterministic per seed).
#[test]
fn ensemble_members_are_their_seeds() {
    use agglomerate_tools::study::sphere_ensemble;
    let p = Params::default();
    let a = sphere_ensemble(&p, &[1, 2], 2e-3, 0.01e-3, 0.05e-3).unwrap();
    let b = sphere_ensemble(&p, &[2, 1], 2e-3, 0.01e-3, 0.05e-3).unwrap();
    assert_eq!((a[0].seed, a[1].seed), (1, 2));
    assert_eq!(a[0], b[1]);
    for m in &a {
        let s = agglomerate_fmu::structure::spherical_random(2e-3, m.seed).unwrap();
        assert_eq!(m.bonds, s.bond_pairs(0.0).unwrap().len());
        let (lo, hi) = s
            .centres_m
            .iter()
            .fold((f64::MAX, f64::MIN), |(lo, hi), c| {
                (lo.min(c.z - 2e-3), hi.max(c.z + 2e-3))
            });
        assert!(
            (m.height_m - (hi - lo)).abs() < 1e-12,
            "{} vs {}",
            m.height_m,
            hi - lo
        );
        assert!((m.mean_gap_m - 0.25e-3).abs() < 1e-12);
        assert_eq!(m.curve.len(), 5);
        assert!(m.top_contacts >= 1 && m.bottom_contacts >= 1);
        assert_eq!(m.first_failure_m, None);
        assert!(m.curve.windows(2).all(|w| w[1].1 > w[0].1), "{:?}", m.curve);
    }
}

/// The contact-layer spread of the sensitivity part: the cube's 11 + 11 particles on the
/// platens (tests/structures.rs counts 11 on the bottom; the lattice is symmetric) are the
/// ones counted, and frictionless platens let the layers spread sideways more than the
/// reference friction 0.3 does (a spread that ignored the platens' friction would not).
#[test]
fn contact_layers_spread_more_on_frictionless_platens() {
    use agglomerate_tools::study::sensitivity_run;
    let cube = StructureKind::CubicTetrahedral;
    let p = Params::default();
    let sticky = sensitivity_run(&p, &cube, 0.1e-3, 20e-3).unwrap();
    let slippery = sensitivity_run(
        &Params {
            platen_friction: 0.0,
            ..p
        },
        &cube,
        0.1e-3,
        20e-3,
    )
    .unwrap();
    println!("{sticky:?}\n{slippery:?}");
    assert_eq!(sticky.contact_particles, 22);
    assert_eq!(slippery.contact_particles, 22);
    assert!(slippery.contact_layer_spread_m > 1.5 * sticky.contact_layer_spread_m);
    assert!(slippery.force_end_n < sticky.force_end_n);
}

/// `--structure FILE` reaches the study: the compression part runs a 2-particle doublet file
/// written here (radius 2 mm from the parameters, centres 4.25 mm apart: a 0.25 mm gap, one
/// bond by the contact-radius rule) instead of the two built-in agglomerates, and a part
/// that runs fixed structures refuses it. Catches a `--structure` that is parsed but
/// dropped (the built-ins, 91 and 120 particles, would run instead).
#[test]
fn compression_part_runs_a_structure_file() {
    use agglomerate_tools::study::{run_part_on, StudyError};
    let dir = std::env::temp_dir().join(format!("agg-study-file-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("my_doublet.csv");
    std::fs::write(&file, "x,y,z\n0,0,-2.125e-3\n0,0,2.125e-3\n").unwrap();
    let kind = StructureKind::File(file.clone());
    let out = dir.join("figures");
    let md = run_part_on(
        Part::Compression,
        &Params::default(),
        Some(&kind),
        &out,
        &mut |_| {},
    )
    .unwrap();
    println!("{md}");
    // One table row (header, rule, one structure), with 2 particles and 1 bond.
    let rows: Vec<&str> = md.lines().filter(|l| l.starts_with('|')).collect();
    assert_eq!(rows.len(), 3, "{md}");
    let cells: Vec<&str> = rows[2].split('|').map(str::trim).collect();
    assert_eq!((cells[2], cells[3]), ("2", "1"), "{md}");
    // Both panels of force_displacement.csv hold only this structure: 100 samples
    // (1 mm every 0.01 mm) of force, 100 of secant stiffness.
    let csv = std::fs::read_to_string(out.join("force_displacement.csv")).unwrap();
    let data: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(data.len(), 2 * 100);
    let series: std::collections::BTreeSet<&str> =
        data.iter().map(|r| r.split(',').nth(1).unwrap()).collect();
    assert_eq!(series.len(), 1, "{series:?}");
    // The secant panel is F/u of the force panel, sample by sample (u in mm in the file).
    let panel = |name: &str| -> Vec<(f64, f64)> {
        data.iter()
            .filter(|r| r.starts_with(name))
            .map(|r| {
                let f: Vec<&str> = r.rsplitn(3, ',').collect();
                (f[1].parse().unwrap(), f[0].parse().unwrap())
            })
            .collect()
    };
    let force = panel("reaction force (N)");
    let secant = panel("secant stiffness F/u (N/m)");
    assert_eq!(force.len(), 100);
    for ((u, f), (u2, k)) in force.iter().zip(&secant) {
        assert_eq!(u, u2);
        // Relative 1e-12: both numbers are printed with full precision ({:e}).
        assert!(
            (k - f / (u * 1e-3)).abs() <= 1e-12 * k.abs().max(1e-300),
            "{u} {f} {k}"
        );
    }
    // The rate part on the same file: the lower panel is F(u) at each speed minus F(u) at
    // 2 mm/s, sample by sample, so it is exactly 0 for 2 mm/s and the difference of the
    // upper panel's rows for the others. Catches a wrong reference run or sign.
    run_part_on(
        Part::Rate,
        &Params::default(),
        Some(&kind),
        &out,
        &mut |_| {},
    )
    .unwrap();
    let csv = std::fs::read_to_string(out.join("rate_sensitivity.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|r| r.split(',').collect())
        .collect();
    let values = |panel: &str, speed: &str| -> Vec<f64> {
        rows.iter()
            .filter(|r| r[0] == panel && r[1] == speed)
            .map(|r| r[3].parse().unwrap())
            .collect()
    };
    let f_ref = values("reaction force (N)", "2 mm/s");
    assert_eq!(f_ref.len(), 100);
    for speed in ["0.2 mm/s", "2 mm/s", "20 mm/s"] {
        let f = values("reaction force (N)", speed);
        let d = values("F(u) - F(u) at 2 mm/s (N)", speed);
        assert_eq!(d.len(), 100, "{speed}");
        for k in 0..100 {
            // Exact: the file holds each number with full precision ({:e}), and the
            // subtraction is the one the study does.
            assert_eq!(d[k], f[k] - f_ref[k], "{speed}, sample {k}");
        }
    }
    assert!(values("F(u) - F(u) at 2 mm/s (N)", "20 mm/s")
        .iter()
        .any(|d| *d != 0.0));
    assert!(matches!(
        run_part_on(
            Part::Calibration,
            &Params::default(),
            Some(&kind),
            &out,
            &mut |_| {}
        ),
        Err(StudyError::StructureNotTaken(Part::Calibration))
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}
