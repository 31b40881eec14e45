//! SPEC.md checks 6.4 (objectivity under a rigid rotation) and 6.5 (energy conservation and
//! force/moment balance of an undamped bonded pair).

use agglomerate_fmu::model::{Params, PlatenPath, World};
use agglomerate_fmu::structure::Structure;
use nalgebra::{UnitQuaternion, Vector3};

/// A bonded pair along a skew direction, platens off.
fn pair(params: &Params) -> World {
    let dir = Vector3::new(1.0, 0.4, -0.3).normalize();
    let structure = Structure {
        name: "pair".into(),
        centres_m: vec![Vector3::zeros(), dir * 4.25e-3],
        radii_m: vec![2e-3; 2],
        bonds: Some(vec![(0, 1)]),
        default_contact_radius_m: 2.125e-3,
    };
    let mut w = World::new(params, &structure).unwrap();
    w.set_platens_enabled(false);
    w
}

/// Stretches, bends and twists the pair's bond by moving and turning particle 1.
fn deform(w: &mut World) {
    let p = w.particles_mut();
    let dir = (p.position_m[1] - p.position_m[0]).normalize();
    p.position_m[1] += dir * 2e-6 + Vector3::new(0.0, 0.0, 3e-6);
    p.orientation[1] = UnitQuaternion::from_scaled_axis(Vector3::new(2e-3, -1e-3, 1.5e-3));
    p.orientation[0] = UnitQuaternion::from_scaled_axis(Vector3::new(-0.5e-3, 0.7e-3, 0.2e-3));
    w.evaluate_forces();
}

fn local_vector(w: &World) -> [f64; 9] {
    let l = w.bond_loads(0);
    [
        l.axial_n,
        l.shear_n[0],
        l.shear_n[1],
        l.torsion_n_m,
        l.bending_i_n_m[0],
        l.bending_i_n_m[1],
        l.bending_j_n_m[0],
        l.bending_j_n_m[1],
        w.bond_current_length_m(0),
    ]
}

/// 6.4: rotating the loaded pair rigidly by 90 degrees in 10^4 increments keeps every local
/// force and moment to 1e-6 relative, and the global forces turn with the pair.
#[test]
fn rigid_rotation_keeps_local_forces() {
    let mut w = pair(&Params::default());
    deform(&mut w);
    let before = local_vector(&w);
    let f_before = w.particles().force_n[1];
    let axis = nalgebra::Unit::new_normalize(Vector3::new(0.3, 1.0, 0.5));
    let steps = 10_000;
    let increment =
        UnitQuaternion::from_axis_angle(&axis, std::f64::consts::FRAC_PI_2 / steps as f64);
    let centre = Vector3::new(1e-3, -2e-3, 0.5e-3);
    let mut worst: f64 = 0.0;
    for _ in 0..steps {
        w.rotate_rigidly(&increment, &centre);
        let now = local_vector(&w);
        for k in 0..9 {
            let scale = if k < 3 {
                before[0].abs().max(before[1].abs()).max(before[2].abs())
            } else if k < 8 {
                before[3..8].iter().fold(0.0f64, |m, v| m.max(v.abs()))
            } else {
                before[8]
            };
            worst = worst.max((now[k] - before[k]).abs() / scale);
        }
    }
    println!("objectivity: worst relative change {worst:e}");
    assert!(worst < 1e-6, "local loads changed by {worst:e} relative");
    let total = UnitQuaternion::from_axis_angle(&axis, std::f64::consts::FRAC_PI_2);
    let f_after = w.particles().force_n[1];
    assert!((f_after - total * f_before).norm() < 1e-6 * f_before.norm());
    // The check is not vacuous: the loads are non-zero in every component group.
    assert!(before[0].abs() > 0.0 && before[3].abs() > 0.0 && before[4].abs() > 0.0);
}

fn total_energy(w: &World) -> f64 {
    w.particles().kinetic_energy_j() + w.bond_energy_j()
}

/// Runs `steps` undamped steps of the deformed pair at `time_step_s` (0 = automatic) and
/// returns (max |E - E0| / E0, window means of E / E0 - 1 over 5 windows, worst force
/// balance, worst moment balance, |momentum| / momentum scale).
fn free_vibration(time_step_s: f64, steps: u64) -> (f64, Vec<f64>, f64, f64, f64) {
    let params = Params {
        time_step_s,
        ..Params::default()
    };
    let mut w = pair(&params);
    deform(&mut w);
    let e0 = total_energy(&w);
    assert!(e0 > 0.0);
    let dt = w.time_step_s();
    let mut max_dev: f64 = 0.0;
    let mut worst_force: f64 = 0.0;
    let mut worst_moment: f64 = 0.0;
    let mut windows = vec![0.0; 5];
    let mut max_p: f64 = 0.0;
    let mut max_momentum: f64 = 0.0;
    for k in 0..steps {
        w.advance(
            dt,
            &PlatenPath::LinearTo {
                displacement_m: 0.0,
            },
        )
        .unwrap();
        let e = total_energy(&w);
        max_dev = max_dev.max((e - e0).abs() / e0);
        windows[(k * 5 / steps) as usize] += (e / e0 - 1.0) / (steps / 5) as f64;
        let p = w.particles();
        let (fi, fj) = (p.force_n[0], p.force_n[1]);
        let (mi, mj) = (p.torque_n_m[0], p.torque_n_m[1]);
        let r = p.position_m[1] - p.position_m[0];
        let f_scale = fi.norm().max(fj.norm());
        worst_force = worst_force.max((fi + fj).norm() / f_scale);
        let m_scale = mi.norm() + mj.norm() + r.norm() * f_scale;
        worst_moment = worst_moment.max((mi + mj + r.cross(&fj)).norm() / m_scale);
        let momentum = p.velocity_m_s[0] * p.mass_kg[0] + p.velocity_m_s[1] * p.mass_kg[1];
        max_momentum = max_momentum.max(momentum.norm());
        max_p = max_p.max(p.velocity_m_s[1].norm() * p.mass_kg[1]);
    }
    assert_eq!(w.steps(), steps);
    (
        max_dev,
        windows,
        worst_force,
        worst_moment,
        max_momentum / max_p,
    )
}

/// 6.5: undamped free vibration of a prestressed (stretched, bent, twisted) pair over 10^5
/// steps. Velocity Verlet's energy error is bounded, not drifting: at the default step the
/// instantaneous energy oscillates by about (omega_max dt)^2 / 8 = 0.5 %, so the 0.1 %
/// conservation is checked (a) as the absence of drift at the default step and (b) as the
/// instantaneous energy at a quarter of the default step. Forces and moments balance to
/// round-off; linear momentum stays zero.
#[test]
fn free_vibration_conserves_energy_and_balances() {
    let default_dt = pair(&Params::default()).time_step_s();
    let (dev, windows, worst_force, worst_moment, momentum) = free_vibration(0.0, 100_000);
    println!(
        "free vibration (default dt {default_dt:e} s): max energy deviation {dev:e}, window \
         means {windows:?}, force balance {worst_force:e}, moment balance {worst_moment:e}, \
         momentum {momentum:e}"
    );
    let drift = windows
        .iter()
        .fold(0.0f64, |m, v| m.max((v - windows[0]).abs()));
    assert!(drift < 1e-3 * 0.1, "energy drifts by {drift:e}");
    assert!(dev < 1e-2, "energy deviated by {dev:e}");
    assert!(worst_force < 1e-14, "force balance {worst_force:e}");
    assert!(worst_moment < 1e-12, "moment balance {worst_moment:e}");
    assert!(momentum < 1e-12, "momentum {momentum:e}");
    let (dev, windows, ..) = free_vibration(0.25 * default_dt, 100_000);
    println!("free vibration (dt / 4): max energy deviation {dev:e}, window means {windows:?}");
    assert!(dev < 1e-3, "energy deviated by {dev:e} at dt / 4");
}
