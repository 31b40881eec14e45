//! The small-system solver: a block LU of the tangent in its own 6x6 blocks (one block row
//! and column per free particle), for up to [`MAX_BLOCKS`] free particles.
//!
//! Owns: a minimum-degree ordering of the block graph (free particles coupled by intact
//! bonds and neighbour-list pairs) with its filled pattern, kept while the pattern does not
//! change; the numeric factorisation P_k D_k = L_k U_k of every pivot block (partial
//! pivoting inside the block) with the off-diagonal blocks L_jk = A_jk U_k^-1 and
//! U_kj = L_k^-1 P_k A_kj of the right-looking block elimination (Golub and Van Loan,
//! Matrix Computations, 4th ed., section 3.2.11 "block LU"), and the two block triangular
//! solves. Does not assemble the tangent (module `sparse` does: this module reads its
//! blocks) and does not decide when to factorise (module `super`).
//!
//! The numeric elimination (`eliminate`, with the 6x6 block kernels inlined into it) is
//! compiled also for AVX2 and chosen at run time, as the solve is: no FMA, the same
//! operations in the same order, so the same bits (the quasi-static fingerprint of
//! tests/quasi_static.rs `quasi_static_ramp_only` is unchanged). Callgrind, 500 calls to
//! 1 mm: 17.6 M -> 10.7 M instructions per factorisation on spherical_random, 1.94 M ->
//! 1.53 M on the cube (which includes its symbolic factorisations).
//!
//! Why: faer's sparse LU orders the columns for any row pivoting (COLAMD, fill bounded by
//! the Cholesky factor of K^T K) and solves by supernodes; on the cube (91 particles, 546
//! unknowns) a triangular solve cost about 341 k instructions, a third of a communication
//! step. The tangent is a stiffness matrix, symmetric up to the co-rotational and
//! frictional terms and with a positive (semi-)definite symmetric part at a stable
//! equilibrium, so pivoting across blocks is not needed and the fill is that of the
//! symmetric block pattern (the Cholesky fill), elimination in 6x6 blocks needs no index
//! per entry, and the block operations are short fixed-size loops the compiler unrolls.
//!
//! Guard: a pivot block whose partial-pivoting LU has a pivot at or below [`PIVOT_FLOOR`]
//! of the mean diagonal stiffness (the regularisation puts the smallest legitimate pivot at
//! `REGULARISATION` of it, 1e4 times higher), a non-finite value, or an element growth
//! max|U| / max|A| above [`MAX_GROWTH`] ends the factorisation with `false`; the caller then
//! uses faer's LU with row pivoting for this tangent.
//!
//! The regularised matrix is the one module `sparse` factorises (the same rule, written
//! again here, and a test checks that both solve the same system): entries of pinned block
//! rows and columns zero, the mean diagonal stiffness of the translational and of the
//! rotational unknowns on a pinned particle's diagonal, and `REGULARISATION` times it added
//! to every other diagonal entry.

use super::REGULARISATION;

/// Free particles up to which this solver is used (module docs). Measured on one tangent
/// each (`tests::block_lu_survey`, loaded machine, load 9-10), numeric factorisation and
/// one solve, block LU against faer's LU: cube (91 particles) 0.4-0.6 ms / 2.0-2.2 ms and
/// 10 us / 30-235 us; spherical_random (120) 3.3 ms / 9.2 ms and 37 us / 290 us;
/// diamond_block_3 (276) 4.8 ms / 15 ms and 58 us / 690 us; diamond_block_4 (617) 30 ms /
/// 68 ms and 0.51 ms / 2.4 ms. Above this the large-system methods of module `sparse` take
/// over from 1,000 particles on.
pub const MAX_BLOCKS: usize = 700;
/// A pivot at or below this fraction of the mean diagonal stiffness fails the factorisation.
pub const PIVOT_FLOOR: f64 = 1e-12;
/// An element growth max|U| / max|A| above this fails the factorisation.
pub const MAX_GROWTH: f64 = 1e8;

type Block = [f64; 36];

/// The assembled tangent as module `sparse` holds it: the number of block rows, the block
/// keys (row, column) of a symmetric pattern with every diagonal block, the blocks (row-major,
/// without regularisation, in the order of the keys) and the pinned particles.
pub struct Assembled<'a> {
    pub n_blocks: usize,
    pub keys: &'a [(u32, u32)],
    pub blocks: &'a [Block],
    pub pinned: &'a [bool],
}

/// The ordering, filled pattern and numeric block LU (module docs).
#[derive(Default)]
pub struct BlockLu {
    n: usize,
    /// The pattern the symbolic part was computed for.
    keys: Vec<(u32, u32)>,
    /// Elimination position of each block row, and the block row at each position.
    pos: Vec<u32>,
    order: Vec<u32>,
    /// Per position k: the later positions coupled to it in the filled pattern (sorted),
    /// `adj[adj_start[k]..adj_start[k + 1]]`, with the slots of L(j, k) and U(k, j).
    adj_start: Vec<usize>,
    adj: Vec<u32>,
    lower_slot: Vec<u32>,
    upper_slot: Vec<u32>,
    /// Slot of the block (position i, position j) of the filled pattern, n x n.
    loc: Vec<u32>,
    /// Slot of each key's block.
    key_slot: Vec<u32>,
    /// Block values: the regularised matrix, then its factors.
    val: Vec<Block>,
    /// Row interchanges of each pivot block (LAPACK convention: row r swapped with piv[r]).
    piv: Vec<[u8; 6]>,
    /// Work: the L and U blocks of the current elimination step, the solve vector.
    lk: Vec<Block>,
    uk: Vec<Block>,
    y: Vec<f64>,
    /// The factors packed for the triangular solves: per position its factored pivot
    /// block, and per entry of `adj` the block L(j, k) and the block U(k, j), each
    /// transposed (column-major), so that a block times a vector runs down contiguous
    /// columns (vectorised over the rows; every row sums its products in the same order).
    diag: Vec<Block>,
    lt: Vec<Block>,
    ut: Vec<Block>,
    translational_stiffness_n_m: f64,
    factored: bool,
}

/// Unassigned slot.
const NONE: u32 = u32::MAX;

impl BlockLu {
    /// Whether a factorisation of `n` unknowns is kept.
    pub fn is_factored(&self, n: usize) -> bool {
        self.factored && 6 * self.n == n
    }

    /// Forgets the factorisation (the caller factorises with another method).
    pub fn invalidate(&mut self) {
        self.factored = false;
    }

    /// Mean translational diagonal stiffness of the last factorised tangent (N/m).
    pub fn translational_stiffness_n_m(&self) -> f64 {
        self.translational_stiffness_n_m
    }

    /// Factorises the regularised tangent `a` (module docs); false (nothing kept) when a
    /// guard fails. Returns in `symbolic` whether a new ordering was computed.
    pub fn factor(&mut self, a: &Assembled<'_>, symbolic: &mut bool) -> bool {
        self.factored = false;
        *symbolic = false;
        if a.n_blocks != self.n || a.keys != self.keys.as_slice() {
            self.symbolic(a);
            *symbolic = true;
        }
        let n = self.n;
        // Mean diagonal stiffness of the translational and rotational unknowns (the rule of
        // module `sparse`).
        let (diag, k_t) = super::sparse::diagonal_scales(
            a.keys
                .iter()
                .zip(a.blocks)
                .filter(|(&(r, c), _)| r == c && !a.pinned[r as usize])
                .map(|(_, blk)| blk),
        );
        self.translational_stiffness_n_m = k_t;
        for v in self.val.iter_mut() {
            *v = [0.0; 36];
        }
        let mut a_max = 0.0f64;
        for (k, &(r, c)) in a.keys.iter().enumerate() {
            let (r, c) = (r as usize, c as usize);
            let pinned = a.pinned[r] || a.pinned[c];
            let dst = &mut self.val[self.key_slot[k] as usize];
            if !pinned {
                *dst = a.blocks[k];
            }
            if r == c {
                for i in 0..6 {
                    let d = diag[i / 3];
                    dst[7 * i] += if a.pinned[c] { d } else { REGULARISATION * d };
                }
            }
            for v in dst.iter() {
                if !v.is_finite() {
                    return false;
                }
                a_max = a_max.max(v.abs());
            }
        }
        let floor = PIVOT_FLOOR * diag[0].min(diag[1]);
        let pattern = Pattern {
            n,
            adj_start: &self.adj_start,
            adj: &self.adj,
            lower_slot: &self.lower_slot,
            upper_slot: &self.upper_slot,
            loc: &self.loc,
        };
        let Some(u_max) = eliminate(
            &pattern,
            &mut self.val,
            &mut self.piv,
            &mut self.lk,
            &mut self.uk,
            floor,
        ) else {
            return false;
        };
        if !(u_max.is_finite() && u_max <= MAX_GROWTH * a_max) {
            return false;
        }
        self.diag.clear();
        self.diag
            .extend((0..n).map(|k| self.val[self.loc[k * n + k] as usize]));
        self.lt.clear();
        self.lt.extend(
            self.lower_slot
                .iter()
                .map(|&s| transposed(&self.val[s as usize])),
        );
        self.ut.clear();
        self.ut.extend(
            self.upper_slot
                .iter()
                .map(|&s| transposed(&self.val[s as usize])),
        );
        self.factored = true;
        true
    }

    /// Minimum-degree ordering of the block graph of `a` (ties to the lowest index) and the
    /// filled pattern it gives.
    fn symbolic(&mut self, a: &Assembled<'_>) {
        let n = a.n_blocks;
        self.n = n;
        self.keys.clear();
        self.keys.extend_from_slice(a.keys);
        let words = n.div_ceil(64).max(1);
        let mut graph = vec![0u64; n * words];
        for &(r, c) in a.keys {
            let (r, c) = (r as usize, c as usize);
            if r != c {
                graph[r * words + c / 64] |= 1 << (c % 64);
                graph[c * words + r / 64] |= 1 << (r % 64);
            }
        }
        let mut done = vec![false; n];
        let mut degree: Vec<u32> = (0..n)
            .map(|v| {
                graph[v * words..(v + 1) * words]
                    .iter()
                    .map(|w| w.count_ones())
                    .sum()
            })
            .collect();
        self.order.clear();
        self.pos.clear();
        self.pos.resize(n, 0);
        // Neighbours (by block row) of each eliminated node at its elimination.
        let mut nbrs: Vec<Vec<u32>> = Vec::with_capacity(n);
        let mut clique = vec![0u64; words];
        for step in 0..n {
            let v = (0..n)
                .filter(|&v| !done[v])
                .min_by_key(|&v| (degree[v], v))
                .unwrap_or(0);
            done[v] = true;
            self.pos[v] = step as u32;
            self.order.push(v as u32);
            clique.copy_from_slice(&graph[v * words..(v + 1) * words]);
            let members: Vec<u32> = (0..n)
                .filter(|&u| clique[u / 64] >> (u % 64) & 1 == 1)
                .map(|u| u as u32)
                .collect();
            // Eliminating v joins its neighbours into a clique and removes v.
            for &u in &members {
                let u = u as usize;
                let row = &mut graph[u * words..(u + 1) * words];
                for (w, c) in row.iter_mut().zip(&clique) {
                    *w |= c;
                }
                row[u / 64] &= !(1 << (u % 64));
                row[v / 64] &= !(1 << (v % 64));
                degree[u] = row.iter().map(|w| w.count_ones()).sum();
            }
            nbrs.push(members);
        }
        // Slots: the diagonal blocks, then per position its L and U blocks.
        self.loc.clear();
        self.loc.resize(n * n, NONE);
        let mut slots = 0u32;
        for k in 0..n {
            self.loc[k * n + k] = slots;
            slots += 1;
        }
        self.adj_start.clear();
        self.adj.clear();
        self.lower_slot.clear();
        self.upper_slot.clear();
        self.adj_start.push(0);
        for (k, members) in nbrs.iter().enumerate() {
            let mut later: Vec<u32> = members.iter().map(|&u| self.pos[u as usize]).collect();
            later.sort_unstable();
            for &j in &later {
                let j = j as usize;
                self.loc[j * n + k] = slots;
                self.lower_slot.push(slots);
                self.loc[k * n + j] = slots + 1;
                self.upper_slot.push(slots + 1);
                slots += 2;
            }
            self.adj.extend_from_slice(&later);
            self.adj_start.push(self.adj.len());
        }
        self.key_slot = a
            .keys
            .iter()
            .map(|&(r, c)| {
                let (pr, pc) = (self.pos[r as usize] as usize, self.pos[c as usize] as usize);
                self.loc[pr * n + pc]
            })
            .collect();
        self.val = vec![[0.0; 36]; slots as usize];
        self.piv = vec![[0; 6]; n];
        self.y = vec![0.0; 6 * n];
    }

    /// Stored off-diagonal blocks of L and of U, each (for diagnostics and tests).
    #[cfg(test)]
    pub fn factor_blocks(&self) -> usize {
        self.adj.len()
    }

    /// Solves K x = rhs in place with the kept factorisation.
    pub fn solve(&mut self, rhs: &mut [f64]) {
        if !self.factored {
            return;
        }
        let f = Packed {
            order: &self.order,
            diag: &self.diag,
            piv: &self.piv,
            adj_start: &self.adj_start,
            adj: &self.adj,
            lt: &self.lt,
            ut: &self.ut,
        };
        solve_packed(&f, &mut self.y, rhs);
    }
}

/// The filled pattern of [`BlockLu`] the numeric elimination reads.
struct Pattern<'a> {
    n: usize,
    adj_start: &'a [usize],
    adj: &'a [u32],
    lower_slot: &'a [u32],
    upper_slot: &'a [u32],
    loc: &'a [u32],
}

/// The numeric right-looking block elimination of [`BlockLu::factor`] over the filled
/// pattern `f`, in place in the block values `val` (the regularised matrix in, its factors
/// out), the pivots into `piv`; `lk` and `uk` are work buffers. Returns the largest
/// magnitude of U (for the growth guard), `None` when a pivot block fails [`lu6`]'s guard
/// at `floor`. Compiled also for AVX2 (no FMA: the same operations in the same order, the
/// same bits), chosen at run time.
#[multiversion::multiversion(targets("x86_64+avx2+avx"))]
fn eliminate<'a>(
    f: &Pattern<'a>,
    val: &mut [Block],
    piv: &mut [[u8; 6]],
    lk: &mut Vec<Block>,
    uk: &mut Vec<Block>,
    floor: f64,
) -> Option<f64> {
    let n = f.n;
    let mut u_max = 0.0f64;
    for k in 0..n {
        let (s, e) = (f.adj_start[k], f.adj_start[k + 1]);
        let d_slot = f.loc[k * n + k] as usize;
        piv[k] = lu6(&mut val[d_slot], floor)?;
        let d = val[d_slot];
        for v in d.iter() {
            u_max = u_max.max(v.abs());
        }
        lk.clear();
        uk.clear();
        for m in s..e {
            // U(k, j) = L_k^-1 P_k A(k, j); L(j, k) = A(j, k) U_k^-1.
            let us = f.upper_slot[m] as usize;
            let ls = f.lower_slot[m] as usize;
            let mut u = val[us];
            forward6(&d, &piv[k], &mut u);
            let mut l = val[ls];
            right_upper6(&d, &mut l);
            val[us] = u;
            val[ls] = l;
            for v in u.iter() {
                u_max = u_max.max(v.abs());
            }
            uk.push(u);
            lk.push(l);
        }
        // Schur complement: A(i, j) -= L(i, k) U(k, j) over the coupled positions.
        for (mi, &i) in f.adj[s..e].iter().enumerate() {
            let row = i as usize * n;
            for (mj, &j) in f.adj[s..e].iter().enumerate() {
                let t = f.loc[row + j as usize] as usize;
                sub_mul6(&mut val[t], &lk[mi], &uk[mj]);
            }
        }
    }
    Some(u_max)
}

/// The packed factors of [`BlockLu`] a solve reads.
struct Packed<'a> {
    order: &'a [u32],
    diag: &'a [Block],
    piv: &'a [[u8; 6]],
    adj_start: &'a [usize],
    adj: &'a [u32],
    lt: &'a [Block],
    ut: &'a [Block],
}

/// The block of `b` transposed (row-major <-> column-major).
fn transposed(b: &Block) -> Block {
    std::array::from_fn(|k| b[6 * (k % 6) + k / 6])
}

/// Six entries of `y` from block `k` on.
#[inline(always)]
fn six(y: &[f64], k: usize) -> [f64; 6] {
    let mut v = [0.0; 6];
    v.copy_from_slice(&y[6 * k..6 * k + 6]);
    v
}

/// out -= A x for a 6x6 block A given transposed in `t`; each row sums its products from
/// column 0 up, starting from zero, and is then subtracted (the order of the row-major
/// loop `v = 0; v += a_rc x_c; out_r -= v`).
#[inline(always)]
fn sub_matvec(t: &Block, x: &[f64; 6], out: &mut [f64]) {
    let mut v = [0.0f64; 6];
    for c in 0..6 {
        let xc = x[c];
        let col = &t[6 * c..6 * c + 6];
        for r in 0..6 {
            v[r] += col[r] * xc;
        }
    }
    for (o, v) in out[..6].iter_mut().zip(v) {
        *o -= v;
    }
}

/// The two block triangular solves with the packed factors `f`: `y` the work vector (6 per
/// position), `rhs` the right-hand side in, the solution out. Compiled also for AVX2 (no
/// FMA: the same operations, the same bits), chosen at run time.
#[multiversion::multiversion(targets("x86_64+avx2+avx"))]
fn solve_packed<'a>(f: &Packed<'a>, y: &mut [f64], rhs: &mut [f64]) {
    let n = f.order.len();
    for k in 0..n {
        let b = f.order[k] as usize;
        y[6 * k..6 * k + 6].copy_from_slice(&rhs[6 * b..6 * b + 6]);
    }
    // Forward: y_k = L_k^-1 P_k y_k, then y_j -= L(j, k) y_k for the later j.
    for k in 0..n {
        let d = &f.diag[k];
        let mut yk = six(y, k);
        let piv = &f.piv[k];
        for r in 0..6 {
            yk.swap(r, piv[r] as usize);
        }
        for r in 1..6 {
            let mut v = yk[r];
            for c in 0..r {
                v -= d[6 * r + c] * yk[c];
            }
            yk[r] = v;
        }
        y[6 * k..6 * k + 6].copy_from_slice(&yk);
        let (s, e) = (f.adj_start[k], f.adj_start[k + 1]);
        for (&j, l) in f.adj[s..e].iter().zip(&f.lt[s..e]) {
            let j = j as usize;
            sub_matvec(l, &yk, &mut y[6 * j..6 * j + 6]);
        }
    }
    // Backward: x_k = U_k^-1 (y_k - sum_j U(k, j) x_j).
    for k in (0..n).rev() {
        let mut yk = six(y, k);
        let (s, e) = (f.adj_start[k], f.adj_start[k + 1]);
        for (&j, u) in f.adj[s..e].iter().zip(&f.ut[s..e]) {
            let xj = six(y, j as usize);
            sub_matvec(u, &xj, &mut yk);
        }
        let d = &f.diag[k];
        for r in (0..6).rev() {
            let mut v = yk[r];
            for c in r + 1..6 {
                v -= d[6 * r + c] * yk[c];
            }
            yk[r] = v / d[7 * r];
        }
        y[6 * k..6 * k + 6].copy_from_slice(&yk);
    }
    for k in 0..n {
        let b = f.order[k] as usize;
        rhs[6 * b..6 * b + 6].copy_from_slice(&y[6 * k..6 * k + 6]);
    }
}

/// In-place LU with partial pivoting of a row-major 6x6 block: P A = L U (L unit lower
/// below the diagonal, U on and above it); `None` for a pivot at or below `floor` in
/// magnitude or not finite.
#[inline(always)]
fn lu6(a: &mut Block, floor: f64) -> Option<[u8; 6]> {
    let mut piv = [0u8; 6];
    for c in 0..6 {
        let mut p = c;
        for r in c + 1..6 {
            if a[6 * r + c].abs() > a[6 * p + c].abs() {
                p = r;
            }
        }
        let pivot = a[6 * p + c];
        if !(pivot.abs() > floor && pivot.is_finite()) {
            return None;
        }
        piv[c] = p as u8;
        if p != c {
            for k in 0..6 {
                a.swap(6 * c + k, 6 * p + k);
            }
        }
        let inv = 1.0 / a[6 * c + c];
        for r in c + 1..6 {
            let f = a[6 * r + c] * inv;
            a[6 * r + c] = f;
            for k in c + 1..6 {
                a[6 * r + k] -= f * a[6 * c + k];
            }
        }
    }
    Some(piv)
}

/// b := L^-1 P b for the factors of [`lu6`] in `d` (b a row-major 6x6 block).
#[inline(always)]
fn forward6(d: &Block, piv: &[u8; 6], b: &mut Block) {
    for r in 0..6 {
        let p = piv[r] as usize;
        if p != r {
            for k in 0..6 {
                b.swap(6 * r + k, 6 * p + k);
            }
        }
    }
    for r in 1..6 {
        for c in 0..r {
            let f = d[6 * r + c];
            for k in 0..6 {
                b[6 * r + k] -= f * b[6 * c + k];
            }
        }
    }
}

/// b := b U^-1 for the U of [`lu6`] in `d`.
#[inline(always)]
fn right_upper6(d: &Block, b: &mut Block) {
    for r in 0..6 {
        for c in 0..6 {
            let mut v = b[6 * r + c];
            for m in 0..c {
                v -= b[6 * r + m] * d[6 * m + c];
            }
            b[6 * r + c] = v / d[7 * c];
        }
    }
}

/// t -= l u (6x6 blocks).
#[inline(always)]
fn sub_mul6(t: &mut Block, l: &Block, u: &Block) {
    for r in 0..6 {
        for m in 0..6 {
            let f = l[6 * r + m];
            for c in 0..6 {
                t[6 * r + c] -= f * u[6 * m + c];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::sparse::BlockLu as SparseLu;
    use super::super::{QuasiStaticReport, World};
    use super::*;
    use crate::model::Params;
    use crate::structure::{Structure, StructureKind};
    use nalgebra::Vector3;

    /// The tangent of `w` at its committed state plus a fixed pseudo-random trial
    /// increment (translations up to `trial_m`, rotations up to trial_m / 2 mm: unsymmetric
    /// co-rotational terms) with the top platen at `u_m`, assembled into module `sparse`'s
    /// matrix, and the residual (zero on pinned particles).
    fn assembled(w: &mut World, u_m: f64, trial_m: f64) -> (SparseLu, Vec<f64>, Vec<bool>) {
        let mut lu = SparseLu::default();
        let (r, pinned) = super::super::sparse::trial_tangent(w, &mut lu, u_m, trial_m);
        (lu, r, pinned)
    }

    /// The block LU and faer's LU with row pivoting (module `sparse`) solve the same
    /// regularised system: on the cube's tangent 20 um down with a trial increment of up to
    /// 1 um (unsymmetric) and on a doublet beside a loose particle (pinned: its block is
    /// the mean diagonal, its residual zero), the solutions agree to 1e-9 relative and the
    /// stiffness floors are the same. The kept condition number is about 1e8 (the 1e-8
    /// regularisation of zero-stiffness modes), so both agree to about 1e8 eps. Catches a
    /// different regularisation (pinned rows, the 1e-8 term, the means), a transposed or
    /// misplaced L or U block, a wrong interchange, a wrong ordering map.
    #[test]
    fn solves_the_system_of_the_sparse_lu() {
        let params = Params::default();
        let cube = StructureKind::CubicTetrahedral.build(&params).unwrap();
        let gap = 0.25e-3;
        let r = 2e-3;
        let loose = Structure {
            name: "doublet and a loose particle".into(),
            centres_m: vec![
                Vector3::zeros(),
                Vector3::new(0.0, 0.0, 2.0 * r + gap),
                Vector3::new(20e-3, 0.0, r + 0.5 * gap),
            ],
            radii_m: vec![r; 3],
            bonds: Some(vec![(0, 1)]),
            default_contact_radius_m: 2.15e-3,
        };
        // Tolerances: 1e-9 on the cube; the doublet's zero-stiffness modes (free spins about
        // its axis, rolling of the loose particle) carry only the 1e-8 regularisation, a
        // condition number of about 1e8, so 1e8 eps = 2e-8 is the agreement to expect there.
        let cases = [(cube, 20e-6, 1e-6, 0, 1e-9), (loose, 5e-6, 1e-7, 1, 1e-7)];
        for (s, u_m, trial_m, expect_pinned, tol) in cases {
            let mut w = World::new(&params, &s).unwrap();
            let (mut sparse, r, pinned) = assembled(&mut w, u_m, trial_m);
            assert_eq!(pinned.iter().filter(|p| **p).count(), expect_pinned);
            let mut report = QuasiStaticReport::default();
            let mut block = BlockLu::default();
            let mut symbolic = false;
            assert!(block.factor(&sparse.assembled(), &mut symbolic));
            assert!(sparse.factor(&mut report));
            assert_eq!(
                block.translational_stiffness_n_m(),
                sparse.translational_stiffness_n_m()
            );
            let (mut x_block, mut x_sparse) = (r.clone(), r.clone());
            block.solve(&mut x_block);
            sparse.solve(&mut x_sparse, &mut report);
            let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
            let diff: Vec<f64> = x_block.iter().zip(&x_sparse).map(|(a, b)| a - b).collect();
            let rel = norm(&diff) / norm(&x_sparse);
            println!(
                "{}: {} unknowns, {} off-diagonal blocks per factor, solutions differ by {rel:.2e}",
                s.name,
                r.len(),
                block.factor_blocks()
            );
            assert!(rel < tol, "{}: {rel:e}", s.name);
        }
    }

    /// Dense row-major product of the regularised matrix with x, from the assembled blocks.
    fn block_matvec(keys: &[(u32, u32)], blocks: &[Block], x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; x.len()];
        for (k, &(r, c)) in keys.iter().enumerate() {
            for a in 0..6 {
                for b in 0..6 {
                    y[6 * r as usize + a] += blocks[k][6 * a + b] * x[6 * c as usize + b];
                }
            }
        }
        y
    }

    /// Survey (`QS_CELLS`, default 2,3,4 cells per edge of `diamond_block`, and
    /// spherical_random seed 1): factorisation and solve times of this block LU against
    /// faer's LU on the same tangent, and the fill. Prints, asserts only that both factorise.
    #[test]
    #[ignore = "survey: run with --ignored --nocapture"]
    fn block_lu_survey() {
        use std::time::Instant;
        let params = Params {
            seed: 1,
            ..Params::default()
        };
        let cells: Vec<usize> = std::env::var("QS_CELLS")
            .unwrap_or_else(|_| "2,3,4".into())
            .split(',')
            .map(|c| c.trim().parse().unwrap())
            .collect();
        let mut kinds = vec![
            StructureKind::CubicTetrahedral,
            StructureKind::SphericalRandom,
        ];
        kinds.extend(cells.into_iter().map(StructureKind::DiamondBlock));
        for kind in kinds {
            let s = kind.build(&params).unwrap();
            let mut w = World::new(&params, &s).unwrap();
            let (mut sparse, r, _) = assembled(&mut w, 2e-6, 1e-7);
            let mut block = BlockLu::default();
            let mut symbolic = false;
            let time = |f: &mut dyn FnMut()| {
                let reps = 20;
                let t0 = Instant::now();
                for _ in 0..reps {
                    f();
                }
                t0.elapsed().as_secs_f64() / reps as f64
            };
            assert!(block.factor(&sparse.assembled(), &mut symbolic));
            let mut report = QuasiStaticReport::default();
            assert!(sparse.factor(&mut report));
            let a = sparse.assembled();
            let tb = time(&mut || {
                block.factor(&a, &mut symbolic);
            });
            let ts = time(&mut || {
                sparse.factor(&mut report);
            });
            let mut x = r.clone();
            let sb = time(&mut || block.solve(&mut x));
            let ss = time(&mut || assert!(sparse.solve(&mut x, &mut report)));
            println!(
                "{} ({} free particles): factorisation block {:.3} ms / faer {:.3} ms, solve block {:.1} us / faer {:.1} us, {} off-diagonal blocks per factor",
                s.name,
                r.len() / 6,
                1e3 * tb,
                1e3 * ts,
                1e6 * sb,
                1e6 * ss,
                block.factor_blocks()
            );
        }
    }

    /// A chain of four particles (blocks 0-1-2-3 and 0-3: a ring, so that eliminating one
    /// fills), every block a fixed unsymmetric matrix with a dominant diagonal, and a
    /// diagonal block that needs a row interchange (zero in its (0, 0) entry): the solution
    /// satisfies K x = b to 1e-13 relative (the matrix is well conditioned: its regularisation,
    /// 1e-8 of the diagonal, is far below the round-off tolerance's reach only for the
    /// residual, which is computed with the unregularised blocks plus it here).
    #[test]
    fn solves_a_ring_with_interchanges() {
        let n = 4usize;
        let mut keys = vec![];
        for k in 0..n as u32 {
            keys.push((k, k));
        }
        for (i, j) in [(0u32, 1u32), (1, 2), (2, 3), (0, 3)] {
            keys.push((i, j));
            keys.push((j, i));
        }
        keys.sort_unstable_by_key(|&(r, c)| (c, r));
        let blocks: Vec<Block> = keys
            .iter()
            .map(|&(r, c)| {
                let mut b = [0.0; 36];
                for a in 0..6 {
                    for e in 0..6 {
                        b[6 * a + e] =
                            ((3 * a + 5 * e + 7 * r as usize + 11 * c as usize) % 13) as f64 / 13.0
                                - 0.4;
                    }
                }
                if r == c {
                    for a in 0..6 {
                        b[7 * a] += 8.0;
                    }
                    // Forces a row interchange in the pivot block.
                    b[0] = 0.0;
                    b[6] = 9.0;
                }
                b
            })
            .collect();
        let pinned = vec![false; n];
        let a = Assembled {
            n_blocks: n,
            keys: &keys,
            blocks: &blocks,
            pinned: &pinned,
        };
        let mut lu = BlockLu::default();
        let mut symbolic = false;
        assert!(lu.factor(&a, &mut symbolic));
        assert!(symbolic);
        // The regularised matrix: add the regularisation to the diagonal blocks' copies.
        let mut sum = [0.0; 2];
        for (k, &(r, c)) in keys.iter().enumerate() {
            if r == c {
                for i in 0..6 {
                    sum[i / 3] += blocks[k][7 * i].abs();
                }
            }
        }
        let d = [sum[0] / 12.0, sum[1] / 12.0];
        let mut reg = blocks.clone();
        for (k, &(r, c)) in keys.iter().enumerate() {
            if r == c {
                for i in 0..6 {
                    reg[k][7 * i] += REGULARISATION * d[i / 3];
                }
            }
        }
        let b: Vec<f64> = (0..6 * n).map(|i| (i as f64 * 0.7).sin()).collect();
        let mut x = b.clone();
        lu.solve(&mut x);
        let kx = block_matvec(&keys, &reg, &x);
        let err = kx
            .iter()
            .zip(&b)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-13, "max |K x - b| = {err:e}");
        // The fill: eliminating the first node of the ring couples its two neighbours.
        assert!(lu.factor_blocks() >= 5);
        // The same pattern again: no new ordering.
        assert!(lu.factor(&a, &mut symbolic));
        assert!(!symbolic);
    }

    /// The guards: an element growth past [`MAX_GROWTH`] (blocks [[I, c I], [c I, I]] with
    /// c = 1e9, whose elimination without interchanges between blocks leaves a Schur
    /// complement I - c^2 I: growth 1e9) and a non-finite entry fail the factorisation, so
    /// that the caller uses the LU with row pivoting (which interchanges the block rows
    /// here and is accurate).
    #[test]
    fn growth_and_non_finite_values_fail_the_guard() {
        let keys = vec![(0u32, 0u32), (1, 0), (0, 1), (1, 1)];
        let mut blocks = vec![[0.0; 36]; 4];
        for a in 0..6 {
            blocks[0][7 * a] = 1.0;
            blocks[1][7 * a] = 1e9;
            blocks[2][7 * a] = 1e9;
            blocks[3][7 * a] = 1.0;
        }
        let pinned = vec![false; 2];
        let mut lu = BlockLu::default();
        let mut symbolic = false;
        let a = Assembled {
            n_blocks: 2,
            keys: &keys,
            blocks: &blocks,
            pinned: &pinned,
        };
        assert!(!lu.factor(&a, &mut symbolic));
        assert!(!lu.is_factored(12));
        // With c = 1e3 (growth 1e3) the same pattern factorises.
        for k in [1, 2] {
            for a in 0..6 {
                blocks[k][7 * a] = 1e3;
            }
        }
        let a = Assembled {
            n_blocks: 2,
            keys: &keys,
            blocks: &blocks,
            pinned: &pinned,
        };
        assert!(lu.factor(&a, &mut symbolic));
        blocks[3][35] = f64::NAN;
        let a = Assembled {
            n_blocks: 2,
            keys: &keys,
            blocks: &blocks,
            pinned: &pinned,
        };
        assert!(!lu.factor(&a, &mut symbolic));
    }
}
