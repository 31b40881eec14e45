//! The top platen's contact (SPEC.md section 3): the moving platen's velocity in the contact
//! dashpot, and the frictional torque of a sphere spinning against it. `contact_world.rs`
//! checks friction and torque on the bottom platen only. Written for the cargo-mutants survey
//! of `src/model/world.rs` (docs/testing.md); every expected value is a closed form written
//! here with the material constants typed from SPEC.md section 1: r = 2 mm,
//! E_p = 1.1 GPa, nu_p = 0.3, platen E = 182 GPa, nu = 0.3, friction 0.3.

mod spheres;

use agglomerate_fmu::model::{Params, PlatenPath, World};
use nalgebra::Vector3;
use spheres::{e_star_platen, unbonded_world, R};

/// Hertz force (N) of a particle-platen overlap `d` (m): R* = r.
fn hertz_force(d: f64) -> f64 {
    spheres::hertz_force(d, e_star_platen(), R)
}

/// Hertz overlap (m) of a particle-platen contact carrying `f_n` (N).
fn hertz_overlap(f_n: f64) -> f64 {
    spheres::hertz_overlap(f_n, e_star_platen(), R)
}

/// Sphere 0 at the origin, pressed up into the top platen by the external force `f_n` at its
/// Hertz overlap; sphere 1 far below and to the side (it only sets the bottom platen's
/// height, 10 r below sphere 0, and never touches anything).
fn sphere_under_top_platen(params: &Params, f_n: f64) -> World {
    let mut w = unbonded_world(
        params,
        &[Vector3::zeros(), Vector3::new(10.0 * R, 0.0, -10.0 * R)],
    );
    let top = w.platens().top_z_m();
    assert!((top - R).abs() < 1e-15, "top platen at {top} m, expected r");
    let p = w.particles_mut();
    p.position_m[0].z += hertz_overlap(f_n);
    p.initial_position_m[0].z = p.position_m[0].z;
    p.external_force_n[0] = Vector3::new(0.0, 0.0, f_n);
    w.evaluate_forces();
    w
}

/// The top platen moves down at v = 10 mm/s and the sphere moves with it (same velocity,
/// the Hertz overlap of F_n, F_n balancing the contact): the relative normal velocity is
/// zero, so the dashpot carries nothing and the top reaction stays the Hertz force F_n of
/// the unchanged overlap. Tolerance 1e-6 relative (round-off of 2000 steps). A relative
/// velocity that adds the platen's velocity instead of subtracting it (2 v) adds a dashpot
/// force of about 18 % of F_n.
#[test]
fn sphere_moving_with_the_top_platen_feels_no_dashpot() {
    let params = Params::default(); // platen restitution 0.9: the dashpot is on
    let f_n = 0.01;
    let v = 0.01;
    let mut w = sphere_under_top_platen(&params, f_n);
    // Forces as evaluated at rest (balanced): the first half kick adds nothing, and from
    // the first step on sphere and platen move alike.
    w.particles_mut().velocity_m_s[0] = Vector3::new(0.0, 0.0, -v);
    let chunk = 1e-5;
    for k in 1..=20 {
        let path = PlatenPath::LinearTo {
            displacement_m: v * chunk * k as f64,
        };
        w.advance(chunk, &path).unwrap();
        let o = w.observables();
        let p = w.particles();
        let overlap = (p.position_m[0].z + R) - w.platens().top_z_m();
        assert!(
            (overlap - hertz_overlap(f_n)).abs() < 1e-6 * hertz_overlap(f_n),
            "step {k}: overlap {overlap:e} m, expected {:e} m",
            hertz_overlap(f_n)
        );
        assert!(
            (o.reaction_force_n - f_n).abs() < 1e-6 * f_n,
            "step {k}: top reaction {} N, expected {f_n} N",
            o.reaction_force_n
        );
        assert!((p.velocity_m_s[0].z + v).abs() < 1e-6 * v);
    }
}

/// A sphere spinning about +y against the top platen in fast sliding (contact speed
/// r w = 2 m/s): its contact point at +r e_z moves along +x, so the friction force there is
/// -mu F_n e_x and the torque (r e_z) x (-mu F_n e_x) = -mu F_n r e_y, against the spin.
/// Restitution 1 (no dashpots), F_n the Hertz force of the current overlap; tolerance 1e-9
/// relative (round-off only). Catches a torque arm on the wrong side of the sphere (+mu F_n r),
/// a friction force of the wrong sign and a lost Coulomb limit on the top platen.
#[test]
fn frictional_torque_against_the_top_platen() {
    let mu = 0.3;
    let omega = 1000.0;
    let params = Params {
        platen_restitution: 1.0,
        particle_restitution: 1.0,
        ..Params::default()
    };
    let mut w = sphere_under_top_platen(&params, 0.01);
    w.particles_mut().angular_velocity_rad_s[0] = Vector3::new(0.0, omega, 0.0);
    w.evaluate_forces();
    let hold = PlatenPath::LinearTo {
        displacement_m: 0.0,
    };
    for _ in 0..5 {
        w.advance(w.time_step_s(), &hold).unwrap();
        let p = w.particles();
        let d_now = (p.position_m[0].z + R) - w.platens().top_z_m();
        let expect = mu * hertz_force(d_now) * R;
        let torque = p.torque_n_m[0];
        assert!(
            (torque - Vector3::new(0.0, -expect, 0.0)).norm() < 1e-9 * expect,
            "torque {torque:?}, expected -{expect:e} e_y"
        );
        // The friction force on the sphere, -mu F_n e_x (its x component is the only one).
        let f_x = p.force_n[0].x;
        assert!(
            (f_x + mu * hertz_force(d_now)).abs() < 1e-9 * mu * hertz_force(d_now),
            "friction {f_x:e} N"
        );
        assert!(p.angular_velocity_rad_s[0].y < omega, "spin must slow down");
    }
}
