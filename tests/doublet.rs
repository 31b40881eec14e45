//! SPEC.md check 6.3: a doublet between platens under quasi-static compression follows
//! u(F) = 2 (9 F^2 / (16 r_p E*^2))^(1/3) + F L_b / (E_b A_b) (two sphere-platen Hertz
//! approaches plus the bond shortening). Full dynamic simulation with platen contacts at the
//! reference loading rate.

use agglomerate_fmu::model::{Params, PlatenPath, World};
use agglomerate_fmu::structure::StructureKind;

/// Closed-form platen displacement (m) of the reference doublet at force `f_n` (N).
fn closed_form_u(p: &Params, f_n: f64) -> f64 {
    let e_star = 1.0
        / ((1.0 - p.particle_poisson_ratio.powi(2)) / p.particle_youngs_modulus_pa
            + (1.0 - p.platen_poisson_ratio.powi(2))
                / (2.0 * p.platen_shear_modulus_pa * (1.0 + p.platen_poisson_ratio)));
    let r = p.particle_radius_m;
    // Hertz sphere-plane approach for force F (inverse of F = 4/3 E* sqrt(R) d^1.5).
    let hertz = (9.0 * f_n * f_n / (16.0 * r * e_star * e_star)).cbrt();
    let l_b = 2.0 * r + p.doublet_gap_m;
    let a_b = std::f64::consts::PI * (p.bond_radius_multiplier * r).powi(2);
    2.0 * hertz + f_n * l_b / (p.bond_youngs_modulus_pa * a_b)
}

/// Runs the doublet to `u_max` at `speed`, returning (u, F) every `interval` seconds.
fn run(params: &Params, u_max: f64, speed: f64, interval: f64) -> Vec<(f64, f64)> {
    let s = StructureKind::Doublet.build(params).unwrap();
    let mut w = World::new(params, &s).unwrap();
    let n = (u_max / speed / interval).round() as usize;
    let mut out = Vec::with_capacity(n);
    for k in 1..=n {
        let u = speed * interval * k as f64;
        w.advance(interval, &PlatenPath::LinearTo { displacement_m: u })
            .unwrap();
        let o = w.observables();
        assert_eq!(o.applied_displacement_m, u);
        out.push((u, o.reaction_force_n));
    }
    out
}

fn max_relative_error(params: &Params, curve: &[(f64, f64)]) -> f64 {
    curve
        .iter()
        .filter(|(_, f)| *f >= 2.0)
        .map(|&(u, f)| (u - closed_form_u(params, f)).abs() / closed_form_u(params, f))
        .fold(0.0, f64::max)
}

#[test]
fn closed_form_reference_points() {
    let p = Params::default();
    assert!((closed_form_u(&p, 10.0) - 0.1127e-3).abs() < 0.0005e-3);
    assert!((closed_form_u(&p, 20.0) - 0.2031e-3).abs() < 0.0005e-3);
}

#[test]
fn doublet_between_platens_matches_closed_form() {
    let p = Params::default();
    let curve = run(&p, 0.25e-3, 2e-3, 1e-3);
    let err = max_relative_error(&p, &curve);
    let f_end = curve.last().unwrap().1;
    println!("doublet: max relative error {err:.3e}, F(0.25 mm) = {f_end:.3} N");
    assert!(f_end > 20.0, "force at 0.25 mm is {f_end} N");
    assert!(err < 0.01, "max relative error {err}");
    // The published points: F = 10 N at 0.1127 mm and 20 N at 0.2031 mm.
    // Interpolate the simulated force at those displacements.
    for (u_ref, f_ref) in [(0.1127e-3, 10.0), (0.2031e-3, 20.0)] {
        let k = curve.iter().position(|&(u, _)| u >= u_ref).unwrap();
        let ((u0, f0), (u1, f1)) = (curve[k - 1], curve[k]);
        let f = f0 + (f1 - f0) * (u_ref - u0) / (u1 - u0);
        println!("F({:.4} mm) = {f:.3} N (published {f_ref} N)", u_ref * 1e3);
        assert!((f - f_ref).abs() / f_ref < 0.01, "F({u_ref}) = {f}");
    }
}

/// The check can fail: a bond modulus 5 % off is detected.
#[test]
fn wrong_bond_modulus_is_detected() {
    let p = Params::default();
    let wrong = Params {
        bond_youngs_modulus_pa: 0.95 * p.bond_youngs_modulus_pa,
        ..p.clone()
    };
    let curve = run(&wrong, 0.2e-3, 2e-3, 2e-3);
    let err = max_relative_error(&p, &curve);
    assert!(err > 0.01, "a 5 % wrong modulus gave only {err}");
}
