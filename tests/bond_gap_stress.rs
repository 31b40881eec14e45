//! The gap strain and the quadratic-mean bond stress (the published study's Figure 18) as
//! observables and in the per-bond report, against hand values for a doublet in pure axial
//! compression.

use agglomerate_fmu::model::{Params, World};
use agglomerate_fmu::structure::{doublet, Structure};
use nalgebra::Vector3;

/// Reference doublet (SPEC.md: r = 2 mm, gap l = 0.25 mm, L_b = 4.25 mm, r_b = 1.3 mm,
/// E_b = 136 MPa), top particle pushed down by delta = 0.01 mm, platens off.
///
/// Hand values: gap strain delta / l = 0.01 / 0.25 = 0.04 (eq. 12 gives delta / L_b
/// = 0.002353); pure axial load N = -E A delta / L_b, so sigma_Cmax = E delta / L_b
/// = 136e6 * 0.01 / 4.25 = 320 000 Pa, sigma_Tmax = -320 000 Pa (the compressed fibre
/// everywhere), tau_max = 0, quadratic mean = 320 000 sqrt(2/3) = 261 278.906 Pa.
#[test]
fn doublet_in_axial_compression() {
    let p = Params::default();
    let mut w = World::new(&p, &doublet(2e-3, 0.25e-3)).unwrap();
    w.set_platens_enabled(false);
    w.particles_mut().position_m[1] -= Vector3::new(0.0, 0.0, 0.01e-3);
    w.evaluate_forces();
    let o = w.observables();
    // rtol 1e-9: the only error is round-off in positions of 2 mm and a 10 um change.
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs();
    assert!(
        close(o.max_bond_gap_strain, 0.04),
        "{}",
        o.max_bond_gap_strain
    );
    assert!(
        close(o.mean_bond_gap_strain, 0.04),
        "{}",
        o.mean_bond_gap_strain
    );
    assert!(
        close(o.max_bond_strain, 0.01 / 4.25),
        "{}",
        o.max_bond_strain
    );
    assert!(
        close(o.max_quadratic_mean_bond_stress_pa, 261_278.905_9),
        "{}",
        o.max_quadratic_mean_bond_stress_pa
    );
    let r = &w.bond_reports()[0];
    assert!(close(r.gap_m, 0.25e-3), "{}", r.gap_m);
    assert!(close(r.gap_strain.unwrap(), 0.04));
    assert!(close(r.quadratic_mean_stress_pa, 261_278.905_9));
}

/// Unequal particles (r = 2 and 2.2 mm, centres 4.5 mm apart): l = 4.5 - 2 - 2.2 = 0.3 mm;
/// two bonds in a chain of three, one stretched by 0.03 mm (strain 0.1), one by 0.006 mm
/// (0.02): max 0.1, mean 0.06. A gap computed from one radius only (2 r = 4 or 4.4 mm)
/// would give l = 0.5 or 0.1 mm.
#[test]
fn gap_uses_both_radii_and_the_mean_is_over_bonds() {
    let s = Structure {
        name: "chain".to_string(),
        centres_m: vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(0.0, 0.0, 4.5e-3),
            Vector3::new(0.0, 0.0, 9.0e-3),
        ],
        radii_m: vec![2e-3, 2.2e-3, 2e-3],
        bonds: Some(vec![(0, 1), (1, 2)]),
        default_contact_radius_m: 2.3e-3,
    };
    let mut w = World::new(&Params::default(), &s).unwrap();
    w.set_platens_enabled(false);
    w.particles_mut().position_m[1] += Vector3::new(0.0, 0.0, 0.03e-3);
    w.particles_mut().position_m[2] += Vector3::new(0.0, 0.0, 0.036e-3);
    w.evaluate_forces();
    let o = w.observables();
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs();
    assert!(
        close(o.max_bond_gap_strain, 0.1),
        "{}",
        o.max_bond_gap_strain
    );
    assert!(
        close(o.mean_bond_gap_strain, 0.06),
        "{}",
        o.mean_bond_gap_strain
    );
    let gaps: Vec<f64> = w.bond_reports().iter().map(|r| r.gap_m).collect();
    assert!(close(gaps[0], 0.3e-3) && close(gaps[1], 0.3e-3), "{gaps:?}");
}
