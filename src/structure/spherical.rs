//! The random spherical agglomerate of SPEC.md section 7: a seeded centripetal packing of
//! 120 particles, then spread apart uniformly to a 0.25 mm mean surface gap of the bonded
//! pairs.

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{count_clusters, pairs_within, Structure, StructureError, SPHERICAL_CONTACT_RADIUS_M};

/// Number of particles of the reference spherical agglomerate.
pub const SPHERICAL_PARTICLES: usize = 120;
/// Target mean surface gap of the bonded pairs after spreading (m).
pub const SPHERICAL_MEAN_GAP_M: f64 = 0.25e-3;
/// Diameter of the spherical container of the packing, in particle radii (25 mm for 2 mm
/// particles, SPEC.md section 7).
const CONTAINER_DIAMETER_RADII: f64 = 12.5;
/// Pairs closer than (1 + this) x (r_i + r_j) in the packing count as touching.
const TOUCH_TOLERANCE: f64 = 0.02;

/// Generates the spherical random agglomerate for `seed`: the same seed gives the same
/// agglomerate (ChaCha8 generator, fixed iteration counts).
///
/// Packing: particles start uniformly in a loose sphere; each iteration draws every
/// particle a little toward the centroid, then separates overlapping pairs (Gauss-Seidel
/// sweeps), with a shrinking step, which ends in a dense random cluster where every
/// particle rests on its inner neighbours. Spreading: positions are scaled about the
/// centroid so that the mean surface gap of the pairs closer than twice the contact radius
/// (the bonded pairs) is 0.25 mm.
pub fn spherical_random(radius_m: f64, seed: u64) -> Result<Structure, StructureError> {
    let n = SPHERICAL_PARTICLES;
    let r = radius_m;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // Centres start and stay within the container: radius 12.5 mm minus the particle radius.
    let container = (0.5 * CONTAINER_DIAMETER_RADII - 1.0) * r;
    let r0 = container;
    // Centripetal compaction is toward the origin (the container centre).
    let mut p: Vec<Vector3<f64>> = Vec::with_capacity(n);
    while p.len() < n {
        let q = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if q.norm_squared() <= 1.0 {
            p.push(q * r0);
        }
    }
    let iterations = 1500;
    for it in 0..iterations {
        let frac = 1.0 - it as f64 / iterations as f64;
        let step = 0.05 * r * frac * frac + 1e-4 * r;
        for q in p.iter_mut() {
            let d = -*q;
            let dn = d.norm();
            if dn > step {
                *q += d * (step / dn);
            }
        }
        separate(&mut p, r, 4, container);
    }
    separate(&mut p, r, 200, container);
    let c = p.iter().sum::<Vector3<f64>>() / n as f64;
    for q in p.iter_mut() {
        *q -= c;
    }
    // Spreading: positions scaled about the centroid by the factor s at which the mean
    // surface gap of the pairs that will be bonded (centre distance below twice the contact
    // radius, as `bond_pairs` decides) is the target 0.25 mm (the published protocol: repel
    // until the average gap is 0.25 mm, then bond the pairs closer than 4.6 mm). The pair set
    // changes with s, so s is found by bisection between s = 1 (the packing, gaps >= 0) and
    // the factor that gives the touching pairs alone a 0.25 mm mean gap (the bonded pairs
    // then include wider ones, so their mean gap is larger than the target).
    let cutoff = 2.0 * SPHERICAL_CONTACT_RADIUS_M;
    let candidates: Vec<f64> = pairs_within(&p, cutoff)
        .into_iter()
        .map(|(i, j)| (p[j] - p[i]).norm())
        .collect();
    let touching: Vec<f64> = candidates
        .iter()
        .copied()
        .filter(|&d| d < 2.0 * r * (1.0 + TOUCH_TOLERANCE))
        .collect();
    if touching.is_empty() {
        return Err(StructureError::Generation {
            name: "spherical_random".into(),
            message: "the packing has no touching pairs".into(),
        });
    }
    let mean_d = touching.iter().sum::<f64>() / touching.len() as f64;
    // Mean gap (m) of the pairs bonded after scaling by `s`; +inf if none would be bonded.
    let bonded_mean_gap = |s: f64| {
        let (sum, count) = candidates
            .iter()
            .filter(|&&d| s * d < cutoff)
            .fold((0.0, 0usize), |(sum, n), &d| (sum + s * d - 2.0 * r, n + 1));
        if count == 0 {
            f64::INFINITY
        } else {
            sum / count as f64
        }
    };
    let (mut lo, mut hi) = (1.0, (2.0 * r + SPHERICAL_MEAN_GAP_M) / mean_d);
    let s = if bonded_mean_gap(lo) < SPHERICAL_MEAN_GAP_M
        && bonded_mean_gap(hi) >= SPHERICAL_MEAN_GAP_M
    {
        // 60 halvings: the bracket (under 15 % wide) shrinks below 1e-18, far under round-off.
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if bonded_mean_gap(mid) < SPHERICAL_MEAN_GAP_M {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        hi
    } else {
        hi
    };
    for q in p.iter_mut() {
        *q *= s;
    }
    let structure = Structure {
        name: "spherical_random".to_string(),
        radii_m: vec![r; n],
        centres_m: p,
        bonds: None,
        default_contact_radius_m: SPHERICAL_CONTACT_RADIUS_M,
    };
    structure.check_no_overlap()?;
    let bonds = structure.bond_pairs(0.0)?;
    let clusters = count_clusters(n, bonds.iter().copied());
    if clusters != 1 {
        return Err(StructureError::Generation {
            name: "spherical_random".into(),
            message: format!("seed {seed} gives {clusters} clusters, not one; choose another seed"),
        });
    }
    Ok(structure)
}

/// Gauss-Seidel separation of overlapping equal spheres of radius `r`, keeping centres within
/// `container` (m) of the origin.
fn separate(p: &mut [Vector3<f64>], r: f64, sweeps: usize, container: f64) {
    let n = p.len();
    let d_min = 2.0 * r;
    for _ in 0..sweeps {
        let mut moved = false;
        for i in 0..n {
            for j in i + 1..n {
                let d = p[j] - p[i];
                let dn2 = d.norm_squared();
                if dn2 < d_min * d_min {
                    let dn = dn2.sqrt().max(1e-12 * r);
                    let push = d * (0.5 * (d_min - dn) / dn * (1.0 + 1e-9));
                    p[i] -= push;
                    p[j] += push;
                    moved = true;
                }
            }
        }
        for q in p.iter_mut() {
            let qn = q.norm();
            if qn > container {
                *q *= container / qn;
            }
        }
        if !moved {
            break;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproducible_connected_no_overlap() {
        let a = spherical_random(2e-3, 1).unwrap();
        let b = spherical_random(2e-3, 1).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.len(), 120);
        a.check_no_overlap().unwrap();
        let c = spherical_random(2e-3, 2).unwrap();
        assert_ne!(a.centres_m, c.centres_m);
    }
}
