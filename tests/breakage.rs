//! Bond failure (SPEC.md section 2): permanent breakage at the first exceedance, strength
//! scatter from a seeded generator, and deterministic parallel force sums.

use agglomerate_fmu::model::{Params, PlatenPath, World};
use agglomerate_fmu::structure::{cubic_tetrahedral, diamond_block, doublet};
use nalgebra::Vector3;

#[test]
fn tension_beyond_strength_breaks_for_good() {
    let p = Params::default();
    let mut w = World::new(&p, &doublet(2e-3, 0.25e-3)).unwrap();
    w.set_platens_enabled(false);
    // Typed from SPEC.md: r_b = 1.3 mm, A = pi r_b^2, axial stiffness E_b A / L_b with
    // E_b = 136 MPa and L_b = 4.25 mm (not the code's coefficients).
    let area = std::f64::consts::PI * (1.3e-3f64).powi(2);
    let axial_n_m = 136e6 * area / 4.25e-3;
    // Just below the tensile strength (10 MPa): intact, stress = N / A.
    let below = 0.99 * 10e6 * area / axial_n_m;
    w.particles_mut().position_m[1] += Vector3::new(0.0, 0.0, below);
    w.evaluate_forces();
    let o = w.observables();
    assert_eq!((o.intact_bonds, o.broken_bonds), (1, 0));
    assert!(
        (o.max_tensile_bond_stress_pa - 0.99 * p.bond_tensile_strength_pa).abs()
            < 1e-3 * p.bond_tensile_strength_pa
    );
    assert!((o.peak_bond_stress_pa - o.max_tensile_bond_stress_pa).abs() < 1e-9);
    // Beyond it: broken, no force.
    w.particles_mut().position_m[1] += Vector3::new(0.0, 0.0, 0.03 * below);
    w.evaluate_forces();
    let o = w.observables();
    assert_eq!((o.intact_bonds, o.broken_bonds), (0, 1));
    assert_eq!(w.particles().force_n[1], Vector3::zeros());
    assert_eq!(w.fragment_count(), 2);
    // Back to the undeformed length: stays broken.
    w.particles_mut().position_m[1] = w.particles().initial_position_m[1];
    w.evaluate_forces();
    assert_eq!(w.observables().broken_bonds, 1);
    assert_eq!(o.peak_bond_stress_pa, 0.0);
}

#[test]
fn strength_scatter_is_seeded() {
    let s = cubic_tetrahedral(2e-3);
    let p = Params {
        bond_strength_cov: 0.2,
        seed: 7,
        ..Params::default()
    };
    let a = World::new(&p, &s).unwrap();
    let b = World::new(&p, &s).unwrap();
    let c = World::new(
        &Params {
            seed: 8,
            ..p.clone()
        },
        &s,
    )
    .unwrap();
    let t = &a.bonds().tensile_strength_pa;
    assert_eq!(t, &b.bonds().tensile_strength_pa);
    assert_ne!(t, &c.bonds().tensile_strength_pa);
    let mean = t.iter().sum::<f64>() / t.len() as f64;
    let sd = (t.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (t.len() - 1) as f64).sqrt();
    // 128 draws: the sample mean is within 4 standard errors, the sample CoV near 0.2.
    assert!(
        (mean - 10e6).abs() < 4.0 * 0.2 * 10e6 / (128f64).sqrt(),
        "mean {mean}"
    );
    assert!((sd / mean - 0.2).abs() < 0.06, "cov {}", sd / mean);
    assert!(t.iter().all(|v| *v > 0.0));
    // Without scatter every bond has the mean.
    let d = World::new(&Params::default(), &s).unwrap();
    assert!(d.bonds().tensile_strength_pa.iter().all(|v| *v == 10e6));
}

/// Same bits with 1 and 2 threads (the parallel bond loop runs above 2048 bonds).
#[test]
fn parallel_force_sums_are_deterministic() {
    let s = diamond_block(6, 4.25e-3, 2e-3);
    assert!(s.bond_pairs(0.0).unwrap().len() > 2048);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let p = Params::default();
            let mut w = World::new(&p, &s).unwrap();
            let dt = w.time_step_s();
            w.advance(
                300.0 * dt,
                &PlatenPath::LinearTo {
                    displacement_m: 20e-6,
                },
            )
            .unwrap();
            (w.particles().position_m.clone(), w.observables())
        })
    };
    let (p1, o1) = run(1);
    let (p2, o2) = run(2);
    assert!(o1.reaction_force_n > 0.0);
    assert_eq!(o1, o2);
    assert!(p1.iter().zip(&p2).all(|(a, b)| a
        .iter()
        .zip(b.iter())
        .all(|(x, y)| x.to_bits() == y.to_bits())));
}

/// Fragment count and largest-fragment mass fraction for a known cut: a chain of 4 bonds
/// with bond 1 broken splits into fragments of 2 and 3 particles.
#[test]
fn fragments_of_a_cut_chain() {
    use agglomerate_fmu::structure::Structure;
    let n = 5;
    let s = Structure {
        name: "chain".into(),
        centres_m: (0..n)
            .map(|k| Vector3::new(k as f64 * 4.25e-3, 0.0, 0.0))
            .collect(),
        radii_m: vec![2e-3; n],
        bonds: Some((0..n - 1).map(|k| (k, k + 1)).collect()),
        default_contact_radius_m: 2.125e-3,
    };
    let mut w = World::new(&Params::default(), &s).unwrap();
    w.set_platens_enabled(false);
    let o = w.observables();
    assert_eq!((o.fragments, o.largest_fragment_mass_fraction), (1, 1.0));
    // Stretch the bond between particles 1 and 2 past its tensile strength.
    for k in 2..n {
        w.particles_mut().position_m[k] += Vector3::new(1e-3, 0.0, 0.0);
    }
    w.evaluate_forces();
    let o = w.observables();
    assert_eq!(o.broken_bonds, 1);
    assert!(!w.bonds().intact[1]);
    assert_eq!(o.fragments, 2);
    assert!((o.largest_fragment_mass_fraction - 0.6).abs() < 1e-12);
}

/// The stress totals equal the sums over the per-bond export.
#[test]
fn totals_equal_per_bond_sums() {
    let p = Params::default();
    let mut w = World::new(&p, &cubic_tetrahedral(2e-3)).unwrap();
    w.advance(
        0.05,
        &PlatenPath::LinearTo {
            displacement_m: 0.1e-3,
        },
    )
    .unwrap();
    let o = w.observables();
    let reports = w.bond_reports();
    let sum = |f: fn(&agglomerate_fmu::model::BondReport) -> f64| -> f64 {
        reports.iter().filter(|r| r.intact).map(f).sum()
    };
    assert!(o.total_compressive_bond_stress_pa > 0.0);
    assert_eq!(
        o.total_compressive_bond_stress_pa,
        sum(|r| r.compressive_stress_pa)
    );
    assert_eq!(o.total_tensile_bond_stress_pa, sum(|r| r.tensile_stress_pa));
    assert_eq!(o.total_shear_bond_stress_pa, sum(|r| r.shear_stress_pa));
    assert!((o.mean_bond_strain - sum(|r| r.strain) / 128.0).abs() < 1e-15);
    let max = reports
        .iter()
        .map(|r| r.compressive_stress_pa)
        .fold(f64::MIN, f64::max);
    assert_eq!(o.max_compressive_bond_stress_pa, max);
}
