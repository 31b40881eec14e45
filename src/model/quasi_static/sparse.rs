//! The tangent as a sparse matrix of 6x6 blocks (one block row and column per free
//! particle) and its LU factorisation by faer (COLAMD ordering, partial pivoting), keeping
//! the symbolic factorisation while the block pattern does not change, the numeric one for
//! reuse (modified Newton), and the work buffers of both (no allocation per factorisation
//! or solve).

use std::collections::HashMap;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::lu::{
    factorize_symbolic_lu, LuRef, LuSymbolicParams, NumericLu, SymbolicLu,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par};

use super::{QuasiStaticReport, REGULARISATION};

/// Block-sparse tangent and its factorisation.
pub struct BlockLu {
    n_blocks: usize,
    /// Block keys (row, col), sorted by (col, row).
    keys: Vec<(u32, u32)>,
    index: HashMap<(u32, u32), usize>,
    /// Per block: rank in its block column, and the first key of that column.
    rank: Vec<usize>,
    col_start: Vec<usize>,
    /// Block values, row-major 6x6, without regularisation.
    blocks: Vec<[f64; 36]>,
    pinned: Vec<bool>,
    /// Mean translational diagonal stiffness of the last factorised tangent (N/m), 0 before.
    translational_stiffness_n_m: f64,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<f64>,
    symbolic: Option<SymbolicLu<usize>>,
    numeric: NumericLu<usize, f64>,
    /// A valid numeric factorisation is in `numeric`.
    factored: bool,
    factor_scratch: Option<MemBuffer>,
    solve_scratch: Option<MemBuffer>,
}

impl Default for BlockLu {
    fn default() -> Self {
        Self {
            n_blocks: 0,
            keys: Vec::new(),
            index: HashMap::new(),
            rank: Vec::new(),
            col_start: Vec::new(),
            blocks: Vec::new(),
            pinned: Vec::new(),
            translational_stiffness_n_m: 0.0,
            col_ptr: Vec::new(),
            row_idx: Vec::new(),
            values: Vec::new(),
            symbolic: None,
            numeric: NumericLu::new(),
            factored: false,
            factor_scratch: None,
            solve_scratch: None,
        }
    }
}

/// faer's choice between its simplicial and supernodal LU: supernodal always. Measured on
/// the cube's tangent (546 unknowns): 2.5-2.7 ms per numeric factorisation against 9-10 ms
/// with faer's automatic choice and 15 ms simplicial; no measurable difference on
/// spherical_random (720 unknowns).
const SUPERNODAL: SupernodalThreshold = SupernodalThreshold::FORCE_SUPERNODAL;

impl BlockLu {
    /// Sets the block pattern: the diagonal of `n_blocks` and both blocks of every pair
    /// (duplicates and self pairs allowed). Keeps the symbolic factorisation when the
    /// pattern is unchanged. Zeroes the values.
    pub fn set_pattern(&mut self, n_blocks: usize, pairs: &[(u32, u32)]) {
        let mut keys: Vec<(u32, u32)> = (0..n_blocks as u32).map(|k| (k, k)).collect();
        for &(i, j) in pairs {
            if i != j {
                keys.push((i, j));
                keys.push((j, i));
            }
        }
        keys.sort_unstable_by_key(|&(r, c)| (c, r));
        keys.dedup();
        if keys != self.keys || n_blocks != self.n_blocks {
            self.n_blocks = n_blocks;
            self.index = keys.iter().enumerate().map(|(k, &key)| (key, k)).collect();
            self.col_start = vec![0; n_blocks + 1];
            for &(_, c) in &keys {
                self.col_start[c as usize + 1] += 1;
            }
            for c in 0..n_blocks {
                self.col_start[c + 1] += self.col_start[c];
            }
            self.rank = keys
                .iter()
                .enumerate()
                .map(|(k, &(_, c))| k - self.col_start[c as usize])
                .collect();
            self.col_ptr = vec![0; 6 * n_blocks + 1];
            self.row_idx.clear();
            for cb in 0..n_blocks {
                let (s, e) = (self.col_start[cb], self.col_start[cb + 1]);
                for b in 0..6 {
                    for &(rb, _) in &keys[s..e] {
                        for a in 0..6 {
                            self.row_idx.push(6 * rb as usize + a);
                        }
                    }
                    self.col_ptr[6 * cb + b + 1] = self.row_idx.len();
                }
            }
            self.values = vec![0.0; self.row_idx.len()];
            self.keys = keys;
            self.symbolic = None;
            self.factored = false;
        }
        self.blocks.clear();
        self.blocks.resize(self.keys.len(), [0.0; 36]);
        self.pinned.clear();
        self.pinned.resize(n_blocks, false);
    }

    fn add_block<const N: usize>(
        &mut self,
        rb: usize,
        cb: usize,
        jac: &[[f64; N]; N],
        r0: usize,
        c0: usize,
    ) {
        let k = self.index[&(rb as u32, cb as u32)];
        let blk = &mut self.blocks[k];
        for a in 0..6 {
            for b in 0..6 {
                // Tangent K = -d(residual)/d(unknowns).
                blk[6 * a + b] -= jac[r0 + a][c0 + b];
            }
        }
    }

    /// Adds -jac of a two-particle law (rows and columns: particle i's 6, then j's 6); a
    /// held particle (`None`) has no unknowns.
    pub fn add_pair(&mut self, i: Option<usize>, j: Option<usize>, jac: &[[f64; 12]; 12]) {
        for (ri, r) in [(0, i), (6, j)] {
            for (ci, c) in [(0, i), (6, j)] {
                if let (Some(r), Some(c)) = (r, c) {
                    self.add_block(r, c, jac, ri, ci);
                }
            }
        }
    }

    /// Adds -jac of a one-particle law.
    pub fn add_single(&mut self, k: usize, jac: &[[f64; 6]; 6]) {
        self.add_block(k, k, jac, 0, 0);
    }

    /// Marks the blocks of particles held by nothing.
    pub fn set_pinned(&mut self, pinned: &[bool]) {
        self.pinned.clear();
        self.pinned.extend_from_slice(pinned);
    }

    /// Mean translational diagonal stiffness of the last factorised tangent (N/m; 0 when
    /// nothing was factorised yet).
    pub fn translational_stiffness_n_m(&self) -> f64 {
        self.translational_stiffness_n_m
    }

    /// Whether a factorisation for `n` unknowns is kept.
    pub fn is_factored(&self, n: usize) -> bool {
        self.factored && 6 * self.n_blocks == n
    }

    /// Factorises the assembled tangent plus the regularisation (module docs); false for a
    /// singular or non-finite matrix.
    pub fn factor(&mut self, report: &mut QuasiStaticReport) -> bool {
        // Mean diagonal stiffness of the translational and rotational unknowns.
        let (mut sum, mut count) = ([0.0f64; 2], [0usize; 2]);
        for k in 0..self.n_blocks {
            if self.pinned[k] {
                continue;
            }
            let blk = &self.blocks[self.index[&(k as u32, k as u32)]];
            for a in 0..6 {
                sum[a / 3] += blk[7 * a].abs();
                count[a / 3] += 1;
            }
        }
        let mean = |t: usize| {
            if count[t] > 0 && sum[t] > 0.0 {
                sum[t] / count[t] as f64
            } else {
                1.0
            }
        };
        let diag = [mean(0), mean(1)];
        self.translational_stiffness_n_m = if count[0] > 0 && sum[0] > 0.0 {
            sum[0] / count[0] as f64
        } else {
            0.0
        };
        for (k, &(rb, cb)) in self.keys.iter().enumerate() {
            let cbu = cb as usize;
            let nb = self.col_start[cbu + 1] - self.col_start[cbu];
            let base = 36 * self.col_start[cbu];
            let blk = &self.blocks[k];
            let pinned = self.pinned[rb as usize] || self.pinned[cbu];
            for b in 0..6 {
                for a in 0..6 {
                    let mut v = if pinned { 0.0 } else { blk[6 * a + b] };
                    if rb == cb && a == b {
                        let d = diag[a / 3];
                        v += if self.pinned[cbu] {
                            d
                        } else {
                            REGULARISATION * d
                        };
                    }
                    self.values[base + b * 6 * nb + 6 * self.rank[k] + a] = v;
                }
            }
        }
        self.factored = false;
        if !self.values.iter().all(|v| v.is_finite()) {
            return false;
        }
        let n = 6 * self.n_blocks;
        let sym = SymbolicSparseColMatRef::new_checked(n, n, &self.col_ptr, None, &self.row_idx);
        if self.symbolic.is_none() {
            let params = LuSymbolicParams {
                supernodal_flop_ratio_threshold: SUPERNODAL,
                ..Default::default()
            };
            match factorize_symbolic_lu(sym, params) {
                Ok(s) => {
                    self.factor_scratch = Some(MemBuffer::new(
                        s.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()),
                    ));
                    self.solve_scratch =
                        Some(MemBuffer::new(s.solve_in_place_scratch::<f64>(1, Par::Seq)));
                    self.symbolic = Some(s);
                    report.symbolic_factorizations += 1;
                }
                Err(_) => return false,
            }
        }
        let (Some(symbolic), Some(scratch)) = (&self.symbolic, &mut self.factor_scratch) else {
            return false;
        };
        let mat = SparseColMatRef::new(sym, &self.values);
        self.factored = symbolic
            .factorize_numeric_lu(
                &mut self.numeric,
                mat,
                Par::Seq,
                MemStack::new(scratch),
                Default::default(),
            )
            .is_ok();
        self.factored
    }

    /// Solves K x = rhs in place with the kept factorisation.
    pub fn solve(&mut self, rhs: &mut [f64]) {
        if !self.factored {
            return;
        }
        let (Some(symbolic), Some(scratch)) = (&self.symbolic, &mut self.solve_scratch) else {
            return;
        };
        let n = rhs.len();
        let lu = LuRef::new_unchecked(symbolic, &self.numeric);
        lu.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(rhs, n, 1),
            Par::Seq,
            MemStack::new(scratch),
        );
    }

    /// The assembled tangent (no regularisation) as a dense row-major n x n matrix.
    pub fn to_dense(&self, out: &mut [f64], n: usize) {
        out.fill(0.0);
        for (k, &(rb, cb)) in self.keys.iter().enumerate() {
            for a in 0..6 {
                for b in 0..6 {
                    out[(6 * rb as usize + a) * n + 6 * cb as usize + b] =
                        self.blocks[k][6 * a + b];
                }
            }
        }
    }
}
