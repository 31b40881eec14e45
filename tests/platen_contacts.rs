//! The top platen's contact (SPEC.md section 3): the moving platen's velocity in the contact
//! dashpot, and the frictional torque of a sphere spinning against it. `contact_world.rs`
//! checks friction and torque on the bottom platen only. Also the platens' candidate list
//! (a sphere reaches a platen whether it or the platen moves) and the platen contacts'
//! reported points. Written for the cargo-mutants surveys of `src/model/world.rs` and
//! `src/model/platen.rs` (docs/testing.md); every expected value is a closed form written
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

/// Free spheres at `centres` with restitution 1 (no dashpots) everywhere.
fn elastic_world(centres: &[Vector3<f64>]) -> World {
    let params = Params {
        platen_restitution: 1.0,
        particle_restitution: 1.0,
        ..Params::default()
    };
    unbonded_world(&params, centres)
}

/// The platens' candidate list (the particles that can reach a platen) follows a particle
/// that moves to a platen standing still: sphere 2 starts 4 mm above the bottom platen and
/// 4 mm under the top one (out of reach of both: the reach is the neighbour list's skin,
/// 0.2 r = 0.4 mm, and the list takes gaps below 1.5 and 2.5 reach) and moves down at
/// v = 1 m/s; spheres 0 and 1, 20 r aside, only set the heights of the platens (they touch
/// them with zero overlap and never move). With restitution 1 the impact on the fixed
/// platen is elastic: after 6 ms (4 ms of fall, about 40 us of contact, 2 ms up) sphere 2
/// moves up at v, closed form, within 1 % (velocity Verlet resolves the contact in about 17
/// default steps of 2.3 us; measured +6e-4), about 2 mm above the platen. The platens stand 0.1 m above the origin (every z
/// positive). Catches a list refreshed only when the particle count changes or the top
/// platen moves, not when the neighbour list is rebuilt (sphere 2 falls through the
/// platen), a bottom gap computed as (z - r) + z_bottom, and an out-of-range read when the
/// list's last particle leaves it (sphere 2, the highest index, leaves on its way up).
#[test]
fn a_sphere_moving_to_a_platen_standing_still_bounces_off_it() {
    let (z0, gap, v) = (0.1, 4e-3, 1.0);
    let mut w = elastic_world(&[
        Vector3::new(20.0 * R, 0.0, z0 + R),
        Vector3::new(-20.0 * R, 0.0, z0 + R + 2.0 * gap),
        Vector3::new(0.0, 0.0, z0 + R + gap),
    ]);
    assert!((w.platens().bottom_z_m - z0).abs() < 1e-15);
    assert!((w.platens().top_z_m() - (z0 + 2.0 * R + 2.0 * gap)).abs() < 1e-15);
    assert_eq!(w.platens().candidates, vec![0, 1]);
    w.particles_mut().velocity_m_s[2] = Vector3::new(0.0, 0.0, -v);
    let hold = PlatenPath::LinearTo {
        displacement_m: 0.0,
    };
    for _ in 0..60 {
        w.advance(1e-4, &hold).unwrap();
    }
    let p = w.particles();
    let (z, v_z) = (p.position_m[2].z, p.velocity_m_s[2].z);
    println!("rebound {v_z} m/s, {:e} m above the platen", z - R - z0);
    assert!(
        (v_z - v).abs() < 1e-2 * v,
        "sphere 2 at {v_z} m/s, expected +{v} m/s"
    );
    assert!(
        z - R - z0 > 1.5e-3,
        "sphere 2 {:e} m above the platen",
        z - R - z0
    );
    assert_eq!(w.platens().candidates, vec![0, 1]);
}

/// The candidate list follows the top platen coming down to a particle that stands still
/// (no neighbour-list rebuild refreshes it): sphere 2 rests 4 mm under the top platen and
/// far above the bottom one; the platen comes down at v = 0.4 m/s for 12 ms and hits it
/// after 10 ms. Elastic (restitution 1) impact with a wall moving at v: in the wall's frame
/// the sphere arrives at v and leaves at v, so it leaves at 2 v down, closed form, within
/// 1 % (as above; measured -1e-5). The top platen starts at z = 1 mm and passes z = 0 before it reaches
/// the sphere (top at z = -3 mm). Sphere 1, which set the top platen's height, is moved
/// 24 mm down before the first step (one rebuild, then nothing moves until the impact);
/// sphere 0, 20 r aside, sets the bottom platen at -52 mm. Catches a refresh after the
/// platen came down by more than one reach that never happens (`==` for `>`), and the
/// descent measured as z_last + z_now or z_last / z_now, which stop refreshing once the
/// platen nears or passes z = 0 (the sphere is never hit and stays at rest).
#[test]
fn the_top_platen_coming_down_hits_a_sphere_at_rest() {
    let (z_top, gap, v) = (1e-3, 4e-3, 0.4);
    let mut w = elastic_world(&[
        Vector3::new(20.0 * R, 0.0, -50e-3),
        Vector3::new(-20.0 * R, 0.0, z_top - R),
        Vector3::new(0.0, 0.0, z_top - R - gap),
    ]);
    assert!((w.platens().top_z_m() - z_top).abs() < 1e-15);
    w.particles_mut().position_m[1].z = -25e-3;
    let t = 12e-3;
    let down = PlatenPath::LinearTo {
        displacement_m: v * t,
    };
    w.advance(t, &down).unwrap();
    let v_z = w.particles().velocity_m_s[2].z;
    println!("sphere 2 leaves at {v_z} m/s");
    assert!(
        (v_z + 2.0 * v).abs() < 1e-2 * 2.0 * v,
        "sphere 2 at {v_z} m/s, expected -{} m/s",
        2.0 * v
    );
}

/// The contact reports place a platen contact on the platen's surface, under (or over) the
/// sphere's centre, with the Hertz force of its overlap: sphere 0 pressed d = 1 um into the
/// bottom platen at z = 10 mm, sphere 1 (20 r aside) d into the top one at z = 10 mm + 21 r
/// (both at rest: no dashpot; 1e-9 relative for the force, 1e-15 m for the point). Catches
/// a contact point at a constant height instead of the platen's surface.
#[test]
fn contact_reports_put_platen_contacts_on_the_platen_surface() {
    use agglomerate_fmu::model::ContactPartner;
    let (z0, d) = (10e-3, 1e-6);
    let mut w = unbonded_world(
        &Params::default(),
        &[
            Vector3::new(0.0, 0.0, z0 + R),
            Vector3::new(20.0 * R, 3.0 * R, z0 + 20.0 * R),
        ],
    );
    let p = w.particles_mut();
    p.position_m[0].z -= d;
    p.position_m[1].z += d;
    w.evaluate_forces();
    let reports = w.contact_reports();
    assert_eq!(reports.len(), 2, "{reports:?}");
    let expect = [
        (0, ContactPartner::BottomPlaten, Vector3::new(0.0, 0.0, z0)),
        (
            1,
            ContactPartner::TopPlaten,
            Vector3::new(20.0 * R, 3.0 * R, z0 + 21.0 * R),
        ),
    ];
    for (c, (i, partner, point)) in reports.iter().zip(expect) {
        assert_eq!((c.i, c.partner), (i, partner), "{c:?}");
        assert!(
            (c.point_m - point).norm() < 1e-15,
            "{c:?}, expected {point:?}"
        );
        assert!(
            spheres::rel(c.normal_force_n, hertz_force(d)) < 1e-9,
            "{c:?}"
        );
        assert!(c.tangential_force_n.abs() < 1e-15, "{c:?}");
    }
}
