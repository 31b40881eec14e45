//! Contact constants and the particle-particle Mindlin spring against hand values (SPEC.md
//! section 3). Written to kill the survivors of the cargo-mutants survey of
//! `src/model/contact.rs` (docs/testing.md): every expected value is typed here from a hand
//! calculation, never taken from the code under test.
//!
//! The world-level tests use the solver's defaults typed from SPEC.md section 1: r = 2 mm,
//! rho = 1200 kg/m^3, E_p = 1.1 GPa, nu_p = 0.3, so G_p = E_p / 2.6 = 4.2308e8 Pa.

use agglomerate_fmu::model::contact::{
    damping_ratio, effective_shear, effective_youngs, harmonic, ContactPair,
};
mod spheres;

use agglomerate_fmu::model::{Constraint, Params, PlatenPath};
use nalgebra::Vector3;
use spheres::{e_star_pp, hertz_overlap, rel, unbonded_world, E_P, R};

/// Effective moduli of two unlike bodies, so that each term of each formula counts.
/// 1/E* = (1 - 0.2^2)/1e9 + (1 - 0.5^2)/2e9 = 0.96e-9 + 0.375e-9 = 1.335e-9 -> E* = 7.4906367e8 Pa.
/// 1/G* = (2 - 0.2)/1e9 + (2 - 0.4)/3e9 = 1.8e-9 + 0.5333e-9 = (7/3) 1e-9 -> G* = 3e9/7 Pa.
/// Both swapped give the same (the formulas are symmetric). Tolerance 1e-12 relative
/// (round-off only); a sign error in either nu term moves the result by more than 10 %.
#[test]
fn effective_moduli_of_unlike_bodies() {
    let e = 7.490_636_704_119_85e8;
    assert!(rel(effective_youngs(1e9, 0.2, 2e9, 0.5), e) < 1e-12);
    assert!(rel(effective_youngs(2e9, 0.5, 1e9, 0.2), e) < 1e-12);
    let g = 3e9 / 7.0;
    assert!(rel(effective_shear(1e9, 0.2, 3e9, 0.4), g) < 1e-12);
    assert!(rel(effective_shear(3e9, 0.4, 1e9, 0.2), g) < 1e-12);
    // A rigid second body (a platen taken as infinitely stiff) drops out.
    assert!(rel(effective_youngs(1e9, 0.2, f64::INFINITY, 0.3), 1e9 / 0.96) < 1e-12);
    assert!(rel(effective_shear(1e9, 0.2, f64::INFINITY, 0.3), 1e9 / 1.8) < 1e-12);
}

/// harmonic(2, 6) = 1 / (1/2 + 1/6) = 1.5; an infinite argument drops out (a platen, a held
/// particle). Damping ratio beta = ln e / sqrt(ln^2 e + pi^2): ln 0.5 = -0.693147,
/// beta = -0.693147 / sqrt(0.480453 + 9.869604) = -0.2154538; ln 0.9 = -0.1053605,
/// beta = -0.0335184; tolerance 1e-6 relative (the digits typed).
#[test]
fn harmonic_mean_and_damping_ratio() {
    assert!(rel(harmonic(2.0, 6.0), 1.5) < 1e-15);
    assert!(rel(harmonic(6.0, 2.0), 1.5) < 1e-15);
    assert_eq!(harmonic(3.0, f64::INFINITY), 3.0);
    assert!(rel(damping_ratio(0.5), -0.215_453_8) < 1e-6);
    assert!(rel(damping_ratio(0.9), -0.033_518_45) < 1e-6);
    assert_eq!(damping_ratio(1.0), 0.0);
}

/// Sphere j resting on a held sphere i (platens off), pressed down by F_n and pushed sideways
/// by F_x at the height of the contact (a force at the centre plus the couple -r F_x e_y, so
/// that it cannot roll): below mu F_n it sticks with the Mindlin spring of the
/// particle-particle contact, F_x = 8 G* a u_t with a = sqrt(R* d), R* = r/2,
/// G* = G_p / (2 (2 - nu_p)) = G_p / 3.4 (two equal materials) and the Hertz overlap
/// d = (3 F_n / (4 E* sqrt(R*)))^(2/3), E* = E_p / (2 (1 - nu_p^2)).
/// Tolerance 0.5 %: static equilibrium by dynamic relaxation (global damping); a G* with
/// (2 + nu) in either term is 15 % softer, a wrong R* (r) 19 % stiffer.
#[test]
fn particle_particle_mindlin_spring_before_sliding() {
    let c = 5e4; // global damping (1/s), as in contact_world.rs
    let params = Params {
        global_damping_per_s: c,
        ..Params::default()
    };
    let mu = 0.3; // SPEC particle-particle static friction
    let f_n = 0.1;
    let g_star = E_P / 2.6 / 3.4;
    let r_star = 0.5 * R;
    let d = hertz_overlap(f_n, e_star_pp(), r_star);
    let s_t = 8.0 * g_star * (r_star * d).sqrt();
    for ratio in [0.3, 0.9] {
        let f_x = ratio * mu * f_n;
        let mut w = unbonded_world(
            &params,
            &[Vector3::zeros(), Vector3::new(0.0, 0.0, 2.0 * R + 1e-6)],
        );
        w.set_platens_enabled(false);
        w.set_constraint(0, Constraint::BottomPlaten);
        // Start at the Hertz overlap (a structure file may not overlap).
        let p = w.particles_mut();
        p.position_m[1].z = 2.0 * R - d;
        p.initial_position_m[1].z = 2.0 * R - d;
        p.external_force_n[1] = Vector3::new(0.0, 0.0, -f_n);
        w.evaluate_forces();
        let chunk = 1e-4;
        let hold = PlatenPath::LinearTo {
            displacement_m: 0.0,
        };
        // Ramp the lateral load over 2 ms, then hold it for 3 ms.
        for k in 1..=50 {
            let f = f_x * (k as f64 / 20.0).min(1.0);
            w.particles_mut().external_force_n[1].x = f;
            w.particles_mut().external_torque_n_m[1] = Vector3::new(0.0, -R * f, 0.0);
            w.advance(chunk, &hold).unwrap();
        }
        let p = w.particles();
        // Tangential displacement of j's contact point (at -r e_z): u_x - r theta_y.
        let u_x = p.position_m[1].x - p.initial_position_m[1].x;
        let slip = u_x - R * p.orientation[1].scaled_axis().y;
        let expect = f_x / s_t;
        println!("stick at {ratio} mu F_n: slip {slip:.6e} m, closed form {expect:.6e} m");
        assert!(rel(slip, expect) < 0.005, "slip {slip:e} vs {expect:e}");
        // The contact point is at rest (v_x - r w_y); the centre itself may creep: j rolling
        // over i is a neutral-to-unstable mode that does not load the spring.
        let v_t = p.velocity_m_s[1].x - R * p.angular_velocity_rad_s[1].y;
        assert!(v_t.abs() < 1e-9, "contact point still sliding: {v_t:e} m/s");
        // The held sphere did not move.
        assert_eq!(p.position_m[0], Vector3::zeros());
    }
}

/// A contact pair with round numbers: E* = 1 GPa, G* = 0.4 GPa, R* = 1 mm, m* = 1e-5 kg.
fn round_pair(friction: f64) -> ContactPair {
    ContactPair {
        e_star_pa: 1e9,
        g_star_pa: 4e8,
        r_star_m: 1e-3,
        m_star_kg: 1e-5,
        beta: 0.0,
        friction,
        rolling_friction: 0.0,
    }
}

/// Hertz elastic energy 8/15 E* sqrt(R*) d^(5/2) (the integral of 4/3 E* sqrt(R*) d^(3/2)):
/// for d = 1e-5 m, sqrt(1e-3) 1e-12.5 = 1e-14, so 8/15 * 1e9 * 1e-14 = 5.3333e-6 J.
/// Tolerance 1e-12 relative (round-off only).
#[test]
fn hertz_energy_hand_value() {
    let p = round_pair(0.3);
    assert!(rel(p.hertz_energy_j(1e-5), 8.0 / 15.0 * 1e-5) < 1e-12);
    // Quadruple the overlap, 4^2.5 = 32 times the energy.
    assert!(rel(p.hertz_energy_j(4e-5), 32.0 * 8.0 / 15.0 * 1e-5) < 1e-12);
}

/// The tangential history is kept in the current tangent plane with its magnitude (SPEC.md
/// section 3): a history (1, 0, 1) nm against the normal e_z becomes (sqrt 2, 0, 0) nm, so a
/// sticking contact at rest (no slip this step, no dashpot: beta = 0) pushes back with
/// -S_t sqrt(2) nm e_x, S_t = 8 G* sqrt(R* d) = 8 * 4e8 * sqrt(1e-3 * 1e-5) = 3.2e5 N/m
/// at d = 1e-5 m. Tolerance 1e-12 relative. Catches a projection that adds the normal part
/// instead of removing it, and one that loses the magnitude.
#[test]
fn tangential_history_is_rotated_into_the_tangent_plane() {
    let p = round_pair(1e6); // no sliding
    let n = Vector3::z();
    let mut h = Vector3::new(1e-9, 0.0, 1e-9);
    let f = p.evaluate(1e-5, &n, &Vector3::zeros(), &Vector3::zeros(), &mut h, 1e-7);
    let s_t = 3.2e5;
    let expect = Vector3::new(-s_t * 2f64.sqrt() * 1e-9, 0.0, 0.0);
    assert!(
        (f.tangential_on_2_n - expect).norm() < 1e-12 * expect.norm(),
        "tangential {:?}, expected {expect:?}",
        f.tangential_on_2_n
    );
    assert!((h - Vector3::new(2f64.sqrt() * 1e-9, 0.0, 0.0)).norm() < 1e-21);
}

/// When the contact slides, the history is reset so that spring plus tangential dashpot
/// carry exactly mu F_n: h = -(F_t + v_t eta_t) / S_t (SPEC.md section 3). Hand values for
/// the round pair at d = 1e-5 m with beta = -0.2, mu = 0.3, sliding at v_t = 1 m/s e_x over
/// dt = 1e-5 s from a zero history:
/// F_n = 4/3 * 1e9 * sqrt(1e-3) * 1e-7.5 = 4/3 N (no normal velocity, so no normal dashpot),
/// S_t = 3.2e5 N/m, eta_t = 2 sqrt(5/6) 0.2 sqrt(3.2e5 * 1e-5) = 0.653197 N s/m;
/// trial force -(3.2e5 * 1e-5) - 0.653197 = -3.853 N exceeds mu F_n = 0.4 N, so
/// F_t = -0.4 N e_x and h = -(-0.4 + 0.653197) / 3.2e5 = -7.91241e-7 m e_x.
/// Tolerance 1e-6 relative (the digits typed). Catches a reset with the dashpot's sign
/// flipped (+3.29e-6 m) or without the dashpot (+1.25e-6 m).
#[test]
fn sliding_resets_the_history_to_the_coulomb_limit() {
    let p = ContactPair {
        beta: -0.2,
        ..round_pair(0.3)
    };
    let n = Vector3::z();
    let mut h = Vector3::zeros();
    let v_t = Vector3::new(1.0, 0.0, 0.0);
    let f = p.evaluate(1e-5, &n, &v_t, &Vector3::zeros(), &mut h, 1e-5);
    assert!(rel(f.normal_n, 4.0 / 3.0) < 1e-12, "F_n {}", f.normal_n);
    assert!(
        (f.tangential_on_2_n - Vector3::new(-0.4, 0.0, 0.0)).norm() < 1e-12,
        "F_t {:?}",
        f.tangential_on_2_n
    );
    assert!(rel(h.x, -7.912_41e-7) < 1e-6, "history {h:?}");
    assert_eq!((h.y, h.z), (0.0, 0.0));
}
