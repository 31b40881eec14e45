//! The spherical agglomerate against the published protocol (SPEC.md section 7; the
//! reference study): 120 particles packed in a 25 mm spherical container, spread until the
//! average gap of the bonded pairs is 0.25 mm, bonded when closer than twice the contact
//! radius (2 x 2.28 mm).

use agglomerate_fmu::structure::spherical_random;

/// (bond count, mean, min, max bonded gap in m) of seed `seed`.
fn bonded_gaps(seed: u64) -> (usize, f64, f64, f64) {
    let s = spherical_random(2e-3, seed).unwrap();
    let bonds = s.bond_pairs(0.0).unwrap();
    let gaps: Vec<f64> = bonds
        .iter()
        .map(|&(i, j)| (s.centres_m[j] - s.centres_m[i]).norm() - 4e-3)
        .collect();
    let mean = gaps.iter().sum::<f64>() / gaps.len() as f64;
    let min = gaps.iter().cloned().fold(f64::INFINITY, f64::min);
    let max = gaps.iter().cloned().fold(0.0, f64::max);
    (bonds.len(), mean, min, max)
}

/// The mean gap of the bonded pairs is the protocol's 0.25 mm (to 1e-9 mm: the bisection's
/// end point; a spreading that targets only the touching pairs gave 0.274 mm for seed 1).
#[test]
fn mean_bonded_gap_is_a_quarter_millimetre() {
    for seed in 1..=10 {
        let (n, mean, min, max) = bonded_gaps(seed);
        println!(
            "seed {seed}: {n} bonds, gap mean {:.4} mm, min {:.4} mm, max {:.4} mm",
            mean * 1e3,
            min * 1e3,
            max * 1e3
        );
        assert!(
            (mean - 0.25e-3).abs() < 1e-12,
            "seed {seed}: mean gap {mean}"
        );
        // Every bonded pair has a gap, no pair overlaps, and none is beyond the bond rule.
        assert!(min > 0.0 && max <= 2.0 * 2.28e-3 - 4e-3 + 1e-12);
    }
}
