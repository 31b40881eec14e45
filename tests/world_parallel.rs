//! The world's force loops on worlds large enough for their parallel paths (above 2 x 4096
//! neighbour pairs, 2 x 8192 particles for the force reset, 2 x 256 platen candidates):
//! every particle's force against a closed form written here, with a different overlap and
//! external force for each particle so that a pair, a particle or a chunk taken at the
//! wrong index is seen. Static contacts (zero velocities): only the Hertz normal force
//! F = 4/3 E* sqrt(R*) d^1.5 acts (SPEC.md section 3).
//! The reference values (m, E*) are in `spheres/mod.rs`.

mod spheres;

use agglomerate_fmu::model::{Params, World};
use nalgebra::Vector3;
use spheres::{
    check_head_on_impact_found_by_a_rebuild, e_star_platen, e_star_pp, hertz_force, mass,
    unbonded_world, R,
};

/// Unbonded spheres of radius R at `centres`, gravity on.
fn unbonded(centres: &[Vector3<f64>]) -> World {
    let params = Params {
        gravity_m_s2: G,
        ..Params::default()
    };
    unbonded_world(&params, centres)
}

/// Gravitational acceleration (m/s^2), on in both tests.
const G: f64 = 9.81;

/// Overlap (m) of pair or particle `k`: 1 to 13 um, not periodic in any chunk size used
/// (4096, 8192, 256 are not multiples of 13).
fn overlap(k: usize) -> f64 {
    1e-6 * (1 + k % 13) as f64
}

/// 8300 separate doublets along z (16600 particles, >= 8300 neighbour pairs), platens off,
/// gravity on and an external force along x on every particle, different for each one:
/// F_i = F_ext,i - m g e_z -/+ F_Hertz(d_k) e_z on the lower / upper sphere of doublet k.
/// Tolerance 1e-9 relative to the Hertz force (rounding only).
#[test]
fn many_doublets_each_feel_their_own_hertz_force() {
    let n = 8300;
    // Doublets on a square grid 3 r + skin apart in x and y: no contact between doublets.
    let side = (n as f64).sqrt().ceil() as usize;
    let pitch = 4.0 * R;
    let mut centres = Vec::with_capacity(2 * n);
    for k in 0..n {
        let (x, y) = ((k % side) as f64 * pitch, (k / side) as f64 * pitch);
        centres.push(Vector3::new(x, y, 0.0));
        centres.push(Vector3::new(x, y, 2.0 * R + 1e-6));
    }
    // Built apart (a structure may not overlap), then pressed together.
    let mut w = unbonded(&centres);
    for k in 0..n {
        w.particles_mut().position_m[2 * k + 1].z = 2.0 * R - overlap(k);
    }
    w.set_platens_enabled(false);
    let f_ext = |i: usize| 1e-9 * (i % 17) as f64;
    for i in 0..2 * n {
        w.particles_mut().external_force_n[i] = Vector3::new(f_ext(i), 0.0, 0.0);
    }
    w.evaluate_forces();
    let e_star = e_star_pp();
    let weight = mass() * G;
    let p = w.particles();
    for k in 0..n {
        let f_n = hertz_force(overlap(k), e_star, R / 2.0);
        for (i, sign) in [(2 * k, -1.0), (2 * k + 1, 1.0)] {
            let expect = Vector3::new(f_ext(i), 0.0, sign * f_n - weight);
            let got = p.force_n[i];
            assert!(
                (got - expect).norm() < 1e-9 * f_n,
                "particle {i}: {got:?} vs {expect:?}"
            );
        }
    }
}

/// 600 spheres on the bottom platen (>= 2 x 256 candidates), each pressed in by its own
/// overlap, plus one sphere high above that sets the top platen out of reach: each feels
/// F_Hertz(d_i) e_z - m g e_z, and the bottom platen's reaction is the sum of the Hertz
/// forces. Tolerance 1e-9 relative (rounding only).
#[test]
fn many_spheres_on_the_bottom_platen_each_feel_their_own_hertz_force() {
    let n = 600;
    let side = 25;
    let pitch = 3.0 * R;
    let mut centres: Vec<Vector3<f64>> = (0..n)
        .map(|i| Vector3::new((i % side) as f64 * pitch, (i / side) as f64 * pitch, R))
        .collect();
    // Far above and aside: the top platen (touching it) is 20 r above the layer.
    centres.push(Vector3::new(-20.0 * R, -20.0 * R, 20.0 * R));
    let mut w = unbonded(&centres);
    assert_eq!(w.platens().bottom_z_m, 0.0);
    for i in 0..n {
        w.particles_mut().position_m[i].z = R - overlap(i);
    }
    w.evaluate_forces();
    let e_star = e_star_platen();
    let weight = mass() * G;
    let p = w.particles();
    let mut total = 0.0;
    for i in 0..n {
        let f_n = hertz_force(overlap(i), e_star, R);
        total += f_n;
        let expect = Vector3::new(0.0, 0.0, f_n - weight);
        let got = p.force_n[i];
        assert!(
            (got - expect).norm() < 1e-9 * f_n,
            "particle {i}: {got:?} vs {expect:?}"
        );
    }
    let reaction = w.platens().bottom_reaction_n;
    assert!(
        (reaction - total).abs() < 1e-9 * total,
        "reaction {reaction} vs {total}"
    );
    // The same through the observables (positive in compression); no top contact.
    let o = w.observables();
    assert!(
        (o.bottom_reaction_force_n - total).abs() < 1e-9 * total,
        "observable {} vs {total}",
        o.bottom_reaction_force_n
    );
    assert_eq!(o.reaction_force_n, 0.0);
}

/// 4096 spheres (two chunks of the particle pass, 2 x 2048, and the neighbour list's
/// parallel rebuild): 4094 at rest 10 mm apart, and the last two, in the second chunk, set
/// on a head-on course from 0.5 mm apart, beyond the neighbour reach: the list must be
/// rebuilt when they have moved skin / 2 although the first chunk's particles do not move
/// (`spheres::check_head_on_impact_found_by_a_rebuild`, elastic, speeds reversed to 1 %).
/// Catches a drift pass that merges its chunks' staleness flags with `&&` or drops them:
/// the list is never rebuilt, the spheres pass through each other and keep their
/// velocities.
#[test]
fn a_collision_in_the_second_chunk_rebuilds_the_neighbour_list() {
    let n = 4096;
    let side = 64;
    let pitch = 10e-3;
    let mut centres: Vec<Vector3<f64>> = (0..n - 2)
        .map(|i| Vector3::new((i % side) as f64 * pitch, (i / side) as f64 * pitch, 0.0))
        .collect();
    let gap = 0.5e-3;
    centres.push(Vector3::new(0.0, -2.0 * pitch, 0.0));
    centres.push(Vector3::new(2.0 * R + gap, -2.0 * pitch, 0.0));
    check_head_on_impact_found_by_a_rebuild(&centres, n - 2);
}
