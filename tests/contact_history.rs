//! The tangential history of a contact starts from zero each time the contact starts
//! (SPEC.md section 3: the Mindlin spring's displacement is accumulated over the life of
//! one contact). Held spheres (`Constraint::Fixed`: they keep the velocity set, their
//! positions stay) give an exact history: v h per step along a fixed normal.
//!
//! Reference values (SPEC.md section 1): r = 2 mm, G_p = E_p / (2 (1 + nu_p)) = 1.1e9 / 2.6 Pa,
//! nu_p = 0.3; platen G = 70 GPa, nu = 0.3. Mindlin tangential stiffness S_t = 8 G* a,
//! a = sqrt(R* d); particle-particle G* = G_p / (2 (2 - nu_p)), R* = r / 2;
//! particle-platen 1/G* = (2 - nu_p)/G_p + (2 - nu)/G_platen, R* = r.

mod spheres;

use agglomerate_fmu::model::{Constraint, Params, PlatenPath, World};
use nalgebra::Vector3;
use spheres::{g_star_platen, unbonded_world, G_P, NU_P, R};

/// Holds particle `k` and slides it sideways at `v` (m/s) for `t` (s): history v t.
fn slide(w: &mut World, k: usize, v: f64, t: f64) {
    w.particles_mut().velocity_m_s[k] = Vector3::new(v, 0.0, 0.0);
    let hold = PlatenPath::LinearTo {
        displacement_m: w.platen_displacement_m(),
    };
    w.advance(t, &hold).unwrap();
    w.particles_mut().velocity_m_s[k] = Vector3::zeros();
    w.evaluate_forces();
}

/// Sphere 1 on sphere 0 (both held), overlap 1 um: sliding 1 mm/s for 0.1 ms stores
/// 1e-7 m, a tangential force S_t 1e-7 = 3.1e-3 N (below mu F_n = 7.7e-3 N: sticks), within
/// 1e-6 relative (exact accumulation, rounding only). Lifted off by 0.1 um (the contact
/// ends) and put back: the tangential force is zero (no stale history), to 1e-15 N.
#[test]
fn particle_particle_history_restarts_with_each_contact() {
    let d = 1e-6;
    let mut w = unbonded_world(
        &Params::default(),
        &[Vector3::zeros(), Vector3::new(0.0, 0.0, 2.0 * R + 1e-6)],
    );
    w.set_platens_enabled(false);
    w.set_constraint(0, Constraint::Fixed);
    w.set_constraint(1, Constraint::Fixed);
    w.particles_mut().position_m[1].z = 2.0 * R - d;
    let (v, t) = (1e-3, 1e-4);
    slide(&mut w, 1, v, t);
    let g_star = G_P / (2.0 * (2.0 - NU_P));
    let s_t = 8.0 * g_star * (R / 2.0 * d).sqrt();
    let f_x = w.particles().force_n[1].x;
    assert!(
        (f_x.abs() - s_t * v * t).abs() < 1e-6 * s_t * v * t,
        "stored {f_x} vs {}",
        s_t * v * t
    );
    w.particles_mut().position_m[1].z = 2.0 * R + 1e-7;
    w.evaluate_forces();
    assert_eq!(w.particles().force_n[1], Vector3::zeros());
    w.particles_mut().position_m[1].z = 2.0 * R - d;
    w.evaluate_forces();
    let f = w.particles().force_n[1];
    assert!(f.x.abs() < 1e-15 && f.z > 0.0, "stale history: {f:?}");
}

/// The same on each platen: a held sphere pressed 1 um into it, slid 1 mm/s for 0.1 ms
/// (S_t 1e-7 = 8.8e-3 N, below mu F_n = 2.2e-2 N), lifted off and put back: zero
/// tangential force. Sphere 0 sits on the bottom platen (z = r), sphere 1 far above and
/// aside touches the top platen (at 21 r); each is out of reach of the other's platen.
#[test]
fn particle_platen_history_restarts_with_each_contact() {
    for (k, z_touch, into) in [(0, R, -1.0), (1, 20.0 * R, 1.0)] {
        platen_history(k, z_touch, into);
    }
}

/// Sphere `k` touching its platen at centre height `z_touch`, pressed in along `into` (+1:
/// up into the top platen, -1: down into the bottom one).
fn platen_history(k: usize, z_touch: f64, into: f64) {
    let d = 1e-6;
    let mut w = unbonded_world(
        &Params::default(),
        &[
            Vector3::new(0.0, 0.0, R),
            Vector3::new(-20.0 * R, 0.0, 20.0 * R),
        ],
    );
    assert_eq!(w.platens().bottom_z_m, 0.0);
    w.set_constraint(k, Constraint::Fixed);
    w.particles_mut().position_m[k].z = z_touch + into * d;
    let (v, t) = (1e-3, 1e-4);
    slide(&mut w, k, v, t);
    let g_star = g_star_platen();
    let s_t = 8.0 * g_star * (R * d).sqrt();
    let f_x = w.particles().force_n[k].x;
    assert!(
        (f_x.abs() - s_t * v * t).abs() < 1e-6 * s_t * v * t,
        "platen contact of {k}: stored {f_x} vs {}",
        s_t * v * t
    );
    w.particles_mut().position_m[k].z = z_touch - into * 1e-7;
    w.evaluate_forces();
    assert_eq!(w.particles().force_n[k], Vector3::zeros());
    w.particles_mut().position_m[k].z = z_touch + into * d;
    w.evaluate_forces();
    let f = w.particles().force_n[k];
    assert!(
        f.x.abs() < 1e-15 && f.z * into < 0.0,
        "platen contact of {k}: stale history: {f:?}"
    );
}

/// A platen contact's history survives a refresh of the platens' candidate list while the
/// contact lasts: sphere 1 (held) pressed 1 um into the bottom platen is slid at 0.1 mm/s
/// for 1 ms (history 1e-7 m, force S_t 1e-7 = 8.8e-3 N, below mu F_n: sticks), while
/// sphere 2 flies past far above at 1 m/s: it moves 1 mm, the neighbour list is rebuilt
/// about every 0.2 mm (half its skin 0.2 r), and each rebuild refreshes the candidate list
/// [0, 1] (sphere 0, held, sets the top platen at 21 r). The force is S_t v t within 1e-6
/// relative, as without refreshes. Catches a refresh that resets the history of a particle
/// that stays in the list (a broken merge of the old and new lists).
#[test]
fn platen_history_survives_a_refresh_of_the_candidates() {
    let d = 1e-6;
    let mut w = unbonded_world(
        &Params::default(),
        &[
            Vector3::new(-20.0 * R, 0.0, 20.0 * R),
            Vector3::new(0.0, 0.0, R),
            Vector3::new(0.0, 20.0 * R, 10.0 * R),
        ],
    );
    assert_eq!(w.platens().bottom_z_m, 0.0);
    w.set_constraint(0, Constraint::Fixed);
    w.set_constraint(1, Constraint::Fixed);
    w.particles_mut().position_m[1].z = R - d;
    w.particles_mut().velocity_m_s[2] = Vector3::new(1.0, 0.0, 0.0);
    let (v, t) = (1e-4, 1e-3);
    slide(&mut w, 1, v, t);
    assert_eq!(w.platens().candidates, vec![0, 1]);
    assert!(
        w.particles().position_m[2].x > 0.9e-3,
        "sphere 2 did not fly"
    );
    let s_t = 8.0 * g_star_platen() * (R * d).sqrt();
    let f_x = w.particles().force_n[1].x;
    assert!(
        (f_x.abs() - s_t * v * t).abs() < 1e-6 * s_t * v * t,
        "stored {f_x} vs {}",
        s_t * v * t
    );
}
