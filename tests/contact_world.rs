//! World-level contact checks (SPEC.md section 3): full dynamic simulations of unbonded
//! spheres, with every expected value from a closed form written here and the material
//! constants typed from SPEC.md section 1 (never from the code's own helpers).
//! The reference values (m, I, E*, G*) are in `spheres/mod.rs`.

mod spheres;

use agglomerate_fmu::model::{Params, PlatenPath, World};
use nalgebra::Vector3;
use spheres::{
    check_head_on_impact_found_by_a_rebuild, e_star_platen, e_star_pp, g_star_platen, hertz_force,
    hertz_overlap, mass, rel, unbonded_world, R,
};

const HOLD: PlatenPath = PlatenPath::LinearTo {
    displacement_m: 0.0,
};

/// Two free spheres approach head-on at relative speed `v` along z (platens off); returns
/// (contact duration (s), restitution = separation speed / approach speed).
fn collide(params: &Params, v: f64, dt: f64) -> (f64, f64) {
    let gap = 1e-6;
    let mut w = unbonded_world(
        params,
        &[Vector3::zeros(), Vector3::new(0.0, 0.0, 2.0 * R + gap)],
    );
    w.set_platens_enabled(false);
    w.particles_mut().velocity_m_s[0] = Vector3::new(0.0, 0.0, 0.5 * v);
    w.particles_mut().velocity_m_s[1] = Vector3::new(0.0, 0.0, -0.5 * v);
    w.evaluate_forces();
    let overlap = |w: &World| {
        let p = w.particles();
        2.0 * R - (p.position_m[1] - p.position_m[0]).norm()
    };
    // Steps of dt; the contact starts and ends between two steps: interpolate linearly.
    let (mut t, mut prev) = (0.0, overlap(&w));
    let mut start = None;
    loop {
        w.advance(dt, &HOLD).unwrap();
        t += dt;
        let now = overlap(&w);
        if start.is_none() && now > 0.0 {
            start = Some(t - dt * now / (now - prev));
        }
        if let Some(t0) = start {
            if now <= 0.0 {
                let t1 = t - dt * now / (now - prev);
                let p = w.particles();
                let v_sep = p.velocity_m_s[1].z - p.velocity_m_s[0].z;
                return (t1 - t0, v_sep / v);
            }
        }
        prev = now;
        assert!(t < 1e-2, "no separation");
    }
}

/// Elastic (e = 1) head-on impact: the Hertz contact duration
/// t_c = 2.9433 d_max / v, d_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5)
/// (2.9433 = 2 sqrt(pi) Gamma(7/5) / Gamma(9/10)). Tolerance 1 %: the time step (1e-8 s) is
/// 1.4e-4 of the duration and the crossings are interpolated; a wrong R* (r instead of r/2)
/// changes the duration by 2^(1/5) - 1 = 15 %, a wrong E* by its power 2/5.
#[test]
fn hertz_contact_duration_of_a_head_on_impact() {
    let params = Params {
        particle_restitution: 1.0,
        time_step_s: 1e-8,
        ..Params::default()
    };
    let v = 0.1;
    let m_star = 0.5 * mass();
    let d_max = (15.0 * m_star * v * v / (16.0 * e_star_pp() * (0.5 * R).sqrt())).powf(0.4);
    let expect = 2.9433 * d_max / v;
    let (duration, e) = collide(&params, v, 1e-8);
    println!("contact duration {duration:.6e} s, closed form {expect:.6e} s, e = {e:.6}");
    assert!(rel(duration, expect) < 0.01, "{duration:e} vs {expect:e} s");
    // Without dashpots the impact is elastic (velocity Verlet conserves the Hertz energy).
    assert!((e - 1.0).abs() < 1e-4, "restitution {e}");
}

/// The restitution dashpot 2 sqrt(5/6) |beta| sqrt(S_n m*) returns the set coefficient of
/// restitution for a Hertz contact. Tolerance 0.005 (as the issue asks): the 1e-8 s step
/// resolves the contact in about 7400 steps. A dashpot 2 |beta| sqrt(S m*) (sqrt(5/6) lost)
/// gives e = 0.891 for 0.9 and 0.466 for 0.5; clipping the normal force at zero (no dashpot
/// pull while the spheres separate) gives 0.902 and 0.550.
#[test]
fn restitution_of_a_head_on_impact() {
    for e in [0.9, 0.5] {
        let params = Params {
            particle_restitution: e,
            time_step_s: 1e-8,
            ..Params::default()
        };
        let (_, got) = collide(&params, 0.1, 1e-8);
        println!("set e = {e}: simulated {got:.5}");
        assert!((got - e).abs() < 0.005, "set {e}, simulated {got}");
    }
}

/// One free sphere resting on the bottom platen under a normal load `f_n` (external force),
/// in equilibrium at the Hertz overlap; the top platen is left where it first touched.
fn sphere_on_platen(params: &Params, f_n: f64) -> World {
    let mut w = unbonded_world(params, &[Vector3::zeros()]);
    let d = hertz_overlap(f_n, e_star_platen(), R);
    let p = w.particles_mut();
    p.position_m[0].z -= d;
    p.external_force_n[0] = Vector3::new(0.0, 0.0, -f_n);
    w.evaluate_forces();
    w
}

/// Runs for `duration` seconds in chunks of 1e-4 s with the top platen held where it is.
fn run(w: &mut World, duration: f64) {
    let chunk = 1e-4;
    let hold = PlatenPath::LinearTo {
        displacement_m: w.platen_displacement_m(),
    };
    for _ in 0..(duration / chunk).round() as usize {
        w.advance(chunk, &hold).unwrap();
    }
}

/// Applies the lateral load `f_x` at the height of the contact (force plus the couple
/// -r f_x e_y), ramped up linearly over 2 ms (a sudden load would overshoot and slip).
fn push_sideways(w: &mut World, f_x: f64) {
    let n = 20;
    for k in 1..=n {
        let f = f_x * k as f64 / n as f64;
        w.particles_mut().external_force_n[0].x = f;
        w.particles_mut().external_torque_n_m[0] = Vector3::new(0.0, -R * f, 0.0);
        run(w, 1e-4);
    }
}

/// A sphere pressed on a platen by F_n and pushed sideways by F_x at the height of the
/// contact (a force at the centre plus the couple -r F_x e_y, so that it cannot roll):
/// below mu F_n it sticks with the Mindlin spring, F_x = 8 G* a u_x (a = sqrt(R d)); above
/// mu F_n it slides and, with the global drag c m v, reaches v = (F_x - mu F_n) / (c m).
#[test]
fn sphere_on_platen_sticks_then_slides() {
    let c = 5e4; // global damping (1/s): relaxes the static cases in well under 5 ms
    let params = Params {
        global_damping_per_s: c,
        ..Params::default()
    };
    let mu = 0.3; // SPEC platen static friction
    let f_n = 0.1;
    let d = hertz_overlap(f_n, e_star_platen(), R);
    let s_t = 8.0 * g_star_platen() * (R * d).sqrt();
    // Stick: the static lateral displacement of the spring, within 0.5 % (static
    // equilibrium by dynamic relaxation; the spring is linear in the accumulated
    // displacement at constant overlap). A G* from G = E / (2 (1 - nu)) would be 46 % stiffer.
    for ratio in [0.3, 0.9] {
        let f_x = ratio * mu * f_n;
        let mut w = sphere_on_platen(&params, f_n);
        push_sideways(&mut w, f_x);
        run(&mut w, 3e-3);
        let p = w.particles();
        // The tangential displacement of the contact point: the centre's u_x less the
        // rolling r theta_y (rolling on the platen is a neutral mode: it does not load the
        // spring, so the centre's final position alone is not determined).
        let u_x = p.position_m[0].x - p.initial_position_m[0].x;
        let slip = u_x - R * p.orientation[0].scaled_axis().y;
        let expect = f_x / s_t;
        println!("stick at {ratio} mu F_n: slip {slip:.6e} m (centre {u_x:.6e} m), closed form {expect:.6e} m");
        assert!(rel(slip, expect) < 0.005, "slip {slip:e} vs {expect:e}");
        assert!(p.velocity_m_s[0].norm() < 1e-9, "still moving");
        // The normal force is still F_n: the overlap is the Hertz one.
        let d_now = w.platens().bottom_z_m - (p.position_m[0].z - R);
        assert!(rel(d_now, d) < 1e-4, "overlap {d_now:e} vs {d:e}");
    }
    // Slide: terminal velocity within 1 % (reached within 25 time constants 1/c of the end
    // of the ramp).
    let f_x = 1.5 * mu * f_n;
    let mut w = sphere_on_platen(&params, f_n);
    push_sideways(&mut w, f_x);
    run(&mut w, 5e-4);
    let v = w.particles().velocity_m_s[0].x;
    let expect = (f_x - mu * f_n) / (c * mass());
    println!("slide at 1.5 mu F_n: v_x {v:.6e} m/s, closed form {expect:.6e} m/s");
    assert!(rel(v, expect) < 0.01, "v_x {v:e} vs {expect:e}");
}

/// A sphere spinning on a platen, and a sphere spinning on a second sphere, both in fast
/// sliding (contact speed r w = 2 m/s): the contact's frictional torque on the spinning
/// sphere is mu F_n r against the spin, and the second sphere is driven the other way
/// (like a gear) with mu F_n r. Restitution 1 (no dashpots), so F_n is the Hertz force of
/// the current overlap; tolerance 1e-9 relative on the platen (round-off only), 1e-5 between
/// the spheres (their friction forces push them apart sideways, tilting the normal by
/// about 1e-6 rad within the five steps).
#[test]
fn frictional_torque_of_a_spinning_sphere() {
    let mu = 0.3; // SPEC static friction, both particle-particle and platen
    let omega = 1000.0;
    // On the bottom platen: spin about +y, the contact point at -r e_z slides along -x.
    let params = Params {
        platen_restitution: 1.0,
        particle_restitution: 1.0,
        ..Params::default()
    };
    let f_n = 0.01;
    let mut w = sphere_on_platen(&params, f_n);
    w.particles_mut().angular_velocity_rad_s[0] = Vector3::new(0.0, omega, 0.0);
    w.evaluate_forces();
    for _ in 0..5 {
        w.advance(w.time_step_s(), &HOLD).unwrap();
        let p = w.particles();
        let d_now = w.platens().bottom_z_m - (p.position_m[0].z - R);
        let expect = mu * hertz_force(d_now, e_star_platen(), R) * R;
        let torque = p.torque_n_m[0];
        assert!(
            (torque - Vector3::new(0.0, -expect, 0.0)).norm() < 1e-9 * expect,
            "platen: torque {torque:?}, expected -{expect:e} e_y"
        );
        assert!(p.angular_velocity_rad_s[0].y < omega, "spin must slow down");
    }
    // On a second sphere: i below, j above along +z, both held together by external forces
    // at the Hertz overlap; i spins about +y, its contact point at +r e_z moves along +x.
    let d = hertz_overlap(f_n, e_star_pp(), 0.5 * R);
    let mut w = unbonded_world(
        &params,
        &[Vector3::zeros(), Vector3::new(0.0, 0.0, 2.0 * R + 1e-6)],
    );
    w.set_platens_enabled(false);
    let p = w.particles_mut();
    p.position_m[1].z = 2.0 * R - d;
    p.external_force_n[0] = Vector3::new(0.0, 0.0, f_n);
    p.external_force_n[1] = Vector3::new(0.0, 0.0, -f_n);
    p.angular_velocity_rad_s[0] = Vector3::new(0.0, omega, 0.0);
    w.evaluate_forces();
    for _ in 0..5 {
        w.advance(w.time_step_s(), &HOLD).unwrap();
        let p = w.particles();
        let d_now = 2.0 * R - (p.position_m[1] - p.position_m[0]).norm();
        let expect = mu * hertz_force(d_now, e_star_pp(), 0.5 * R) * R;
        for k in 0..2 {
            let torque = p.torque_n_m[k];
            // Both along -e_y: against i's spin, and driving j the opposite way.
            assert!(
                (torque - Vector3::new(0.0, -expect, 0.0)).norm() < 1e-5 * expect,
                "sphere {k}: torque {torque:?}, expected -{expect:e} e_y"
            );
        }
    }
}

/// Two unbonded spheres stacked on the z axis between the platens and compressed: three
/// Hertz contacts in series, u(F) = 2 d(F; E*_platen, R* = r) + d(F; E*_pp, R* = r/2).
/// Static equilibrium (global damping) at each hold point; tolerance 0.1 % on u (the
/// relaxation leaves < 1e-6 relative; a particle-particle R* of r instead of r/2 is 6 % off).
#[test]
fn stacked_spheres_are_three_hertz_contacts_in_series() {
    let params = Params {
        global_damping_per_s: 2e4,
        ..Params::default()
    };
    let mut w = unbonded_world(
        &params,
        &[Vector3::zeros(), Vector3::new(0.0, 0.0, 2.0 * R)],
    );
    let mut u_now = 0.0;
    for u in [5e-6, 20e-6, 40e-6] {
        // Ramp at 10 mm/s, then hold for 5 ms.
        let ramp = (u - u_now) / 1e-2;
        w.advance(ramp, &PlatenPath::LinearTo { displacement_m: u })
            .unwrap();
        u_now = u;
        run(&mut w, 5e-3);
        let o = w.observables();
        let f = o.reaction_force_n;
        let expect =
            2.0 * hertz_overlap(f, e_star_platen(), R) + hertz_overlap(f, e_star_pp(), 0.5 * R);
        println!("u = {u:.1e} m: F = {f:.6} N, closed-form u(F) = {expect:.6e} m");
        assert!(rel(expect, u) < 1e-3, "u(F) = {expect:e} vs u = {u:e}");
        assert!(rel(o.bottom_reaction_force_n, f) < 1e-6, "platens disagree");
    }
}

/// `n` spheres at rest 50 mm apart along y, but sphere `i + 1` placed 0.5 mm beyond sphere
/// `i` along x: [`check_head_on_impact_found_by_a_rebuild`] on them.
fn impact_found_by_a_rebuild(n: usize, i: usize) {
    let mut centres: Vec<Vector3<f64>> = (0..n)
        .map(|k| Vector3::new(0.0, 50e-3 * k as f64, 0.0))
        .collect();
    centres[i + 1] = centres[i] + Vector3::new(2.0 * R + 0.5e-3, 0.0, 0.0);
    check_head_on_impact_found_by_a_rebuild(&centres, i);
}

/// [`impact_found_by_a_rebuild`] with three spheres, fewer than one lane group of the
/// particle pass (lanes of 4 or 8), so all of them take its scalar tail, the pair at 1 and
/// 2. Catches a tail that drops its staleness flags (`moved |=` made `&=`, seen) or asks
/// about the reference position at a wrapped index (`start + k` made `start - k`): the list
/// is never rebuilt and the spheres pass through each other.
#[test]
fn an_impact_in_the_particle_pass_tail_is_found_by_a_rebuild() {
    impact_found_by_a_rebuild(3, 1);
}

/// [`impact_found_by_a_rebuild`] with nine spheres, the pair at 5 and 6, in the first lane
/// group of 8 (or the second of 4): the lanes' own staleness test. Catches an index
/// `head.start + k` made `head.start - k` (a wrapped index, no reference: never stale; the
/// large parallel world of `world_parallel.rs` misses it, there the index lands on another
/// particle far away, which only rebuilds too often).
#[test]
fn an_impact_in_a_lane_group_of_the_particle_pass_is_found_by_a_rebuild() {
    impact_found_by_a_rebuild(9, 5);
}
