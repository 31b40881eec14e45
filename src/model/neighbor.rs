//! Neighbour search: a Verlet list of candidate particle pairs built on a cell grid, rebuilt
//! only when a particle has moved more than half the skin distance, with the tangential
//! contact history carried per pair.
//!
//! Owns: candidate pairs and their contact history. Does not compute forces.

use std::sync::atomic::{AtomicU64, Ordering};

use nalgebra::Vector3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Particles from which on the staleness check and the rebuild run in parallel (the result
/// is the same set of pairs, sorted, for any thread count).
pub const PARALLEL_PARTICLES: usize = 4096;

/// Candidate pairs (i < j, sorted) within r_i + r_j + skin, with contact history.
#[derive(Debug, PartialEq, Serialize, Deserialize)]
pub struct NeighborList {
    /// Candidate pairs, sorted.
    pub pairs: Vec<(u32, u32)>,
    /// Accumulated tangential displacement per pair (m); zero when not in contact.
    pub history_m: Vec<Vector3<f64>>,
    /// Per pair, the square of the distance ((r_i + r_j)(1 + 1e-12))^2 (m^2) beyond which
    /// the contact loop rejects it without a square root, for the radii of the build
    /// ([`Self::ensure_touch_reach2_m2`]); derived, not state.
    #[serde(skip)]
    pub(crate) touch_reach2_m2: Vec<f64>,
    /// Skin distance (m).
    pub skin_m: f64,
    /// Positions at the last rebuild (m).
    reference_m: Vec<Vector3<f64>>,
    /// Number of rebuilds so far.
    pub rebuilds: u64,
    /// Which build of the pair list this is: unique in the process for each rebuild, kept by
    /// clones (the same pairs), 0 for a list not built in this process (a new or
    /// deserialised one; [`Self::id`] gives it one). Lets a derived table of the pairs (the
    /// world's pair adjacency) know whether it is still the table of these pairs. Not state.
    #[serde(skip)]
    id: u64,
}

/// ((r_i + r_j)(1 + 1e-12))^2 (m^2) for each pair (i, j), see
/// [`NeighborList::ensure_touch_reach2_m2`].
fn touch_reach2_m2(pairs: &[(u32, u32)], radii: &[f64]) -> Vec<f64> {
    pairs
        .iter()
        .map(|&(i, j)| {
            let reach = (radii[i as usize] + radii[j as usize]) * (1.0 + 1e-12);
            reach * reach
        })
        .collect()
}

/// The last id given to a build of a pair list ([`NeighborList::id`]).
static LAST_LIST_ID: AtomicU64 = AtomicU64::new(0);

/// A new, process-wide unique id for a build of a pair list (never 0).
fn next_list_id() -> u64 {
    LAST_LIST_ID.fetch_add(1, Ordering::Relaxed) + 1
}

/// For each particle the neighbour pairs it is in, in increasing pair order: a compressed
/// sparse row table over the sorted pairs of a [`NeighborList`] (built by
/// [`PairAdjacency::refresh`]). An entry is 2 k for pair k = (i, j) at its first particle i,
/// 2 k + 1 at its second j. A per-particle gather over it sees each particle's pairs in the
/// order of a loop over the pairs, so it adds their contributions in the same order.
#[derive(Debug, Clone, Default)]
pub struct PairAdjacency {
    /// The [`NeighborList::id`] this table was built for (0: none).
    list_id: u64,
    /// Particle i's entries are `entries[offsets[i]..offsets[i + 1]]`.
    offsets: Vec<u32>,
    /// Pair index times 2, plus 1 at the pair's second particle.
    entries: Vec<u32>,
}

impl PairAdjacency {
    /// Rebuilds the table if it was not built for this build of `list` with `n` particles
    /// (counting sort of the pair ends, in pair order).
    pub fn refresh(&mut self, list: &mut NeighborList, n: usize) {
        let id = list.id();
        if self.list_id == id && self.offsets.len() == n + 1 {
            return;
        }
        self.offsets.clear();
        self.offsets.resize(n + 1, 0);
        for &(i, j) in &list.pairs {
            self.offsets[i as usize + 1] += 1;
            self.offsets[j as usize + 1] += 1;
        }
        for k in 0..n {
            self.offsets[k + 1] += self.offsets[k];
        }
        self.entries.clear();
        self.entries.resize(2 * list.pairs.len(), 0);
        let mut fill: Vec<u32> = self.offsets[..n].to_vec();
        for (k, &(i, j)) in list.pairs.iter().enumerate() {
            for (end, p) in [(0, i), (1, j)] {
                let slot = &mut fill[p as usize];
                self.entries[*slot as usize] = 2 * k as u32 + end;
                *slot += 1;
            }
        }
        self.list_id = id;
    }

    /// The entries of particle `i` (see [`PairAdjacency`]).
    #[inline]
    pub fn of(&self, i: usize) -> &[u32] {
        &self.entries[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }
}

/// Field by field; `clone_from` copies into the buffers the list already has (the derived
/// one would allocate a new list: the quasi-static solver copies its list at every
/// sub-increment).
impl Clone for NeighborList {
    fn clone(&self) -> Self {
        Self {
            pairs: self.pairs.clone(),
            history_m: self.history_m.clone(),
            touch_reach2_m2: self.touch_reach2_m2.clone(),
            skin_m: self.skin_m,
            reference_m: self.reference_m.clone(),
            rebuilds: self.rebuilds,
            id: self.id,
        }
    }

    fn clone_from(&mut self, source: &Self) {
        self.pairs.clone_from(&source.pairs);
        self.history_m.clone_from(&source.history_m);
        self.touch_reach2_m2.clone_from(&source.touch_reach2_m2);
        self.skin_m = source.skin_m;
        self.reference_m.clone_from(&source.reference_m);
        self.rebuilds = source.rebuilds;
        self.id = source.id;
    }
}

impl NeighborList {
    /// An empty list with the given skin (m); call [`Self::update`] before use.
    pub fn new(skin_m: f64) -> Self {
        Self {
            pairs: Vec::new(),
            history_m: Vec::new(),
            touch_reach2_m2: Vec::new(),
            skin_m,
            reference_m: Vec::new(),
            rebuilds: 0,
            id: 0,
        }
    }

    /// The per-pair squares ((r_i + r_j)(1 + 1e-12))^2 (m^2) of the contact loop's
    /// squared-distance rejection, computed from `radii` (m) if the list has none for its
    /// pairs (a deserialised list); `pairs[k]` is farther apart than (r_i + r_j)(1 + 1e-12)
    /// when its squared distance exceeds entry k (the margin leaves every pair within
    /// round-off of touching to the exact test).
    pub fn ensure_touch_reach2_m2(&mut self, radii: &[f64]) {
        if self.touch_reach2_m2.len() != self.pairs.len() {
            self.touch_reach2_m2 = touch_reach2_m2(&self.pairs, radii);
        }
    }

    /// This build's process-wide unique id (see the field), given one now if it has none.
    pub fn id(&mut self) -> u64 {
        if self.id == 0 {
            self.id = next_list_id();
        }
        self.id
    }

    /// Rebuilds the list if any particle moved more than skin/2 since the last build.
    /// Returns whether it rebuilt.
    pub fn update(&mut self, positions: &[Vector3<f64>], radii: &[f64]) -> bool {
        let moved = self.moves().any_moved(positions);
        self.update_known(positions, radii, moved)
    }

    /// [`Self::update`] where the caller has already tested the positions with
    /// [`Self::moves`] (`moved`: some particle moved more than skin/2), e.g. in the pass
    /// that moved them: rebuilds if it did or if the list was built for another particle
    /// count. Returns whether it rebuilt.
    pub fn update_known(&mut self, positions: &[Vector3<f64>], radii: &[f64], moved: bool) -> bool {
        let stale = moved || self.reference_m.len() != positions.len();
        if stale {
            self.rebuild(positions, radii);
        }
        stale
    }

    /// The staleness test of [`Self::update`], for any range of particles.
    pub fn moves(&self) -> Moves<'_> {
        Moves {
            reference_m: &self.reference_m,
            limit2_m2: (0.5 * self.skin_m).powi(2),
        }
    }

    /// Rebuilds the candidate list on a cell grid and carries the history of pairs that
    /// remain candidates.
    pub fn rebuild(&mut self, positions: &[Vector3<f64>], radii: &[f64]) {
        let n = positions.len();
        let r_max = radii.iter().cloned().fold(0.0, f64::max);
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for p in positions {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        let extent = hi - lo;
        // Cell size at least the largest interaction distance; grown if the grid would be
        // far larger than the particle count (a scattered assembly).
        let mut cell = 2.0 * r_max + self.skin_m;
        // Grid size in floating point, so that an extent far beyond the cell size (scattered
        // particles, absurd scales) cannot overflow the integer cell counts; non-finite
        // positions (an unstable run, reported after the step) give a one-cell grid.
        let cells_along = |cell: f64| extent.map(|e| (e / cell).floor() + 1.0);
        let limit = (8 * n.max(1) + 64) as f64;
        while cell.is_finite() && cells_along(cell).iter().product::<f64>() > limit {
            cell *= 2.0;
        }
        let d = cells_along(cell).map(|c| {
            if c.is_finite() && c >= 1.0 {
                c as usize
            } else {
                1
            }
        });
        let cell_of = |p: &Vector3<f64>| -> [usize; 3] {
            let c = (p - lo) / cell;
            [
                (c.x as usize).min(d.x - 1),
                (c.y as usize).min(d.y - 1),
                (c.z as usize).min(d.z - 1),
            ]
        };
        let flat = |c: [usize; 3]| (c[2] * d.y + c[1]) * d.x + c[0];
        let n_cells = d.x * d.y * d.z;
        // Counting sort of particles by cell.
        let mut start = vec![0usize; n_cells + 1];
        let cells: Vec<usize> = positions.iter().map(|p| flat(cell_of(p))).collect();
        for &c in &cells {
            start[c + 1] += 1;
        }
        for c in 0..n_cells {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut sorted = vec![0u32; n];
        for (i, &c) in cells.iter().enumerate() {
            sorted[fill[c]] = i as u32;
            fill[c] += 1;
        }
        // The candidates j > i of particle i in the 27 cells around it, tested on squared
        // distances.
        let visit = |i: usize, pairs: &mut Vec<(u32, u32)>| {
            let ci = cell_of(&positions[i]);
            for dz in -1i64..=1 {
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        let c = [ci[0] as i64 + dx, ci[1] as i64 + dy, ci[2] as i64 + dz];
                        if c[0] < 0
                            || c[1] < 0
                            || c[2] < 0
                            || c[0] >= d.x as i64
                            || c[1] >= d.y as i64
                            || c[2] >= d.z as i64
                        {
                            continue;
                        }
                        let f = flat([c[0] as usize, c[1] as usize, c[2] as usize]);
                        for &j in &sorted[start[f]..start[f + 1]] {
                            let j = j as usize;
                            if j <= i {
                                continue;
                            }
                            let reach = radii[i] + radii[j] + self.skin_m;
                            if (positions[j] - positions[i]).norm_squared() < reach * reach {
                                pairs.push((i as u32, j as u32));
                            }
                        }
                    }
                }
            }
        };
        let pairs = if n >= PARALLEL_PARTICLES {
            let mut pairs: Vec<(u32, u32)> = (0..n)
                .into_par_iter()
                .with_min_len(1024)
                .fold(Vec::new, |mut v, i| {
                    visit(i, &mut v);
                    v
                })
                .reduce(Vec::new, |mut a, mut b| {
                    a.append(&mut b);
                    a
                });
            pairs.par_sort_unstable();
            pairs
        } else {
            let mut pairs = Vec::with_capacity(self.pairs.len().max(4 * n));
            for i in 0..n {
                visit(i, &mut pairs);
            }
            pairs.sort_unstable();
            pairs
        };
        // Pairs are unique (each found once, from its lower index): the sorted list is the
        // same for any thread count.
        // Merge the old history into the new list (both sorted).
        let mut history = vec![Vector3::zeros(); pairs.len()];
        let mut k = 0;
        for (new_idx, pair) in pairs.iter().enumerate() {
            while k < self.pairs.len() && self.pairs[k] < *pair {
                k += 1;
            }
            if k < self.pairs.len() && self.pairs[k] == *pair {
                history[new_idx] = self.history_m[k];
            }
        }
        self.touch_reach2_m2 = touch_reach2_m2(&pairs, radii);
        self.pairs = pairs;
        self.history_m = history;
        self.reference_m = positions.to_vec();
        self.rebuilds += 1;
        self.id = next_list_id();
    }
}

/// The neighbour list's staleness test ([`NeighborList::moves`]): has a particle moved
/// more than half the skin from where it was at the last build?
#[derive(Debug, Clone, Copy)]
pub struct Moves<'a> {
    /// Positions at the last build (m).
    reference_m: &'a [Vector3<f64>],
    /// (skin/2)^2 (m^2).
    limit2_m2: f64,
}

impl<'a> Moves<'a> {
    /// Particle i at `x` (m) has moved more than skin/2; false if the list has no
    /// reference for it (a list built for another particle count is stale anyway).
    #[inline(always)]
    pub fn moved(&self, i: usize, x: &Vector3<f64>) -> bool {
        self.reference_m
            .get(i)
            .is_some_and(|r| (x - r).norm_squared() > self.limit2_m2)
    }

    /// Some particle at `positions` (m, all of them) has moved more than skin/2; in
    /// parallel from [`PARALLEL_PARTICLES`] particles.
    pub fn any_moved(&self, positions: &[Vector3<f64>]) -> bool {
        let moved =
            |(p, r): (&Vector3<f64>, &Vector3<f64>)| (p - r).norm_squared() > self.limit2_m2;
        if positions.len() >= PARALLEL_PARTICLES {
            positions.par_iter().zip(self.reference_m).any(moved)
        } else {
            positions.iter().zip(self.reference_m).any(moved)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reproducible uniform number in [0, 1) (a linear congruential generator).
    fn uniform(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A vector of three [`uniform`] draws, x first.
    fn uniform3(seed: &mut u64) -> Vector3<f64> {
        Vector3::new(uniform(seed), uniform(seed), uniform(seed))
    }

    /// Every pair i < j closer than r_i + r_j + skin, by testing all of them.
    fn brute_force(pos: &[Vector3<f64>], radii: &[f64], skin: f64) -> Vec<(u32, u32)> {
        let mut pairs = Vec::new();
        for i in 0..pos.len() {
            for j in i + 1..pos.len() {
                if (pos[j] - pos[i]).norm() < radii[i] + radii[j] + skin {
                    pairs.push((i as u32, j as u32));
                }
            }
        }
        pairs
    }

    /// The list of the parallel build (n >= PARALLEL_PARTICLES) with three radii, in a dense
    /// box (cells of 2 r_max + skin) and with a tenth of the particles scattered over 40 m
    /// (the grid coarsened until it has no more than 8 n + 64 cells), against all pairs
    /// tested (the serial build of a dense box is `matches_brute_force_and_keeps_history`).
    /// Catches a cell smaller than the largest reach (pairs of large particles missed), a
    /// cell index or a neighbour-cell range off by one, a grid that is not coarsened or is
    /// clamped at the wrong end, pairs lost in the parallel merge.
    #[test]
    fn parallel_build_matches_brute_force_with_mixed_radii_and_scatter() {
        let n = PARALLEL_PARTICLES + 404;
        let radii: Vec<f64> = (0..n).map(|i| [1e-3, 2e-3, 3.5e-3][i % 3]).collect();
        let skin = 0.4e-3;
        for scattered in [false, true] {
            let mut seed = 7u64;
            let pos: Vec<Vector3<f64>> = (0..n)
                .map(|i| {
                    let u = uniform3(&mut seed);
                    if scattered && i % 10 == 3 {
                        (u - Vector3::repeat(0.5)) * 40.0
                    } else {
                        u * 0.08 - Vector3::new(0.02, 0.05, 0.1)
                    }
                })
                .collect();
            let mut nl = NeighborList::new(skin);
            assert!(nl.update(&pos, &radii));
            let want = brute_force(&pos, &radii, skin);
            assert!(want.len() > n, "{} pairs", want.len());
            assert_eq!(nl.pairs, want, "scattered: {scattered}");
        }
    }

    /// `clone_from` into a list of other pairs, histories, skin, reference positions,
    /// rebuild count and id gives the source's list, field by field (`PartialEq` compares
    /// them all): catches a field the hand-written `Clone` forgets.
    #[test]
    fn clone_from_gives_the_source_list() {
        let mut seed = 7u64;
        let pos: Vec<Vector3<f64>> = (0..60).map(|_| uniform3(&mut seed) * 0.02).collect();
        let radii = vec![2e-3; pos.len()];
        let mut source = NeighborList::new(0.5e-3);
        source.update(&pos, &radii);
        source
            .history_m
            .iter_mut()
            .for_each(|h| *h = Vector3::new(1.0, 2.0, 3.0));
        source.id();
        let mut other = NeighborList::new(0.1e-3);
        other.update(&pos[..30], &radii[..30]);
        assert_ne!(other, source);
        other.clone_from(&source);
        assert_eq!(other, source);
        assert_eq!(source.clone(), source);
    }

    /// Through a rebuild after every particle has moved, each pair that stays a candidate
    /// keeps its own history (every old pair given a different one) and each new pair
    /// starts from zero. Catches a merge of the two sorted lists that skips or misaligns
    /// pairs, or carries a history to a pair that was not a candidate.
    #[test]
    fn each_remaining_pair_keeps_its_history_through_a_rebuild() {
        let mut seed = 99u64;
        let mut pos: Vec<Vector3<f64>> = (0..300).map(|_| uniform3(&mut seed) * 0.05).collect();
        let radii = vec![2e-3; pos.len()];
        let mut nl = NeighborList::new(0.5e-3);
        nl.update(&pos, &radii);
        let old_pairs = nl.pairs.clone();
        let mark = |(i, j): (u32, u32)| Vector3::new(1.0 + i as f64, 1.0 + j as f64, 1.0);
        for (k, &pair) in old_pairs.iter().enumerate() {
            nl.history_m[k] = mark(pair);
        }
        for x in &mut pos {
            *x += uniform3(&mut seed) * 2e-3;
        }
        assert!(nl.update(&pos, &radii));
        let (mut kept, mut new) = (0, 0);
        for (k, pair) in nl.pairs.iter().enumerate() {
            if old_pairs.binary_search(pair).is_ok() {
                assert_eq!(nl.history_m[k], mark(*pair), "{pair:?}");
                kept += 1;
            } else {
                assert_eq!(nl.history_m[k], Vector3::zeros(), "{pair:?}");
                new += 1;
            }
        }
        assert_eq!(nl.history_m.len(), nl.pairs.len());
        assert!(kept > 10 && new > 10, "kept {kept}, new {new}");
    }

    /// The staleness test: a particle that has moved more than skin / 2 from its position
    /// at the last build (0.2 mm for a 0.4 mm skin; 0.21 mm and 0.19 mm tried, along a
    /// diagonal) makes the list stale, on the serial and the parallel path of `any_moved`
    /// and in `moved`, but a move of exactly skin / 2 does not; `update` rebuilds then (and
    /// only then, or for another particle count). Catches a threshold of skin or skin / 4,
    /// a distance of the sum of the positions, a staleness test that always or never
    /// fires, a test of "at least" skin / 2 instead of "more than".
    #[test]
    fn the_list_is_stale_once_a_particle_has_moved_half_the_skin() {
        let skin = 0.4e-3;
        for n in [10, PARALLEL_PARTICLES] {
            let pos: Vec<Vector3<f64>> = (0..n)
                .map(|i| Vector3::new(i as f64 * 0.01, 1.0, -2.0))
                .collect();
            let radii = vec![2e-3; n];
            let mut nl = NeighborList::new(skin);
            assert!(nl.update(&pos, &radii));
            assert_eq!(nl.rebuilds, 1);
            assert!(!nl.update(&pos, &radii));
            // Exactly skin / 2 (along x from x = 0: the squared distance is (skin / 2)^2
            // bit for bit) is not more than skin / 2: not stale.
            let mut half = pos.clone();
            half[0].x += 0.5 * skin;
            assert!(!nl.moves().any_moved(&half), "{n} particles, skin / 2");
            assert!(!nl.moves().moved(0, &half[0]));
            let diagonal = Vector3::new(1.0, -2.0, 2.0) / 3.0;
            for (step, stale) in [(0.19e-3, false), (0.21e-3, true)] {
                let mut moved = pos.clone();
                moved[n - 3] += diagonal * step;
                let m = nl.moves();
                assert_eq!(m.any_moved(&moved), stale, "{n} particles, {step} m");
                assert_eq!(m.moved(n - 3, &moved[n - 3]), stale);
                assert!(!m.moved(n - 4, &moved[n - 4]));
                assert!(!m.moved(n, &moved[n - 3]), "no reference: not moved");
                assert_eq!(nl.update(&moved, &radii), stale);
            }
            assert_eq!(nl.rebuilds, 2);
            assert!(nl.update_known(&pos[..n - 1], &radii[..n - 1], false));
            assert_eq!(nl.rebuilds, 3);
        }
    }

    /// The squares ((r_i + r_j)(1 + 1e-12))^2 of the contact loop's rejection for pairs of
    /// unlike radii, after a build and, for a list restored from a snapshot (postcard, as
    /// the FMU's state: the field is not stored), after `ensure_touch_reach2_m2`. Catches
    /// a reach of one radius, of the difference, a margin that shrinks the reach, or a
    /// restored list left without the squares.
    #[test]
    fn touch_reach_squares_are_the_touching_distances() {
        let pos = [
            Vector3::zeros(),
            Vector3::new(4e-3, 0.0, 0.0),
            Vector3::new(-2.5e-3, 0.0, 0.0),
        ];
        let radii = [1e-3, 3e-3, 1.5e-3];
        let mut nl = NeighborList::new(0.5e-3);
        nl.update(&pos, &radii);
        assert_eq!(nl.pairs, [(0, 1), (0, 2)]);
        // Hand values: (4 mm (1 + 1e-12))^2 and (2.5 mm (1 + 1e-12))^2.
        let want = [16e-6 * (1.0 + 2e-12), 6.25e-6 * (1.0 + 2e-12)];
        let bytes = postcard::to_allocvec(&nl).unwrap();
        let mut restored: NeighborList = postcard::from_bytes(&bytes).unwrap();
        assert!(restored.touch_reach2_m2.is_empty());
        restored.ensure_touch_reach2_m2(&radii);
        for got in [&nl.touch_reach2_m2, &restored.touch_reach2_m2] {
            assert_eq!(got.len(), 2);
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() < 1e-15 * w, "{got:?} against {want:?}");
            }
        }
    }

    /// The pair adjacency of a hand-made list, pairs (0, 1), (0, 3), (1, 2), (2, 3) of five
    /// particles (4 alone): particle 0 has entries 2 * 0 and 2 * 1, particle 1 2 * 0 + 1
    /// and 2 * 2, particle 2 2 * 2 + 1 and 2 * 3, particle 3 2 * 1 + 1 and 2 * 3 + 1;
    /// after a rebuild of the list to the one pair (0, 4) the table follows it, and for
    /// another particle count it is rebuilt too. Catches a table that is not rebuilt for a
    /// new build of the list, offsets or entries off by one, the ends swapped.
    #[test]
    fn pair_adjacency_lists_each_particles_pairs_in_pair_order() {
        let mut nl = NeighborList::new(0.5e-3);
        nl.pairs = vec![(0, 1), (0, 3), (1, 2), (2, 3)];
        let mut adj = PairAdjacency::default();
        adj.refresh(&mut nl, 5);
        let want: [&[u32]; 5] = [&[0, 2], &[1, 4], &[5, 6], &[3, 7], &[]];
        for (i, w) in want.iter().enumerate() {
            assert_eq!(adj.of(i), *w, "particle {i}");
        }
        // A second refresh for the same build keeps the table.
        adj.refresh(&mut nl, 5);
        assert_eq!(adj.of(2), &[5, 6]);
        // A rebuild: particles 0 and 4 touching, the others far apart.
        let pos: Vec<Vector3<f64>> = [0.0, 1.0, 2.0, 3.0, 0.004]
            .iter()
            .map(|&x| Vector3::new(x, 0.0, 0.0))
            .collect();
        nl.rebuild(&pos, &[2e-3; 5]);
        assert_eq!(nl.pairs, [(0, 4)]);
        adj.refresh(&mut nl, 5);
        let want: [&[u32]; 5] = [&[0], &[], &[], &[], &[1]];
        for (i, w) in want.iter().enumerate() {
            assert_eq!(adj.of(i), *w, "particle {i} after the rebuild");
        }
        // The same build for six particles (a sixth one alone).
        adj.refresh(&mut nl, 6);
        assert_eq!(adj.of(4), &[1]);
        assert_eq!(adj.of(5), &[] as &[u32]);
    }

    #[test]
    fn matches_brute_force_and_keeps_history() {
        let mut pos = Vec::new();
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..300 {
            pos.push(Vector3::new(rnd(), rnd(), rnd()) * 0.05);
        }
        let radii = vec![2e-3; pos.len()];
        let mut nl = NeighborList::new(0.5e-3);
        nl.update(&pos, &radii);
        let mut brute = Vec::new();
        for i in 0..pos.len() {
            for j in i + 1..pos.len() {
                if (pos[j] - pos[i]).norm() < 4.5e-3 {
                    brute.push((i as u32, j as u32));
                }
            }
        }
        assert_eq!(nl.pairs, brute);
        assert!(!nl.pairs.is_empty());
        nl.history_m[0] = Vector3::new(1.0, 2.0, 3.0);
        let first = nl.pairs[0];
        nl.rebuild(&pos, &radii);
        assert_eq!(nl.pairs[0], first);
        assert_eq!(nl.history_m[0], Vector3::new(1.0, 2.0, 3.0));
        assert!(!nl.update(&pos, &radii));
    }
}
