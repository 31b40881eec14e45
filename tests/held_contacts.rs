//! A free sphere bouncing off a held one (SPEC.md section 3): a held particle is infinitely
//! heavy for the contact, so the dashpot's effective mass is the free sphere's own mass,
//! m* = m_free, and the set restitution e is reproduced (separation speed = e x approach
//! speed). The damping law (dashpot 2 sqrt(5/6) |beta| sqrt(S_n m*), beta = ln e /
//! sqrt(ln^2 e + pi^2)) reproduces e for any E*, R* and m* as long as m* is the true
//! effective mass. A one-dimensional integration of the law (Hertz plus dashpot, unclipped,
//! v = 0.1 m/s, time step 1e-10 s) gives e = 0.5000 with the true m*, 0.616 with m* halved
//! (the harmonic mean of two finite masses) and 0.787 with m* = m / 8 (the mass of a held
//! sphere of half the radius taken for the free one's).

mod spheres;

use agglomerate_fmu::model::{Constraint, Params, PlatenPath, World};
use nalgebra::Vector3;
use spheres::spheres_world;

const HOLD: PlatenPath = PlatenPath::LinearTo {
    displacement_m: 0.0,
};

/// Sphere 1 (radius r1, free) falls at `v` onto sphere 0 (radius r0, held); returns the
/// separation speed over the approach speed.
fn bounce(e: f64, r0: f64, r1: f64, v: f64) -> f64 {
    let params = Params {
        particle_restitution: e,
        ..Params::default()
    };
    let mut w = spheres_world(
        &params,
        &[Vector3::zeros(), Vector3::new(0.0, 0.0, r0 + r1 + 1e-6)],
        &[r0, r1],
    );
    w.set_platens_enabled(false);
    w.set_constraint(0, Constraint::Fixed);
    w.particles_mut().velocity_m_s[1] = Vector3::new(0.0, 0.0, -v);
    w.evaluate_forces();
    let gap = |w: &World| w.particles().position_m[1].z - (r0 + r1);
    let mut touched = false;
    for _ in 0..200_000 {
        w.advance(1e-7, &HOLD).unwrap();
        if gap(&w) < 0.0 {
            touched = true;
        } else if touched {
            return w.particles().velocity_m_s[1].z / v;
        }
    }
    panic!("no separation");
}

/// e = 0.5 and 0.9 on a held sphere of the same size, and e = 0.5 on a held sphere of half
/// the radius (1/8 of the mass: a dashpot with the held sphere's mass would be sqrt(8) = 2.8
/// times too weak). Tolerance 0.005 on e, as for two free spheres in `contact_world.rs` (the
/// separation is detected within one 0.1 us chunk of a contact lasting about 20 us, where
/// the speed no longer changes: the force is zero once apart).
#[test]
fn restitution_against_a_held_sphere() {
    let r = 2.0e-3;
    for (e, r0) in [(0.5, r), (0.9, r), (0.5, 0.5 * r)] {
        let got = bounce(e, r0, r, 0.1);
        println!("e = {e}, held radius {r0}: restitution {got:.5}");
        assert!((got - e).abs() < 0.005, "e = {e}, r0 = {r0}: {got}");
    }
}
