//! SPEC.md checks 6.6 (structure counts) and 6.7 (loading-rate independence of the cubic
//! agglomerate), plus structure-level properties.

use agglomerate_fmu::model::{Params, PlatenPath, World};
use agglomerate_fmu::structure::{count_clusters, StructureKind};

#[test]
fn cubic_has_91_particles_and_128_bonds() {
    let p = Params::default();
    let s = StructureKind::CubicTetrahedral.build(&p).unwrap();
    assert_eq!(s.len(), 91);
    let bonds = s.bond_pairs(0.0).unwrap();
    assert_eq!(bonds.len(), 128);
    assert_eq!(count_clusters(s.len(), bonds.iter().copied()), 1);
    let w = World::new(&p, &s).unwrap();
    assert_eq!(w.observables().intact_bonds, 128);
    // 11 particles rest on each platen.
    let r = p.particle_radius_m;
    let on_bottom = s
        .centres_m
        .iter()
        .filter(|c| (c.z - r - w.platens().bottom_z_m).abs() < 1e-12)
        .count();
    assert_eq!(on_bottom, 11);
}

#[test]
fn spherical_counts_are_stable_for_a_seed() {
    let p = Params::default();
    let a = StructureKind::SphericalRandom.build(&p).unwrap();
    let b = StructureKind::SphericalRandom.build(&p).unwrap();
    assert_eq!(a, b);
    let bonds = a.bond_pairs(0.0).unwrap();
    let centroid = a.centres_m.iter().sum::<nalgebra::Vector3<f64>>() / a.len() as f64;
    let diameter = 2.0
        * a.centres_m
            .iter()
            .map(|c| (c - centroid).norm() + p.particle_radius_m)
            .fold(0.0, f64::max);
    println!(
        "spherical_random seed {}: {} particles, {} bonds, outer diameter {:.2} mm",
        p.seed,
        a.len(),
        bonds.len(),
        diameter * 1e3
    );
    assert_eq!(a.len(), 120);
    assert_eq!(count_clusters(a.len(), bonds.iter().copied()), 1);
    // Mean surface gap of the bonded (touching-in-packing) neighbours is about 0.25 mm.
    let gaps: Vec<f64> = bonds
        .iter()
        .map(|&(i, j)| (a.centres_m[j] - a.centres_m[i]).norm() - 2.0 * p.particle_radius_m)
        .collect();
    let mean_gap = gaps.iter().sum::<f64>() / gaps.len() as f64;
    println!("mean bonded gap {:.4} mm", mean_gap * 1e3);
    assert!((mean_gap - 0.25e-3).abs() < 0.03e-3);
    // Pinned counts for the default seed: a change of the generator shows up here.
    assert_eq!((a.len(), bonds.len()), (120, SPHERICAL_SEED1_BONDS));
}

/// Bond count of `spherical_random` with seed 1 (printed by the test above).
const SPHERICAL_SEED1_BONDS: usize = 425;

/// Force at u = 0.5 mm of the cubic agglomerate at a platen speed (m/s).
fn cubic_force_at_half_mm(speed: f64) -> (f64, u64) {
    let p = Params::default();
    let s = StructureKind::CubicTetrahedral.build(&p).unwrap();
    let mut w = World::new(&p, &s).unwrap();
    let u_end = 0.5e-3;
    let chunks = 50;
    for k in 1..=chunks {
        let u = u_end * k as f64 / chunks as f64;
        w.advance(
            u_end / speed / chunks as f64,
            &PlatenPath::LinearTo { displacement_m: u },
        )
        .unwrap();
    }
    (w.observables().reaction_force_n, w.steps())
}

/// 6.7: the force at u = 0.5 mm differs by less than 2 % between 0.2 and 2 mm/s.
#[test]
fn cubic_force_is_rate_independent() {
    let (slow, n_slow) = cubic_force_at_half_mm(0.2e-3);
    let (fast, n_fast) = cubic_force_at_half_mm(2e-3);
    let diff = (slow - fast).abs() / slow;
    println!(
        "cubic F(0.5 mm): {slow:.4} N at 0.2 mm/s ({n_slow} steps), {fast:.4} N at 2 mm/s \
         ({n_fast} steps), difference {:.3} %",
        diff * 100.0
    );
    assert!(slow > 0.0 && fast > 0.0);
    assert!(diff < 0.02);
}
