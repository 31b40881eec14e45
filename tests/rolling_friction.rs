//! Rolling friction in the world (SPEC.md section 3: constant directional torque
//! -mu_r R* F_n w/|w|, off by default): its sign and size on a sphere rolling without slip on
//! the bottom platen, under the top platen and over a second sphere. The contact law's unit
//! test checks the torque of one contact; these check that the world applies it to the right
//! bodies with the right signs. Written for the cargo-mutants survey of `src/model/world.rs`
//! (docs/testing.md); expected values are closed forms written here with the constants typed
//! from SPEC.md section 1 (r = 2 mm, E_p = 1.1 GPa, nu_p = 0.3, platen E = 182 GPa,
//! nu = 0.3).
//!
//! Each case rolls without slip (contact-point velocity zero, tangential history zero), so
//! right after a force evaluation the only torque is the rolling one. Tolerance 1e-9
//! relative (round-off only); a rolling torque added with the wrong sign, to the wrong body
//! or not at all is off by 100 % or more.

mod spheres;

use agglomerate_fmu::model::{Params, World};
use nalgebra::Vector3;
use spheres::{e_star_platen, e_star_pp, hertz_force, hertz_overlap, unbonded_world, R};

const MU_R: f64 = 0.05;
const OMEGA: f64 = 10.0;

/// Unbonded spheres of radius R at `centres`, rolling friction MU_R.
fn world(centres: &[Vector3<f64>]) -> World {
    let params = Params {
        rolling_friction: MU_R,
        ..Params::default()
    };
    unbonded_world(&params, centres)
}

fn assert_torque(got: Vector3<f64>, expect: Vector3<f64>, what: &str) {
    assert!(
        (got - expect).norm() < 1e-9 * expect.norm(),
        "{what}: torque {got:?}, expected {expect:?}"
    );
}

/// On the bottom platen: spin +w e_y, centre velocity +w r e_x (the contact point at -r e_z
/// is at rest). Rolling torque on the sphere -mu_r r F_n e_y (R* = r for a platen).
#[test]
fn rolling_on_the_bottom_platen() {
    let f_n = 0.05;
    // Sphere 0 sets the top platen high above (10 r), sphere 1 rolls on the bottom platen.
    let mut w = world(&[Vector3::new(10.0 * R, 0.0, 10.0 * R), Vector3::zeros()]);
    let d = hertz_overlap(f_n, e_star_platen(), R);
    let p = w.particles_mut();
    p.position_m[1].z -= d;
    p.angular_velocity_rad_s[1] = Vector3::new(0.0, OMEGA, 0.0);
    p.velocity_m_s[1] = Vector3::new(OMEGA * R, 0.0, 0.0);
    w.evaluate_forces();
    let f = hertz_force(d, e_star_platen(), R);
    assert_torque(
        w.particles().torque_n_m[1],
        Vector3::new(0.0, -MU_R * R * f, 0.0),
        "bottom platen",
    );
    assert_eq!(
        w.particles().torque_n_m[0],
        Vector3::zeros(),
        "untouched sphere"
    );
}

/// Under the top platen: spin +w e_y, centre velocity -w r e_x (the contact point at +r e_z
/// is at rest). Rolling torque on the sphere -mu_r r F_n e_y.
#[test]
fn rolling_under_the_top_platen() {
    let f_n = 0.05;
    // Sphere 0 sets the bottom platen far below (10 r), sphere 1 rolls under the top platen.
    let mut w = world(&[Vector3::new(10.0 * R, 0.0, -10.0 * R), Vector3::zeros()]);
    let d = hertz_overlap(f_n, e_star_platen(), R);
    let p = w.particles_mut();
    p.position_m[1].z += d;
    p.angular_velocity_rad_s[1] = Vector3::new(0.0, OMEGA, 0.0);
    p.velocity_m_s[1] = Vector3::new(-OMEGA * R, 0.0, 0.0);
    w.evaluate_forces();
    let f = hertz_force(d, e_star_platen(), R);
    assert_torque(
        w.particles().torque_n_m[1],
        Vector3::new(0.0, -MU_R * R * f, 0.0),
        "top platen",
    );
}

/// Sphere j above sphere i (platens off): j spins +w e_y and moves at +w r e_x, so its
/// contact point at -r e_z is at rest like i's. The relative rolling is w_j - w_i = w e_y;
/// the torque on j is -mu_r R* F_n e_y with R* = r/2, and i takes the opposite.
#[test]
fn rolling_over_a_second_sphere() {
    let f_n = 0.05;
    let mut w = world(&[Vector3::zeros(), Vector3::new(0.0, 0.0, 2.0 * R + 1e-6)]);
    w.set_platens_enabled(false);
    let d = hertz_overlap(f_n, e_star_pp(), 0.5 * R);
    let p = w.particles_mut();
    p.position_m[1].z = 2.0 * R - d;
    p.angular_velocity_rad_s[1] = Vector3::new(0.0, OMEGA, 0.0);
    p.velocity_m_s[1] = Vector3::new(OMEGA * R, 0.0, 0.0);
    w.evaluate_forces();
    let f = hertz_force(d, e_star_pp(), 0.5 * R);
    let t = MU_R * 0.5 * R * f;
    assert_torque(
        w.particles().torque_n_m[1],
        Vector3::new(0.0, -t, 0.0),
        "rolling sphere",
    );
    assert_torque(
        w.particles().torque_n_m[0],
        Vector3::new(0.0, t, 0.0),
        "lower sphere",
    );
}
