//! The world's time integration without contacts (SPEC.md section 4, velocity Verlet): a
//! free sphere under gravity, under a constant external force and under a constant external
//! torque, and a sphere held by the top platen. Every expected value is a closed form
//! written here (constant acceleration: velocity Verlet is exact up to rounding).
//!
//! Reference values (r = 2 mm, rho = 1200 kg/m^3, typed from SPEC.md section 1):
//! m = rho 4/3 pi r^3 = 4.0212e-5 kg, I = 2/5 m r^2 = 6.4340e-11 kg m^2.

mod spheres;

use agglomerate_fmu::model::{Constraint, Params, PlatenPath, World};
use nalgebra::{UnitQuaternion, Vector3};
use spheres::{inertia, mass, unbonded_world};

/// One unbonded sphere at the origin, platens off (no contact of any kind).
fn lone_sphere(params: &Params) -> World {
    let mut w = unbonded_world(params, &[Vector3::zeros()]);
    w.set_platens_enabled(false);
    w
}

const HOLD: PlatenPath = PlatenPath::LinearTo {
    displacement_m: 0.0,
};

/// Free fall: z(t) = -g t^2 / 2, v(t) = -g t, and the force on the sphere is -m g e_z.
/// Tolerance 1e-9 relative: constant acceleration is integrated exactly by velocity Verlet,
/// only rounding over ~1e4 steps remains. Catches gravity pointing up (+z) or missing,
/// and a gravity force not proportional to the mass; the observables' time and kinetic
/// energy.
#[test]
fn free_fall_under_gravity() {
    let g = 9.81;
    let params = Params {
        gravity_m_s2: g,
        ..Params::default()
    };
    let mut w = lone_sphere(&params);
    w.evaluate_forces();
    let f = w.particles().force_n[0];
    assert!(
        (f.z + mass() * g).abs() < 1e-12 * mass() * g && f.x == 0.0 && f.y == 0.0,
        "{f:?}"
    );
    let t = 1e-3;
    w.advance(t, &HOLD).unwrap();
    let p = w.particles();
    let z = -0.5 * g * t * t;
    let v = -g * t;
    assert!(
        (p.position_m[0].z - z).abs() < 1e-9 * z.abs(),
        "z = {} vs {z}",
        p.position_m[0].z
    );
    assert!(
        (p.velocity_m_s[0].z - v).abs() < 1e-9 * v.abs(),
        "v = {} vs {v}",
        p.velocity_m_s[0].z
    );
    // The observables: the time reached (exact: the last sub-step ends at t) and the
    // kinetic energy m v^2 / 2 (no rotation), 1e-9 relative.
    let o = w.observables();
    assert_eq!(o.time_s, t);
    let ke = 0.5 * mass() * v * v;
    assert!(
        (o.kinetic_energy_j - ke).abs() < 1e-9 * ke,
        "{} vs {ke}",
        o.kinetic_energy_j
    );
}

/// A constant external force F and torque T on a free sphere (no gravity):
/// x(t) = F t^2 / (2 m), v = F t / m; w = T t / I about the torque's axis, turned by the
/// angle T t^2 / (2 I). Tolerance 1e-9 relative as above. Catches a wrong mass or moment of
/// inertia (I = 2/5 m r^2), a half kick missing or doubled, a drift with the wrong sign.
#[test]
fn constant_force_and_torque_on_a_free_sphere() {
    let params = Params::default();
    let mut w = lone_sphere(&params);
    // 1e-7 N on 4e-5 kg: 2.5e-3 m/s^2, 1.2e-9 m in 1 ms; 1e-12 N m: 15.5 rad/s^2.
    let (f, tq) = (1e-7, 1e-12);
    w.particles_mut().external_force_n[0] = Vector3::new(f, 0.0, 0.0);
    w.particles_mut().external_torque_n_m[0] = Vector3::new(0.0, 0.0, tq);
    w.evaluate_forces();
    let t = 1e-3;
    w.advance(t, &HOLD).unwrap();
    let p = w.particles();
    let x = f * t * t / (2.0 * mass());
    let v = f * t / mass();
    let omega = tq * t / inertia();
    let angle = tq * t * t / (2.0 * inertia());
    assert!(
        (p.position_m[0].x - x).abs() < 1e-9 * x,
        "x {}",
        p.position_m[0].x
    );
    assert!(
        (p.velocity_m_s[0].x - v).abs() < 1e-9 * v,
        "v {}",
        p.velocity_m_s[0].x
    );
    assert!(p.position_m[0].yz().norm() == 0.0);
    let w_z = p.angular_velocity_rad_s[0].z;
    assert!((w_z - omega).abs() < 1e-9 * omega, "w {w_z} vs {omega}");
    // The orientation: a rotation about +z by `angle` (the exponential map of each step's
    // w h, summed; same axis, so it adds exactly up to rounding).
    let q: UnitQuaternion<f64> = p.orientation[0];
    let (axis, got) = q.axis_angle().unwrap();
    assert!((axis.z - 1.0).abs() < 1e-12, "axis {axis:?}");
    assert!((got - angle).abs() < 1e-9 * angle, "angle {got} vs {angle}");
    // The observables' kinetic energy with both terms: m v^2 / 2 + I w^2 / 2, 1e-9
    // relative (here 1.24e-16 J + 7.77e-21 J: the rotational term is 6e-5 of the sum, far
    // above the tolerance). Catches a kinetic energy that drops, subtracts or mis-weights
    // the rotational term (free fall above has no rotation).
    let ke = 0.5 * mass() * v * v + 0.5 * inertia() * omega * omega;
    let got_ke = w.observables().kinetic_energy_j;
    assert!((got_ke - ke).abs() < 1e-9 * ke, "{got_ke} vs {ke}");
}

/// A constant external force and torque with no zero component, F = (1, -2, 3) 1e-7 N and
/// T = (1, 2, -1) 1e-12 N m, on a free sphere (no gravity): v = F t / m and w = T t / I in
/// every component (a sphere's inertia is isotropic, so w does not depend on the
/// orientation), 1e-9 relative as above. Catches a force reset that takes such loads for
/// none (the test for "no external loads" on the bits of each component, inverted, skips
/// exactly the loads whose components are all non-zero; the tests above have zeros).
#[test]
fn a_load_without_zero_components_is_applied() {
    let params = Params::default();
    let mut w = lone_sphere(&params);
    let f = Vector3::new(1e-7, -2e-7, 3e-7);
    let tq = Vector3::new(1e-12, 2e-12, -1e-12);
    w.particles_mut().external_force_n[0] = f;
    w.particles_mut().external_torque_n_m[0] = tq;
    w.evaluate_forces();
    let t = 1e-3;
    w.advance(t, &HOLD).unwrap();
    let p = w.particles();
    let (v, omega) = (f * (t / mass()), tq * (t / inertia()));
    for k in 0..3 {
        let (gv, gw) = (p.velocity_m_s[0][k], p.angular_velocity_rad_s[0][k]);
        assert!(
            (gv - v[k]).abs() < 1e-9 * v[k].abs(),
            "v[{k}] {gv} vs {}",
            v[k]
        );
        assert!(
            (gw - omega[k]).abs() < 1e-9 * omega[k].abs(),
            "w[{k}] {gw} vs {}",
            omega[k]
        );
    }
}

/// A sphere held by the top platen moves with it: after a ramp to u over D its centre is
/// at z0 - u and its velocity is -(u / D) e_z (SPEC.md section 4: held particles follow
/// the platen, the commanded displacement pointing down). Exact up to rounding (1e-12).
/// Catches the platen moving up, a velocity of the wrong sign or size.
#[test]
fn sphere_held_by_the_top_platen_follows_it() {
    let params = Params::default();
    let mut w = lone_sphere(&params);
    w.set_constraint(0, Constraint::TopPlaten);
    w.evaluate_forces();
    // 10 um over 1 ms: 1e-2 m/s, below the platen speed limit.
    let (u, d) = (1e-5, 1e-3);
    w.advance(d, &PlatenPath::LinearTo { displacement_m: u })
        .unwrap();
    let p = w.particles();
    assert!(
        (p.position_m[0].z + u).abs() < 1e-12 * u,
        "{:?}",
        p.position_m[0]
    );
    let v = p.velocity_m_s[0];
    assert!(
        (v.z + u / d).abs() < 1e-9 * (u / d) && v.x == 0.0 && v.y == 0.0,
        "{v:?}"
    );
}
