//! The neighbour list's cell grid on inputs the unit tests in `src/model/neighbor.rs` do not
//! cover: particles of metre size (cells of more than 1 m, where a cell coordinate computed
//! with the wrong operation no longer collapses to one cell, and radii above 2 m, where a
//! cell of 2 + r_max is smaller than the reach 2 r_max + skin), and a handful of particles
//! scattered over 100 m in three dimensions or over 10 km in a plane (the grid must be
//! coarsened even for fewer than 8 particles and for an extent of zero along one axis, or
//! it would have about 1e14 cells and its allocation would fail). The expected pairs are
//! listed by hand: a pair is a candidate when its centre distance is below r_i + r_j +
//! skin.

use agglomerate_fmu::model::neighbor::NeighborList;
use nalgebra::Vector3;

/// Eleven spheres of radius r = 1 m and r = 4 m (radii up to 10 m are valid parameters) in
/// a row along x, 2.1 r apart (a gap of 0.1 r, inside the skin 0.2 r, the world's skin),
/// starting at x = 5 m: each sphere and the next are a candidate pair (2.1 r < 2.2 r), no
/// other pair is (4.2 r > 2.2 r). The cell is 2 r_max + skin = 2.2 r, 10 cells along x.
/// Catches a cell coordinate (p - lo) * cell instead of (p - lo) / cell (for r = 1 m the
/// spheres sit at x cells 0, 4, 9, 9, ... (4.62 i, clamped), so the pairs (0, 1) and (1, 2)
/// are not in neighbouring cells and are lost) and a cell of 2 + r_max or 2 / r_max plus
/// the skin instead of 2 r_max (for r = 4 m 6.8 m or 1.3 m, less than the 8.4 m between
/// neighbours: with 6.8 m spheres 4 and 5 sit at x cells 4 and 6).
#[test]
fn metre_sized_spheres_in_a_row_pair_with_their_neighbours() {
    let n = 11;
    for r in [1.0, 4.0] {
        let pos: Vec<Vector3<f64>> = (0..n)
            .map(|i| Vector3::new(5.0 + 2.1 * r * i as f64, -3.0, 0.5))
            .collect();
        let radii = vec![r; n];
        let mut nl = NeighborList::new(0.2 * r);
        assert!(nl.update(&pos, &radii));
        let want: Vec<(u32, u32)> = (0..n as u32 - 1).map(|i| (i, i + 1)).collect();
        assert_eq!(nl.pairs, want, "r = {r} m");
    }
}

/// The candidate pairs of spheres of radius 1 mm at `pos` with a skin of 0.2 mm.
fn millimetre_pairs(pos: &[Vector3<f64>]) -> Vec<(u32, u32)> {
    let radii = vec![1e-3; pos.len()];
    let mut nl = NeighborList::new(0.2e-3);
    assert!(nl.update(pos, &radii));
    nl.pairs.clone()
}

/// Three spheres of radius 1 mm, skin 0.2 mm: two 2.1 mm apart (a candidate pair, 2.1 <
/// 2.2 mm), the third 100 m away along every axis (no pair). Unscaled, the grid would be
/// 45455 cells of 2.2 mm along each axis (9.4e13 cells); the build coarsens it to at most
/// 8 n + 64 = 88 cells. Catches a cell limit that underflows for fewer than 8 particles
/// (8 n - 64: the grid is never coarsened and its allocation fails) and a grid never
/// coarsened at all.
#[test]
fn a_few_particles_scattered_over_100_m_are_searched_on_a_coarse_grid() {
    let pos = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(2.1e-3, 0.0, 0.0),
        Vector3::new(100.0, 100.0, 100.0),
    ];
    assert_eq!(millimetre_pairs(&pos), [(0, 1)]);
}

/// Three spheres of radius 1 mm in the plane z = 0.3 m, skin 0.2 mm: two 2.1 mm apart (a
/// candidate pair), the third 10 km away along x and y (no pair). The extent along z is 0:
/// one cell along z. Unscaled, the grid would be 4.5e6 x 4.5e6 x 1 cells of 2.2 mm; the
/// build coarsens it to at most 8 n + 64 = 88 cells. Catches a cell count per axis
/// floor(extent / cell) - 1 or floor(extent / cell) instead of floor(extent / cell) + 1
/// (the count along z is then -1 or 0, the product of the counts not positive, the grid is
/// not coarsened and its allocation of 2e13 cells fails).
#[test]
fn a_few_particles_scattered_in_a_plane_are_searched_on_a_coarse_grid() {
    let pos = [
        Vector3::new(0.0, 0.0, 0.3),
        Vector3::new(2.1e-3, 0.0, 0.3),
        Vector3::new(1e4, 1e4, 0.3),
    ];
    assert_eq!(millimetre_pairs(&pos), [(0, 1)]);
}
