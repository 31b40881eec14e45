//! The tangent as a sparse matrix of 6x6 blocks (one block row and column per free
//! particle) and the solution of K x = r with it, keeping the symbolic factorisation while
//! the block pattern does not change, the numeric one for reuse (modified Newton), and the
//! work buffers (no allocation per factorisation or solve). Two methods, chosen by size:
//!
//! - Up to [`ITERATIVE_MIN_BLOCKS`] free particles: faer's sparse LU of K (COLAMD column
//!   ordering, partial pivoting, supernodal).
//! - From [`ITERATIVE_MIN_BLOCKS`] free particles on: GMRES on K itself (module `gmres`),
//!   right-preconditioned by faer's supernodal LDL^T of the symmetric part
//!   S = (K + K^T) / 2 of a tangent ([`ORDERING`]: nested dissection of the block graph by
//!   the particles' coordinates, module `ordering`; AMD without them), to the relative residual
//!   [`ITERATIVE_TOLERANCE`]: an inexact Newton step (its iterates differ from those with
//!   the LU by the error of the step, the convergence criterion is evaluated on the exact
//!   residual, so the equilibrium found meets the same criterion). faer's LU bounds its fill by
//!   the Cholesky factor of K^T K (any row pivoting fits in it), which on a
//!   three-dimensional lattice is many times the fill of the Cholesky factor of the pattern
//!   of K itself; K is symmetric up to the co-rotational and frictional terms, so S is a
//!   close preconditioner.
//!
//!   Except at the platen contacts ([`FROZEN_CONTACT_LIMIT`]): there the preconditioner
//!   takes each contact block without the coupling of its tangential loads to the overlap
//!   (the Coulomb limit mu F_n of a sliding contact, the Mindlin stiffness S_t of a
//!   sticking one, both growing with the overlap), the contact's tangent at a frozen
//!   friction limit, which is symmetric (`contact_block`). The symmetric part halves that
//!   one-sided coupling into both triangles; S^-1 K = I + S^-1 (K - K^T) / 2 then has
//!   eigenvalues off 1 in proportion to mu S_n over the lateral stiffness of the contact
//!   particle, and the more platen contacts slide as the block is compressed, the more
//!   GMRES iterations a solve takes. With P the matrix without the coupling C,
//!   P^-1 K = I + P^-1 C, and (P^-1 C)^2 involves only the overlap changes that tangential
//!   loads at the contacts cause under P, which are small: its eigenvalues stay near 1.
//!   Measured on `diamond_block_8` (4,501 particles, `tests/quasi_static_large.rs`, the
//!   ramp 0 -> 0.5 mm in 250 steps of 2 um, one thread, loaded machine): 4,461 GMRES
//!   iterations in all with S, growing from 8-10 per solve at 0.12-0.2 mm to 36-39 at
//!   0.48-0.5 mm; with the frozen limit 1,177, 3-4 per solve from 0.12 mm to 0.5 mm; the
//!   same Newton iterations but 3 (327 against 330) and the same reaction forces to the 7
//!   digits printed at every step. Through the FMU on `diamond_block_11` (11,404
//!   particles, `python/benchmarks/quasi_static_large.py --qs-steps 500`, load average
//!   8-9): the whole ramp 0 -> 1 mm in 500 steps with no GMRES solve short of its
//!   tolerance (24 in the first 200 steps with S), 12 LDL^T factorisations, 129 s of CPU.
//!
//!   The LDL^T is factorised and applied in single precision ([`SINGLE_PRECISION_FACTOR`];
//!   GMRES, K and the residuals in double). It is the expensive part (11,404 particles,
//!   loaded machine, in double: 1.6-2.8 s, against 0.2-0.3 s for the assembly of a tangent
//!   and 0.08-0.15 s per GMRES iteration, nearly all of it the two triangular solves with
//!   the factor; in single about half of each), so it is kept across tangents:
//!   `factor` installs the new K for GMRES and keeps the LDL^T of an earlier one as the
//!   preconditioner while that staleness has cost at most [`STALE_ITERATIONS`] GMRES
//!   iterations in total beyond the count of the first solve after the factorisation; the
//!   next `factor` then factorises anew (the classic rent-or-buy rule: staleness never costs
//!   more than the factorisations it saves; every solve counts, the check-only ones
//!   included). Should GMRES not reach the tolerance in [`ITERATIVE_MAX_ITERS`] iterations
//!   with a stale preconditioner, the current S is factorised and the solve retried with
//!   [`ITERATIVE_RETRY_ITERS`]; with a single-precision LDL^T of the current S, once more
//!   with one in double precision. Only then, and only up to [`LU_FALLBACK_MAX_BLOCKS`]
//!   free particles, is the LU of K computed and used instead (also when the LDL^T hits a
//!   zero pivot in both precisions). Beyond that size the best GMRES iterate (its relative
//!   residual below 1: GMRES minimises it) is Newton's step, an inexact one that the exact
//!   residual, the line search and the sub-increments judge; without one (a failed
//!   LDL^T, a non-finite value) the solve fails and the increment is halved. The LU on
//!   10^4 particles costs 64-79 s and 4.2 GB per factorisation against 1-3 s for the
//!   LDL^T: late in the ramp of `diamond_block_11` GMRES with the current LDL^T stopped at
//!   1.1e-2 to 2.9e-2 after 40 iterations (tolerance 1e-2), and each such solve took the LU
//!   ([`ITERATIVE_RETRY_ITERS`]). The counters of each call (`QuasiStaticReport`) say how
//!   often each fallback happened and why.
//!
//!   Kept tangent: Newton keeps the assembled K (GMRES's products) with its preconditioner
//!   across iterations and calls, as the small systems keep their factorisation, while a
//!   step with it (and the secant pairs of the steps since, module `secant`) contracts the
//!   residual by [`KEPT_TANGENT_RATE`]; otherwise the tangent is assembled at the current
//!   iterate. Until 2026-12-22 it was assembled at every Newton iteration (about 0.16 s on
//!   11,404 particles, a third of a step). A kept K makes each step an inexact Newton step
//!   by its drift as well as by GMRES's tolerance; the exact residual and the convergence
//!   criterion judge it as before. Measured on `diamond_block_11`, the first 40 steps of
//!   the ramp (`tests/quasi_static_large.rs`, one thread, `nice -n 5`, the other load of
//!   the 2 cores changing): 2.88 against 2.53 Newton iterations and 11.5 against 10.7
//!   GMRES iterations per step, tangent assemblies 4.6 s against 13.9 s, 29.3 s against
//!   40.3 s of CPU for the 40 steps (steps 11-40: 21.3 s against 30.5 s of wall time at a
//!   load average of 9 against 5), the reaction forces the same to the 7 digits printed but
//!   at one step (18.21392 against 18.21393 N at 46 um, within the residual tolerance).
//!
//!   A solve that only checks convergence (Newton's residual is within its tolerance and it
//!   asks for the energy of the correction, `set_check_only`) stops at [`CHECK_TOLERANCE`].

use std::collections::HashMap;
use std::time::Instant;

use sparse_faer::{LdltOrdering, LdltSymbolic, LuNumeric, LuSymbolic, Pattern};

use super::gmres::Gmres;
use super::ordering::nested_dissection;
use super::{QuasiStaticReport, REGULARISATION};

/// out = K x for K in compressed sparse columns.
fn csc_mul(col_ptr: &[usize], row_idx: &[usize], values: &[f64], x: &[f64], out: &mut [f64]) {
    out.fill(0.0);
    for (col, &xc) in x.iter().enumerate() {
        for p in col_ptr[col]..col_ptr[col + 1] {
            out[row_idx[p]] += values[p] * xc;
        }
    }
}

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
    /// Per block row: the part of its diagonal block from the one-particle laws (the
    /// platen contacts, `add_single`), for the preconditioner ([`contact_block`]).
    single_blocks: Vec<[f64; 36]>,
    pinned: Vec<bool>,
    /// Mean translational diagonal stiffness of the last factorised tangent (N/m), 0 before.
    translational_stiffness_n_m: f64,
    /// K with the regularisation, compressed sparse columns.
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<f64>,
    /// The method for this pattern (module docs).
    method: Method,
    /// The symbolic LU of K's pattern, with its work buffers.
    symbolic: Option<LuSymbolic>,
    numeric: LuNumeric,
    /// A valid numeric LU of `values` is in `numeric`.
    lu_valid: bool,
    /// A valid factorisation (LU, or LDL^T of the symmetric part) is kept.
    factored: bool,
    /// `chol_values` hold the LDL^T of the symmetric part of a tangent of this pattern.
    ldlt_valid: bool,
    /// That tangent is the current one (`values`), not an earlier one.
    ldlt_current: bool,
    /// GMRES iterations of the first solve after the LDL^T was computed.
    fresh_iterations: Option<usize>,
    /// GMRES iterations beyond `fresh_iterations` per solve since then (the cost of the
    /// staleness, [`STALE_ITERATIONS`]).
    stale_iterations: usize,
    /// Lower triangle of S = (K + K^T) / 2, compressed sparse columns (iterative method).
    sym_col_ptr: Vec<usize>,
    sym_row_idx: Vec<usize>,
    sym_values: Vec<f64>,
    /// The symbolic LDL^T of S's pattern, with its work buffer.
    chol_symbolic: Option<LdltSymbolic>,
    /// LDL^T factor values of S (faer's supernodal layout), in single precision
    /// ([`SINGLE_PRECISION_FACTOR`]) or, when that factorisation fails, in double (the
    /// other vector then empty).
    chol_values: Vec<f64>,
    chol_values32: Vec<f32>,
    /// The kept factor is `chol_values32`.
    single: bool,
    /// S and a preconditioned vector in single precision (work buffers).
    sym_values32: Vec<f32>,
    work32: Vec<f32>,
    /// Solution buffer of GMRES.
    x: Vec<f64>,
    gmres: Gmres,
    stats: SolverStats,
    /// A method chosen by the caller instead of by size (tests, benchmarks).
    method_override: Option<Method>,
    /// [`FROZEN_CONTACT_LIMIT`] (tests set it).
    frozen_contact_limit: bool,
    /// The ordering of the LDL^T ([`ORDERING`]).
    ordering: Ordering,
    /// Block positions (m) for the nested dissection (`set_positions`).
    positions: Vec<[f64; 3]>,
    /// Relative residual at which GMRES stops ([`ITERATIVE_TOLERANCE`]).
    tolerance: f64,
    /// The next solves only check convergence ([`CHECK_TOLERANCE`], `set_check_only`).
    check_only: bool,
}

/// The fill-reducing ordering of the LDL^T (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ordering {
    /// faer's approximate minimum degree on the scalar pattern.
    Amd,
    /// Nested dissection of the block graph (module `ordering`).
    NestedDissection,
}

/// How the linear systems are solved (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Sparse LU of K.
    Lu,
    /// GMRES on K, right-preconditioned by the LDL^T of the symmetric part of a tangent.
    SymmetricPreconditioned,
}

/// Counters of the linear solver since the instance began (diagnostics and benchmarks).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolverStats {
    /// Scalar nonzeros of the last factorised K (with its structural zeros).
    pub matrix_nnz: usize,
    /// Stored values of the last LDL^T factor of S (0 for the LU method).
    pub ldlt_factor_values: usize,
    /// LDL^T factorisations of S.
    pub ldlt_factorizations: u32,
    /// Solves by GMRES and their iterations in total.
    pub iterative_solves: u32,
    pub iterative_iterations: u32,
    /// Times the LU of K was computed because the iterative method failed.
    pub lu_fallbacks: u32,
    /// Wall time of symbolic factorisations (s).
    pub symbolic_time_s: f64,
}

/// Free particles from which the iterative method is used (module docs). Measured on
/// diamond blocks (`tests::large_block_survey`, loaded machine, one thread, AMD ordering
/// and BiCGStab, the method's earlier Krylov solver), numeric factorisation LU / LDL^T of
/// S: 0.33 s / 0.04 s at 1,162 particles, 2.4 s / 0.37 s at 3,056, 64 s / 14 s at 11,404 (peak memory 4.2 GB / 0.7 GB); one LU solve costs about one
/// BiCGStab iteration (0.06 s at 3,056), and BiCGStab takes 1 to 6 iterations to 1e-6, so
/// with few solves per factorisation the iterative method is cheaper from about 1,000
/// particles on; with many (a factorisation kept over many steps) the LU's solves are.
pub const ITERATIVE_MIN_BLOCKS: usize = 1000;
/// Relative residual ||K x - r|| / ||r|| at which GMRES stops: an inexact Newton step
/// (the residual and the convergence criterion are evaluated exactly whatever the step).
/// Measured on `diamond_block_11`, steps 1-20 of the ramp (`tests/quasi_static_large.rs`,
/// GMRES with the single-precision LDL^T, Newton on the current tangent, load average 9 on
/// 2 cores, runs back to back): 1e-4 / 1e-3 / 1e-2 took 577 / 494 / 385 GMRES iterations,
/// 45 / 45 / 50 Newton iterations (1e-2: 3 instead of 2 in steps 7-9 and 11, 2 per step
/// from step 12 on, 13-14 GMRES iterations per step there against 20-25 with 1e-4) and
/// 24.1 / 20.7 / 18.9 s of CPU, with the same reaction forces to the 7 digits printed at
/// every step. (Earlier, with BiCGStab and modified Newton, first three steps: 1e-4 and
/// 1e-6 gave the same Newton iterations and forces to 7 digits.) Equal to
/// [`CHECK_TOLERANCE`], so a check-only solve is now an ordinary one.
pub const ITERATIVE_TOLERANCE: f64 = 1e-2;
/// The ordering of the LDL^T. Measured on `diamond_block_11` (11,404 particles, 68,424
/// unknowns, nnz(K) 1.94 M, `tests::large_block_survey` with `QL_AMP=1e-7`, one thread,
/// load average 5 on 2 cores, runs interleaved): faer's AMD 54.0 M stored values of the
/// factor, numeric factorisation 4.7-5.4 s (three runs), peak RSS of the process 531 MB,
/// solve (4 GMRES iterations) 0.56-0.58 s; coordinate bisection (module `ordering`)
/// 29.4 M values, 1.6-2.8 s, 338 MB, 0.33-0.58 s.
pub const ORDERING: Ordering = Ordering::NestedDissection;
/// Relative residual at which GMRES stops when the solve only checks convergence
/// (`set_check_only`): the residual already meets its tolerance and Newton asks for the
/// energy |du . r| of the correction du = K^-1 r it would take (module docs). A correction
/// solved to 1e-2 has that energy to about 1e-2 relative (its error is K^-1 of a residual
/// 1e-2 of r), and du is taken, as any inexact Newton step, only when the energy is above
/// its tolerance; the residual is then below its tolerance already. Measured on
/// `diamond_block_11` (`tests/quasi_static_large.rs`, loaded machine): that last solve of
/// each step took 8-12 GMRES iterations to 1e-4 (when [`ITERATIVE_TOLERANCE`] was 1e-4).
pub const CHECK_TOLERANCE: f64 = 1e-2;
/// Whether the LDL^T preconditioner is factorised and applied in single precision (f32;
/// GMRES, K and the residuals stay in double, so the answer is the solution of K x = r to
/// [`ITERATIVE_TOLERANCE`] as before; a preconditioner only has to be close to K^-1, and
/// GMRES keeps the preconditioned vectors it computed, so the f32 rounding of M^-1 v does
/// not enter the residual it minimises). Half the bytes of the factor to read per
/// application (the cost that dominates). Measured on `diamond_block_11`, steps 1-14 of the
/// ramp (`tests/quasi_static_large.rs`, load average 9 on 2 cores, runs back to back): the
/// same GMRES iterations (109, 54, 31, 26, 27, 24, 19, 20, 26, 24, 19, 16, 25, 19 against
/// 107, 53, 31, 26, 27, 24, 19, 20, 25, 23, 22, 16, 24, 18 in double), the same Newton
/// iterations and reaction forces to the 7 digits printed, 0.04 s per application against
/// 0.09 s, numeric factorisation 0.6-1.1 s against 1.35-1.85 s, 35.6 s against 58.6 s for
/// the 14 steps.
pub const SINGLE_PRECISION_FACTOR: bool = true;
/// Whether the preconditioner takes the platen contacts' blocks without the coupling of
/// their tangential loads to the overlap ([`contact_block`]) instead of their symmetric
/// part (module docs).
pub const FROZEN_CONTACT_LIMIT: bool = true;
/// GMRES iterations with a stale LDL^T before it is refactorised (module docs; the Krylov
/// basis of 68,424 unknowns then takes 44 MB).
pub const ITERATIVE_MAX_ITERS: usize = 40;
/// GMRES iterations with the LDL^T of the current tangent before the next fallback (module
/// docs; the Krylov basis of 68,424 unknowns then takes 132 MB). Measured on
/// `diamond_block_11` (`tests/quasi_static_large.rs`, 2 um steps, loaded machine): with the
/// LDL^T of the current tangent GMRES took 8 iterations per solve at the first step, 12
/// at step 40, 30 at step 116, and from step 174 (0.348 mm) on it stopped at 1.1e-2 to
/// 2.9e-2 after 40 (the tolerance 1e-2), where each of those solves fell back to the LU of
/// K (74-79 s per factorisation, against 2.8 s for the LDL^T there).
pub const ITERATIVE_RETRY_ITERS: usize = 120;
/// Newton keeps the assembled tangent of the iterative method (for GMRES's products and as
/// the base of the secant pairs) while a step with it contracts the residual by at least
/// this factor (module docs, "Kept tangent"); the small systems' rule (`REUSE_RATE`, 0.5)
/// weighs a factorisation against an iteration, this one an assembly (about 0.16 s on
/// 11,404 particles, three to four GMRES iterations) against a Newton iteration (a solve
/// of three to five GMRES iterations and a residual evaluation).
pub const KEPT_TANGENT_RATE: f64 = 0.05;
/// Free particles up to which a failure of the iterative method falls back to the LU of K
/// (module docs). The LU's numeric factorisation (the LU column of a table in
/// `docs/performance.md`, loaded machine): 2.4 s at 3,056 particles, 13.8 s and 0.9 GB at
/// 4,501, 64 s and 4.2 GB at 11,404 (74-79 s late in the ramp).
pub const LU_FALLBACK_MAX_BLOCKS: usize = 3500;
/// Extra GMRES iterations (module docs) that a kept LDL^T of an earlier tangent may cost
/// before the next tangent is factorised: about the cost of one numeric factorisation in
/// iterations (11,404 particles, loaded machine: 1.6-2.8 s against 0.08-0.15 s per
/// iteration).
pub const STALE_ITERATIONS: usize = 15;

impl Default for BlockLu {
    fn default() -> Self {
        Self {
            n_blocks: 0,
            keys: Vec::new(),
            index: HashMap::new(),
            rank: Vec::new(),
            col_start: Vec::new(),
            blocks: Vec::new(),
            single_blocks: Vec::new(),
            pinned: Vec::new(),
            translational_stiffness_n_m: 0.0,
            col_ptr: Vec::new(),
            row_idx: Vec::new(),
            values: Vec::new(),
            method: Method::Lu,
            symbolic: None,
            numeric: LuNumeric::default(),
            lu_valid: false,
            factored: false,
            ldlt_valid: false,
            ldlt_current: false,
            fresh_iterations: None,
            stale_iterations: 0,
            sym_col_ptr: Vec::new(),
            sym_row_idx: Vec::new(),
            sym_values: Vec::new(),
            chol_symbolic: None,
            chol_values: Vec::new(),
            chol_values32: Vec::new(),
            single: false,
            sym_values32: Vec::new(),
            work32: Vec::new(),
            x: Vec::new(),
            gmres: Gmres::default(),
            stats: SolverStats::default(),
            method_override: None,
            frozen_contact_limit: FROZEN_CONTACT_LIMIT,
            ordering: ORDERING,
            positions: Vec::new(),
            tolerance: ITERATIVE_TOLERANCE,
            check_only: false,
        }
    }
}

/// faer's choice between its simplicial and supernodal LU: supernodal always. Measured on
/// the cube's tangent (546 unknowns): 2.5-2.7 ms per numeric factorisation against 9-10 ms
/// with faer's automatic choice and 15 ms simplicial; no measurable difference on
/// spherical_random (720 unknowns).
const FORCE_SUPERNODAL: bool = true;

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
        let method = self
            .method_override
            .unwrap_or(if n_blocks >= ITERATIVE_MIN_BLOCKS {
                Method::SymmetricPreconditioned
            } else {
                Method::Lu
            });
        if keys != self.keys || n_blocks != self.n_blocks || method != self.method {
            self.n_blocks = n_blocks;
            self.method = method;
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
            // Lower triangle of S: per column 6 cb + b, the rows a >= b of the diagonal
            // block, then all rows of the blocks below it.
            self.sym_col_ptr.clear();
            self.sym_row_idx.clear();
            if method == Method::SymmetricPreconditioned {
                self.sym_col_ptr.resize(6 * n_blocks + 1, 0);
                for cb in 0..n_blocks {
                    let (s, e) = (self.col_start[cb], self.col_start[cb + 1]);
                    for b in 0..6 {
                        for &(rb, _) in &keys[s..e] {
                            let rb = rb as usize;
                            if rb >= cb {
                                let a0 = if rb == cb { b } else { 0 };
                                self.sym_row_idx.extend((a0..6).map(|a| 6 * rb + a));
                            }
                        }
                        self.sym_col_ptr[6 * cb + b + 1] = self.sym_row_idx.len();
                    }
                }
            }
            self.sym_values = vec![0.0; self.sym_row_idx.len()];
            self.keys = keys;
            self.symbolic = None;
            self.chol_symbolic = None;
            self.factored = false;
            self.lu_valid = false;
            self.ldlt_valid = false;
            self.ldlt_current = false;
        }
        self.blocks.clear();
        self.blocks.resize(self.keys.len(), [0.0; 36]);
        self.single_blocks.clear();
        self.single_blocks.resize(n_blocks, [0.0; 36]);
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

    /// Adds -jac of a one-particle law (a platen contact: its block also goes into the
    /// preconditioner as [`contact_block`] makes it).
    pub fn add_single(&mut self, k: usize, jac: &[[f64; 6]; 6]) {
        self.add_block(k, k, jac, 0, 0);
        let blk = &mut self.single_blocks[k];
        for a in 0..6 {
            for b in 0..6 {
                blk[6 * a + b] -= jac[a][b];
            }
        }
    }

    /// The positions (m) of the blocks' particles, for the ordering of the next symbolic
    /// factorisation (the nested dissection; without them, AMD).
    pub fn set_positions(&mut self, positions: impl Iterator<Item = [f64; 3]>) {
        self.positions.clear();
        self.positions.extend(positions);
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
        let (diag, k_t) = diagonal_scales(
            (0..self.n_blocks)
                .filter(|&k| !self.pinned[k])
                .map(|k| &self.blocks[self.index[&(k as u32, k as u32)]]),
        );
        self.translational_stiffness_n_m = k_t;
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
        self.lu_valid = false;
        if !self.values.iter().all(|v| v.is_finite()) {
            return false;
        }
        self.stats.matrix_nnz = self.values.len();
        self.factored = match self.method {
            Method::Lu => self.factor_lu(report),
            // The kept LDL^T of an earlier tangent preconditions this one while its
            // staleness has cost fewer extra iterations than a factorisation (module docs).
            Method::SymmetricPreconditioned
                if self.ldlt_valid && self.stale_iterations <= STALE_ITERATIONS =>
            {
                self.ldlt_current = false;
                true
            }
            Method::SymmetricPreconditioned => {
                self.refactor_ldlt(report, false)
                    || (self.n_blocks <= LU_FALLBACK_MAX_BLOCKS && {
                        self.stats.lu_fallbacks += 1;
                        report.lu_fallbacks_ldlt += 1;
                        self.factor_lu(report)
                    })
            }
        };
        self.factored
    }

    /// The contraction per Newton iteration below which Newton keeps the tangent of the
    /// last `factor` call for its next step, when it is not the one of the method's
    /// default (the iterative method: [`KEPT_TANGENT_RATE`]).
    pub fn kept_tangent_rate(&self) -> Option<f64> {
        (self.method == Method::SymmetricPreconditioned).then_some(KEPT_TANGENT_RATE)
    }

    /// The LDL^T of the symmetric part of the current K (in double precision when `double`,
    /// else [`SINGLE_PRECISION_FACTOR`]); false on a zero pivot.
    fn refactor_ldlt(&mut self, report: &mut QuasiStaticReport, double: bool) -> bool {
        self.fill_symmetric_part();
        self.ldlt_valid = self.factor_ldlt(report, double);
        self.ldlt_current = self.ldlt_valid;
        self.stale_iterations = 0;
        self.fresh_iterations = None;
        self.ldlt_valid
    }

    /// The preconditioner's symmetric matrix (lower triangle, regularised as K) from the
    /// values of K: S = (K + K^T) / 2, except that the part of a diagonal block from the
    /// platen contacts enters as [`contact_block`] makes it (module docs).
    fn fill_symmetric_part(&mut self) {
        // Entry (a, b) of block k of K with the regularisation (CSC layout of `factor`).
        let kv = |k: usize, a: usize, b: usize| {
            let cb = self.keys[k].1 as usize;
            let nb = self.col_start[cb + 1] - self.col_start[cb];
            self.values[36 * self.col_start[cb] + b * 6 * nb + 6 * self.rank[k] + a]
        };
        let mut pos = 0;
        for cb in 0..self.n_blocks {
            for b in 0..6 {
                for k in self.col_start[cb]..self.col_start[cb + 1] {
                    let rb = self.keys[k].0 as usize;
                    if rb < cb {
                        continue;
                    }
                    // The block (cb, rb) exists: the pattern is symmetric (`set_pattern`).
                    let kt = self.index[&(cb as u32, rb as u32)];
                    let a0 = if rb == cb { b } else { 0 };
                    // A pinned block row has no platen contact values in K (`factor`).
                    let contact = (rb == cb && !self.pinned[cb] && self.frozen_contact_limit)
                        .then(|| &self.single_blocks[cb]);
                    for a in a0..6 {
                        let mut v = 0.5 * (kv(k, a, b) + kv(kt, b, a));
                        if let Some(c) = contact {
                            v += contact_block(c, a, b) - 0.5 * (c[6 * a + b] + c[6 * b + a]);
                        }
                        self.sym_values[pos] = v;
                        pos += 1;
                    }
                }
            }
        }
        debug_assert_eq!(pos, self.sym_values.len());
    }

    /// LU of K (symbolic on the first call for a pattern).
    fn factor_lu(&mut self, report: &mut QuasiStaticReport) -> bool {
        let n = 6 * self.n_blocks;
        let sym = Pattern::new(n, &self.col_ptr, &self.row_idx);
        if self.symbolic.is_none() {
            let t0 = Instant::now();
            match LuSymbolic::try_new(sym, FORCE_SUPERNODAL) {
                Ok(s) => {
                    self.symbolic = Some(s);
                    report.symbolic_factorizations += 1;
                    self.stats.symbolic_time_s += t0.elapsed().as_secs_f64();
                }
                Err(_) => return false,
            }
        }
        let Some(symbolic) = &mut self.symbolic else {
            return false;
        };
        let t0 = Instant::now();
        self.lu_valid = symbolic.factorize(&mut self.numeric, sym, &self.values);
        report.factorizations += 1;
        report.factorization_time_s += t0.elapsed().as_secs_f64();
        self.lu_valid
    }

    /// LDL^T of S (symbolic on the first call for a pattern, ordered by [`ORDERING`]), in
    /// double precision when `double`; false on a zero pivot.
    fn factor_ldlt(&mut self, report: &mut QuasiStaticReport, double: bool) -> bool {
        let n = 6 * self.n_blocks;
        let sym = Pattern::new(n, &self.sym_col_ptr, &self.sym_row_idx);
        if self.chol_symbolic.is_none() {
            let t0 = Instant::now();
            // Nested dissection of the block graph, each block's 6 unknowns together.
            let (mut fwd, mut inv) = (Vec::new(), vec![0; n]);
            // Without the positions of every block: AMD.
            let ordering = match self.ordering {
                Ordering::NestedDissection if self.positions.len() == self.n_blocks => {
                    Ordering::NestedDissection
                }
                _ => Ordering::Amd,
            };
            if ordering == Ordering::NestedDissection {
                let rows: Vec<usize> = self.keys.iter().map(|&(r, _)| r as usize).collect();
                let cs = &self.col_start;
                let blocks = nested_dissection(&self.positions, |v| &rows[cs[v]..cs[v + 1]]);
                fwd.extend(blocks.iter().flat_map(|&b| (0..6).map(move |a| 6 * b + a)));
                for (i, &v) in fwd.iter().enumerate() {
                    inv[v] = i;
                }
            }
            let ordering = match ordering {
                Ordering::Amd => LdltOrdering::Amd,
                Ordering::NestedDissection => LdltOrdering::Custom {
                    forward: &fwd,
                    inverse: &inv,
                },
            };
            match LdltSymbolic::try_new(sym, ordering) {
                Ok(c) => {
                    self.chol_values = Vec::new();
                    self.chol_values32 = Vec::new();
                    self.stats.ldlt_factor_values = c.len_val();
                    self.chol_symbolic = Some(c);
                    report.symbolic_factorizations += 1;
                    self.stats.symbolic_time_s += t0.elapsed().as_secs_f64();
                }
                Err(_) => return false,
            }
        }
        let Some(symbolic) = &mut self.chol_symbolic else {
            return false;
        };
        self.stats.ldlt_factorizations += 1;
        let t0 = Instant::now();
        // Single precision first (SINGLE_PRECISION_FACTOR); a zero or non-finite pivot
        // there falls back to double.
        let single = SINGLE_PRECISION_FACTOR && !double && {
            self.sym_values32.clear();
            self.sym_values32
                .extend(self.sym_values.iter().map(|&v| v as f32));
            symbolic.factorize_f32(sym, &self.sym_values32, &mut self.chol_values32)
                && self.chol_values32.iter().all(|v| v.is_finite())
        };
        self.single = single;
        let ok = if single {
            self.chol_values = Vec::new();
            true
        } else {
            self.chol_values32 = Vec::new();
            symbolic.factorize_f64(sym, &self.sym_values, &mut self.chol_values)
        };
        report.factorizations += 1;
        report.factorization_time_s += t0.elapsed().as_secs_f64();
        ok
    }

    /// Solves K x = rhs by GMRES right-preconditioned with the kept LDL^T; false (rhs
    /// unchanged, `x` the best iterate or not finite) when it does not reach the tolerance
    /// in `max_iters` iterations.
    fn solve_iterative(
        &mut self,
        rhs: &mut [f64],
        report: &mut QuasiStaticReport,
        max_iters: usize,
    ) -> bool {
        let n = rhs.len();
        let Some(cs) = &mut self.chol_symbolic else {
            return false;
        };
        let single = self.single;
        let (chol_values, chol_values32) = (&self.chol_values, &self.chol_values32);
        let work32 = &mut self.work32;
        work32.resize(if single { n } else { 0 }, 0.0);
        let (col_ptr, row_idx, values) = (&self.col_ptr, &self.row_idx, &self.values);
        self.x.resize(n, 0.0);
        let check_only = self.check_only;
        let mut precond_s = 0.0;
        let result = self.gmres.solve(
            |x, out| csc_mul(col_ptr, row_idx, values, x, out),
            |v| {
                let t0 = Instant::now();
                if single {
                    // M^-1 v with the single-precision factor; GMRES stays in double and
                    // keeps z = M^-1 v as computed (module docs).
                    for (w, &x) in work32.iter_mut().zip(v.iter()) {
                        *w = x as f32;
                    }
                    cs.solve_in_place_f32(chol_values32, work32);
                    for (x, &w) in v.iter_mut().zip(work32.iter()) {
                        *x = f64::from(w);
                    }
                } else {
                    cs.solve_in_place_f64(chol_values, v);
                }
                precond_s += t0.elapsed().as_secs_f64();
            },
            rhs,
            &mut self.x,
            if check_only {
                CHECK_TOLERANCE.max(self.tolerance)
            } else {
                self.tolerance
            },
            max_iters,
        );
        self.stats.iterative_solves += 1;
        report.krylov_solves += 1;
        report.preconditioner_time_s += precond_s;
        report.krylov_iterations += result.unwrap_or(max_iters) as u32;
        match result {
            Some(iters) => {
                self.stats.iterative_iterations += iters as u32;
                // The staleness is counted on every solve: the check-only ones stop at the
                // same tolerance ([`CHECK_TOLERANCE`]), and with one Newton iteration per
                // step they are the only solves (then a kept LDL^T was never renewed).
                let fresh = *self.fresh_iterations.get_or_insert(iters);
                self.stale_iterations += iters.saturating_sub(fresh);
                rhs.copy_from_slice(&self.x);
                true
            }
            None => {
                report.krylov_failures += 1;
                report.worst_krylov_residual = report
                    .worst_krylov_residual
                    .max(self.gmres.last_relative_residual());
                false
            }
        }
    }

    /// Solves K x = rhs in place with the kept factorisation (module docs: the LU of K, or
    /// GMRES preconditioned by the kept LDL^T with its fallbacks); factorisations done here
    /// count in `report`. False (rhs unspecified) when there is no usable solution.
    pub fn solve(&mut self, rhs: &mut [f64], report: &mut QuasiStaticReport) -> bool {
        if !self.factored {
            return false;
        }
        if self.method == Method::SymmetricPreconditioned && !self.lu_valid {
            // A stale LDL^T gets the short budget (refactorising is cheaper than many
            // iterations), one of the current S the long one.
            let budget = if self.ldlt_current {
                ITERATIVE_RETRY_ITERS
            } else {
                ITERATIVE_MAX_ITERS
            };
            if self.solve_iterative(rhs, report, budget) {
                return true;
            }
            if !self.ldlt_current
                && self.refactor_ldlt(report, false)
                && self.solve_iterative(rhs, report, ITERATIVE_RETRY_ITERS)
            {
                return true;
            }
            // A single-precision factor of the current S: once more in double.
            if self.ldlt_valid && self.ldlt_current && self.single {
                report.double_ldlt_retries += 1;
                if self.refactor_ldlt(report, true)
                    && self.solve_iterative(rhs, report, ITERATIVE_RETRY_ITERS)
                {
                    return true;
                }
            }
            if self.n_blocks > LU_FALLBACK_MAX_BLOCKS {
                // No LU of this size (module docs): GMRES's best iterate, an inexact Newton
                // step that the exact residual and the line search judge; none after a
                // failed LDL^T or a non-finite value.
                let usable = self.ldlt_valid && self.gmres.last_relative_residual() < 1.0;
                if usable {
                    report.krylov_inexact_steps += 1;
                    rhs.copy_from_slice(&self.x);
                }
                return usable;
            }
            self.stats.lu_fallbacks += 1;
            if self.ldlt_valid {
                report.lu_fallbacks_krylov += 1;
            } else {
                report.lu_fallbacks_ldlt += 1;
            }
            if !self.factor_lu(report) {
                self.factored = false;
                return false;
            }
        }
        let Some(symbolic) = &mut self.symbolic else {
            return false;
        };
        symbolic.solve_in_place(&self.numeric, rhs);
        true
    }

    /// Whether the next solves only check convergence (iterative method: to
    /// [`CHECK_TOLERANCE`]; the LU's solves are exact whatever this says).
    pub fn set_check_only(&mut self, check_only: bool) {
        self.check_only = check_only;
    }

    /// The linear solver's counters (diagnostics and benchmarks; not yet in the report).
    #[cfg_attr(not(test), allow(dead_code))]
    pub fn stats(&self) -> SolverStats {
        self.stats
    }

    /// Uses `method` whatever the size (`None`: by size, module docs); takes effect at the
    /// next `set_pattern`.
    #[cfg(test)]
    pub fn set_method_override(&mut self, method: Option<Method>) {
        self.method_override = method;
    }

    /// The assembled tangent (no regularisation) for the small-system solver (module
    /// `block_lu`).
    pub fn assembled(&self) -> super::block_lu::Assembled<'_> {
        super::block_lu::Assembled {
            n_blocks: self.n_blocks,
            keys: &self.keys,
            blocks: &self.blocks,
            pinned: &self.pinned,
        }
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

/// The scales of the regularisation (module docs): the mean absolute diagonal stiffness of
/// the translational and of the rotational unknowns over the given diagonal blocks of the
/// free particles, in the order given (1 where there is none), and the mean translational
/// one (N/m; 0 where there is none). Shared by this solver and `block_lu`.
pub fn diagonal_scales<'a>(
    diagonal_blocks: impl Iterator<Item = &'a [f64; 36]>,
) -> ([f64; 2], f64) {
    let (mut sum, mut count) = ([0.0f64; 2], [0usize; 2]);
    for blk in diagonal_blocks {
        for a in 0..6 {
            sum[a / 3] += blk[7 * a].abs();
            count[a / 3] += 1;
        }
    }
    let mean = |t: usize| (count[t] > 0 && sum[t] > 0.0).then(|| sum[t] / count[t] as f64);
    (
        [mean(0).unwrap_or(1.0), mean(1).unwrap_or(1.0)],
        mean(0).unwrap_or(0.0),
    )
}

/// Entry (a, b) = (b, a) of the preconditioner's symmetric matrix for a platen contact's
/// diagonal block `c` (row-major 6x6, K = -d(residual)/d(unknowns), the contacts of both
/// platens summed): of c_ab and c_ba the one of smaller magnitude. Such a block is
/// symmetric but for one coupling: the tangential force and torque rows depend on the
/// overlap (the z column) through the Coulomb limit mu F_n of a sliding contact and the
/// Mindlin stiffness S_t of a sticking one, while the Hertz force row has nothing off its
/// diagonal (F_n depends on the overlap only). So this is the block without that coupling:
/// the contact's tangent at a frozen friction limit and tangential stiffness, symmetric
/// (module docs, [`FROZEN_CONTACT_LIMIT`]).
fn contact_block(c: &[f64; 36], a: usize, b: usize) -> f64 {
    let (ab, ba) = (c[6 * a + b], c[6 * b + a]);
    if ab.abs() <= ba.abs() {
        ab
    } else {
        ba
    }
}

/// A trial increment away from equilibrium for `n_free` free particles (translations up to
/// `trial_m`, rotations up to trial_m / 2 mm), fixed pseudo-random: it makes the
/// co-rotational terms of the tangent unsymmetric (the tests of this module and of
/// `block_lu`).
#[cfg(test)]
pub(super) fn trial_increment(n_free: usize, trial_m: f64) -> Vec<f64> {
    (0..6 * n_free)
        .map(|k| {
            let s = (1.7 * k as f64).sin();
            if k % 6 < 3 {
                trial_m * s
            } else {
                trial_m / 2e-3 * s
            }
        })
        .collect()
}

/// The residual of `w` at its committed state plus the fixed trial increment
/// ([`trial_increment`], translations up to `trial_m`) with the top platen at `u_m`, zero on
/// pinned particles, and which particles are pinned; the tangent goes into `lu` (the tests
/// of this module and of `block_lu`).
#[cfg(test)]
pub(super) fn trial_tangent(
    w: &mut super::World,
    lu: &mut BlockLu,
    u_m: f64,
    trial_m: f64,
) -> (Vec<f64>, Vec<bool>) {
    let layout = w.layout();
    let c = w.committed();
    let du = trial_increment(layout.free.len(), trial_m);
    w.set_trial(&layout, &c, &du, u_m, 1.0);
    let mut e = super::Eval::default();
    w.evaluate(&layout, &c, &du, 1.0, &mut e, Some(lu));
    let mut r = e.r.clone();
    for (k, &p) in e.pinned.iter().enumerate() {
        if p {
            r[6 * k..6 * k + 6].fill(0.0);
        }
    }
    (r, e.pinned)
}

#[cfg(test)]
mod tests {
    use super::super::World;
    use super::*;
    use crate::model::Params;
    use crate::structure::StructureKind;

    /// Assembles the tangent of `structure` at the committed state with the top platen at
    /// `u_m` and zero increment.
    fn assembled(
        structure: StructureKind,
        u_m: f64,
        trial_m: f64,
        method: Method,
    ) -> (BlockLu, Vec<f64>) {
        let params = Params::default();
        let s = structure.build(&params).unwrap();
        let mut w = World::new(&params, &s).unwrap();
        let mut lu = BlockLu::default();
        lu.set_method_override(Some(method));
        let (r, _) = trial_tangent(&mut w, &mut lu, u_m, trial_m);
        (lu, r)
    }

    /// ||a - b|| / ||a||.
    fn relative_difference(a: &[f64], b: &[f64]) -> f64 {
        let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
        (d / a.iter().map(|x| x * x).sum::<f64>()).sqrt()
    }

    /// ||K x - r|| / ||r|| with the regularised K of the last factorisation.
    fn relative_residual(lu: &BlockLu, x: &[f64], r: &[f64]) -> f64 {
        let mut kx = vec![0.0; r.len()];
        csc_mul(&lu.col_ptr, &lu.row_idx, &lu.values, x, &mut kx);
        let num: f64 = kx.iter().zip(r).map(|(a, b)| (a - b).powi(2)).sum();
        let den: f64 = r.iter().map(|b| b * b).sum();
        (num / den).sqrt()
    }

    /// ||K - K^T||_F / ||K||_F of the assembled tangent (no regularisation).
    fn asymmetry(lu: &BlockLu) -> f64 {
        let (mut num, mut den) = (0.0, 0.0);
        for (k, &(rb, cb)) in lu.keys.iter().enumerate() {
            let kt = lu.index[&(cb, rb)];
            for a in 0..6 {
                for b in 0..6 {
                    let v = lu.blocks[k][6 * a + b];
                    num += (v - lu.blocks[kt][6 * b + a]).powi(2);
                    den += v * v;
                }
            }
        }
        (num / den).sqrt()
    }

    /// The iterative method solves the very system the LU solves: on the cube's tangent
    /// with the platen 20 um down and a trial increment of up to 1 um (Hertz platen
    /// contacts, bonds deformed; ||K - K^T|| / ||K|| = 2e-2, printed), both solutions
    /// of K x = r satisfy it to 1e-9 relative and agree to 1e-7 relative. The LU's own
    /// accuracy bounds the tolerance: K carries the 1e-8 regularisation of its
    /// zero-stiffness modes, so its condition number is about 1e8 and solutions agree to
    /// about cond x eps ~ 1e-8. Catches a wrong symmetric part (transposed block, missed
    /// block below the diagonal), a wrong preconditioner application and a solve that
    /// returns the preconditioned vector instead of the solution of K x = r. The
    /// preconditioner is the single-precision LDL^T (checked): the answer is still the
    /// double-precision solution of K x = r to 1e-9, so the f32 rounding stays out of it;
    /// catches also a single-precision factor silently replaced by the double one, and an
    /// f32 application that does not write its result back (GMRES without a preconditioner
    /// does not reach 1e-12 in 40 iterations here: the LU fallback, counted).
    #[test]
    fn iterative_method_solves_the_lu_system() {
        let kind = StructureKind::CubicTetrahedral;
        let (mut lu, r) = assembled(kind.clone(), 20e-6, 1e-6, Method::Lu);
        let (mut it, r2) = assembled(kind, 20e-6, 1e-6, Method::SymmetricPreconditioned);
        // Tighter than the solver's 1e-6, to compare the solutions themselves.
        it.tolerance = 1e-12;
        assert_eq!(r, r2);
        let mut report = QuasiStaticReport::default();
        assert!(lu.factor(&mut report));
        assert!(it.factor(&mut report));
        let asym = asymmetry(&it);
        println!("cube: ||K - K^T|| / ||K|| = {asym:.2e}");
        let (mut x_lu, mut x_it) = (r.clone(), r.clone());
        assert!(lu.solve(&mut x_lu, &mut report));
        assert!(it.solve(&mut x_it, &mut report));
        let s = it.stats();
        assert_eq!(s.lu_fallbacks, 0, "{s:?}");
        assert!(it.single, "the single-precision factor preconditions");
        assert_eq!(s.iterative_solves, 1);
        assert!(s.iterative_iterations >= 1);
        let (res_lu, res_it) = (
            relative_residual(&lu, &x_lu, &r),
            relative_residual(&it, &x_it, &r),
        );
        let diff = relative_difference(&x_lu, &x_it);
        println!("residual LU {res_lu:.2e}, iterative {res_it:.2e} ({} iterations); solutions differ by {diff:.2e}", s.iterative_iterations);
        assert!(res_lu < 1e-9 && res_it < 1e-9);
        assert!(diff < 1e-7);
    }

    /// The platen contacts enter the preconditioner without the coupling of their
    /// tangential loads to the overlap (`contact_block`). One free particle (SPEC radius
    /// 2 mm) between the platens pressed 20 um together, at a trial increment that centres
    /// it (overlap 10 um at each platen) and moves its contact points by up to 1.2 um
    /// across them: both contacts stick (the Coulomb limit is reached at a tangential
    /// displacement mu F_n / S_t = mu E* delta / (6 G*) = 0.3 x 1.20e9 x 10 um /
    /// (6 x 2.47e8) = 2.4 um). The tangent K is the sum of the two contact blocks; K - P = C
    /// has entries only in the z column (the tangential force and torque rows' dependence
    /// on the overlap through S_t), none in row z, and P couples z to nothing. So
    /// (P^-1 C)^2 = (e_z . P^-1 c) P^-1 C = 0: the minimal polynomial of P^-1 K = I + P^-1 C
    /// is (lambda - 1)^2 and GMRES solves K x = r in 2 iterations (to 1e-10, with the
    /// LDL^T in double precision). With the symmetric part S = P + (C + C^T) / 2 instead,
    /// S^-1 K = I + S^-1 (C - C^T) / 2 has a rank-2 part away from the identity: 3
    /// iterations. Catches the coupling kept in the preconditioner (halved, as in S, or
    /// whole in both triangles: the larger of the two entries taken) and a contact block
    /// left out of the preconditioner.
    #[test]
    fn frozen_contact_limit_preconditions_a_contact_block_exactly_in_two_iterations() {
        use crate::structure::Structure;
        use nalgebra::Vector3;
        let params = Params::default();
        let s = Structure {
            name: "one particle between the platens".into(),
            centres_m: vec![Vector3::zeros()],
            radii_m: vec![2.0e-3],
            bonds: Some(Vec::new()),
            default_contact_radius_m: 2.15e-3,
        };
        let mut iterations = [0; 2];
        for (k, frozen) in [true, false].into_iter().enumerate() {
            let mut w = World::new(&params, &s).unwrap();
            w.take_warnings();
            let layout = w.layout();
            let c = w.committed();
            // dx (m), theta (rad): top contact point moved by (1.0, -0.6) um, bottom by
            // (0.2, -0.2) um.
            let du = [0.6e-6, -0.4e-6, -9e-6, 0.1e-3, 0.2e-3, 0.1e-3];
            w.set_trial(&layout, &c, &du, 20e-6, 1.0);
            let mut e = super::super::Eval::default();
            let mut it = BlockLu::default();
            it.set_method_override(Some(Method::SymmetricPreconditioned));
            it.frozen_contact_limit = frozen;
            w.evaluate(&layout, &c, &du, 1.0, &mut e, Some(&mut it));
            assert!(!e.pinned[0]);
            let asym = asymmetry(&it);
            assert!(asym > 1e-3, "{asym:.2e}");
            it.tolerance = 1e-10;
            let mut report = QuasiStaticReport::default();
            assert!(it.factor(&mut report));
            assert!(it.refactor_ldlt(&mut report, true) && !it.single);
            let mut x = e.r.clone();
            assert!(it.solve(&mut x, &mut report));
            iterations[k] = it.stats().iterative_iterations;
            let res = relative_residual(&it, &x, &e.r);
            println!("frozen {frozen}: ||K - K^T|| / ||K|| = {asym:.2e}, {} GMRES iterations, residual {res:.1e}", iterations[k]);
            assert!(res <= 1e-10, "{res:.1e}");
        }
        assert_eq!(iterations, [2, 3]);
    }

    /// A kept LDL^T preconditions a later tangent: `factor` with the cube's tangent at
    /// 30 um installs it without a new factorisation (the LDL^T of the 20 um tangent is
    /// kept: `report.factorizations` stays at 1), and `solve` then solves the 30 um system
    /// itself, K_30 x = r_30, to the iterative tolerance set (1e-10), and agrees with the
    /// LU solution of that system to 1e-7 (the 1e-8 regularisation's condition number, as
    /// above). Catches a solve against the stale K (its residual with K_30 would be of the
    /// order of the tangent's change, ~1e-1), a refactorisation at every `factor` (the
    /// count) and a preconditioner taken for the operator.
    #[test]
    fn stale_preconditioner_solves_the_current_tangent() {
        let kind = StructureKind::CubicTetrahedral;
        let method = Method::SymmetricPreconditioned;
        let (mut it, _) = assembled(kind.clone(), 20e-6, 1e-6, method);
        let (later, r) = assembled(kind.clone(), 30e-6, 1e-6, method);
        let (mut lu, r_lu) = assembled(kind, 30e-6, 1e-6, Method::Lu);
        assert_eq!(r, r_lu);
        it.tolerance = 1e-10;
        let mut report = QuasiStaticReport::default();
        assert!(it.factor(&mut report));
        assert_eq!(report.factorizations, 1);
        assert_eq!(it.keys, later.keys, "same block pattern at 20 and 30 um");
        it.blocks.clone_from(&later.blocks);
        it.pinned.clone_from(&later.pinned);
        assert!(it.factor(&mut report));
        assert_eq!(report.factorizations, 1, "the LDL^T is kept");
        assert!(lu.factor(&mut report));
        let (mut x_it, mut x_lu) = (r.clone(), r.clone());
        assert!(it.solve(&mut x_it, &mut report));
        assert!(lu.solve(&mut x_lu, &mut report));
        assert_eq!(it.stats().lu_fallbacks, 0);
        // With the LU instance's K_30 (same pattern and regularisation), not `it`'s own.
        let res = relative_residual(&lu, &x_it, &r);
        let diff = relative_difference(&x_lu, &x_it);
        println!(
            "stale preconditioner: {} GMRES iterations, residual {res:.2e}, differs from the LU solution by {diff:.2e}",
            it.stats().iterative_iterations
        );
        assert!(res < 1e-10, "{res:.2e}");
        assert!(diff < 1e-7, "{diff:.2e}");
    }

    /// A solve that only checks convergence stops at CHECK_TOLERANCE: with the LDL^T of the
    /// cube's 20 um tangent kept and the 30 um one installed (as in the test above), the
    /// full solve to 1e-12 and the check-only one solve K_30 x = r_30 to relative residuals
    /// <= 1e-12 and <= 1e-2 = CHECK_TOLERANCE respectively, the check-only one with fewer
    /// GMRES iterations and a residual above 1e-10 (it stopped early; printed), and a
    /// full solve after it is full again. Catches the flag ignored (a check-only residual
    /// below 1e-10) and a check tolerance not met.
    #[test]
    fn check_only_solve_stops_at_the_check_tolerance() {
        let kind = StructureKind::CubicTetrahedral;
        let method = Method::SymmetricPreconditioned;
        let (mut it, _) = assembled(kind.clone(), 20e-6, 1e-6, method);
        let (later, r) = assembled(kind.clone(), 30e-6, 1e-6, method);
        it.tolerance = 1e-12;
        let mut report = QuasiStaticReport::default();
        assert!(it.factor(&mut report));
        it.blocks.clone_from(&later.blocks);
        it.pinned.clone_from(&later.pinned);
        assert!(it.factor(&mut report));
        let mut res = [0.0; 3];
        let mut iters = [0; 3];
        for (k, check) in [false, true, false].into_iter().enumerate() {
            it.set_check_only(check);
            let before = it.stats().iterative_iterations;
            let mut x = r.clone();
            assert!(it.solve(&mut x, &mut report));
            iters[k] = it.stats().iterative_iterations - before;
            res[k] = relative_residual(&it, &x, &r);
        }
        println!("full / check-only / full: {iters:?} GMRES iterations, residuals {res:?}");
        assert_eq!(it.stats().lu_fallbacks, 0);
        assert!(res[0] <= 1e-12 && res[2] <= 1e-12, "{res:?}");
        assert!(res[1] <= 1e-2 && res[1] > 1e-10, "{res:?}");
        assert!(iters[1] < iters[0], "{iters:?}");
    }

    /// Survey of the two methods on diamond blocks (`QL_CELLS`, default 5 and 7 cells per
    /// edge; 11 gives 11,404 particles): nnz of K, its asymmetry, symbolic and numeric
    /// factorisation times, fill of the LDL^T, solve times and iterations. Prints, asserts
    /// only that both solve K x = r. `QL_METHODS=lu,it` chooses the methods.
    #[test]
    #[ignore = "survey: minutes on the largest block; run with --ignored --nocapture"]
    fn large_block_survey() {
        let cells: Vec<usize> = std::env::var("QL_CELLS")
            .unwrap_or_else(|_| "5,7".into())
            .split(',')
            .map(|c| c.trim().parse().unwrap())
            .collect();
        let methods = std::env::var("QL_METHODS").unwrap_or_else(|_| "lu,it".into());
        // Trial increment amplitude (m): 0 gives the symmetric tangent of the committed
        // state, larger values unsymmetric ones.
        let amp: f64 = std::env::var("QL_AMP")
            .map(|a| a.parse().unwrap())
            .unwrap_or(0.0);
        for n in cells {
            for m in methods.split(',') {
                let method = match m {
                    "lu" => Method::Lu,
                    _ => Method::SymmetricPreconditioned,
                };
                let t0 = Instant::now();
                let (mut lu, r) = assembled(StructureKind::DiamondBlock(n), 2e-6, amp, method);
                let t_asm = t0.elapsed().as_secs_f64();
                let mut report = QuasiStaticReport::default();
                let t0 = Instant::now();
                assert!(lu.factor(&mut report));
                let t_first = t0.elapsed().as_secs_f64();
                let t_numeric = report.factorization_time_s / report.factorizations as f64;
                let mut x = r.clone();
                let t0 = Instant::now();
                assert!(lu.solve(&mut x, &mut report));
                let t_solve = t0.elapsed().as_secs_f64();
                let s = lu.stats();
                println!(
                    "cells {n} ({} free particles, {} unknowns) {method:?} {:?}: nnz(K) {}, asymmetry {:.2e}, assembly {t_asm:.2} s, symbolic {:.2} s, first factorisation {t_first:.2} s, of which numeric {t_numeric:.2} s, LDL^T values {}, solve {t_solve:.3} s ({} GMRES iterations, {} LU fallbacks), residual {:.1e}",
                    lu.n_blocks,
                    6 * lu.n_blocks,
                    lu.ordering,
                    s.matrix_nnz,
                    asymmetry(&lu),
                    s.symbolic_time_s,
                    s.ldlt_factor_values,
                    s.iterative_iterations,
                    s.lu_fallbacks,
                    relative_residual(&lu, &x, &r)
                );
                assert!(relative_residual(&lu, &x, &r) < 2.0 * lu.tolerance.max(1e-9));
            }
        }
    }
}
