//! faer's sparse LU and LDL^T, behind concrete types: square matrices in compressed sparse
//! columns with `usize` indices, values in f64 (LU and LDL^T) or f32 (LDL^T). The linear
//! algebra of the quasi-static solver of `agglomerate_fmu` (its module
//! `model::quasi_static::sparse`, and the fill counts of the tests of
//! `model::quasi_static::ordering`); no physics and no choice of method here, those are the
//! caller's.
//!
//! Why a crate of its own: faer's factorisations are generic over the index and value
//! types, so they are monomorphised and optimised in the crate that names the concrete
//! types. Called directly from `agglomerate_fmu` they were compiled twice per profile, in
//! its library and in its unit-test binary, and were 171 k of the library's 604 k lines of
//! LLVM IR (`cargo llvm-lines --release --lib`). The functions here are not generic, so
//! faer's code is compiled once, in this crate, and the FMU's library, its unit tests, the
//! integration tests and the tools all link that one copy (docs/testing.md, "What the suite
//! costs in CI").
//!
//! Each function makes the faer calls that the solver made before this crate existed, with
//! the same arguments (sequential, `Par::Seq`; faer's default parameters unless named), so
//! the results are bit for bit the same. A malformed pattern or a factor of the wrong
//! length is a bug of the caller and panics (faer's checks); a failed factorisation is a
//! value (`Err`, `false`).

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::perm::PermRef;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LdltRef, SymbolicCholesky,
    SymmetricOrdering,
};
use faer::sparse::linalg::lu::{
    factorize_symbolic_lu, LuRef, LuSymbolicParams, NumericLu, SymbolicLu,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

/// Why a symbolic factorisation failed (faer's error: an index overflow, or out of memory).
pub use faer::sparse::FaerError;

/// The checked pattern of a square n x n matrix in compressed sparse columns: the rows of
/// column j are `row_idx[col_ptr[j]..col_ptr[j + 1]]`, sorted and without duplicates.
#[derive(Clone, Copy, Debug)]
pub struct Pattern<'a>(SymbolicSparseColMatRef<'a, usize>);

impl<'a> Pattern<'a> {
    /// The pattern of an `n` x `n` matrix (faer's `new_checked`: panics if `col_ptr` has
    /// not n + 1 non-decreasing entries or a column's rows are not sorted, unique and < n).
    pub fn new(n: usize, col_ptr: &'a [usize], row_idx: &'a [usize]) -> Self {
        Self(SymbolicSparseColMatRef::new_checked(
            n, n, col_ptr, None, row_idx,
        ))
    }

    /// Rows (and columns) of the matrix.
    pub fn n(&self) -> usize {
        self.0.nrows()
    }
}

/// The numeric factors of a sparse LU (reused across factorisations: faer resizes them).
pub struct LuNumeric(NumericLu<usize, f64>);

impl Default for LuNumeric {
    fn default() -> Self {
        Self(NumericLu::new())
    }
}

/// faer's symbolic sparse LU of a pattern (COLAMD column ordering), with the work buffers
/// of its numeric factorisations and of solves with one right-hand side.
pub struct LuSymbolic {
    symbolic: SymbolicLu<usize>,
    factor_scratch: MemBuffer,
    solve_scratch: MemBuffer,
}

impl LuSymbolic {
    /// The symbolic LU of `pattern`. `force_supernodal`: faer's supernodal LU whatever the
    /// pattern (`SupernodalThreshold::FORCE_SUPERNODAL`); otherwise faer chooses between
    /// simplicial and supernodal by its flop ratio (its default).
    pub fn try_new(pattern: Pattern<'_>, force_supernodal: bool) -> Result<Self, FaerError> {
        let mut params = LuSymbolicParams::default();
        if force_supernodal {
            params.supernodal_flop_ratio_threshold = SupernodalThreshold::FORCE_SUPERNODAL;
        }
        let symbolic = factorize_symbolic_lu(pattern.0, params)?;
        let factor_scratch = MemBuffer::new(
            symbolic.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()),
        );
        let solve_scratch = MemBuffer::new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        Ok(Self {
            symbolic,
            factor_scratch,
            solve_scratch,
        })
    }

    /// The numeric LU with partial pivoting of the matrix of `pattern` (the pattern of
    /// `try_new`) with the stored values `values`, into `numeric`. False when faer reports
    /// a failure (a zero pivot).
    pub fn factorize(
        &mut self,
        numeric: &mut LuNumeric,
        pattern: Pattern<'_>,
        values: &[f64],
    ) -> bool {
        self.symbolic
            .factorize_numeric_lu(
                &mut numeric.0,
                SparseColMatRef::new(pattern.0, values),
                Par::Seq,
                MemStack::new(&mut self.factor_scratch),
                Default::default(),
            )
            .is_ok()
    }

    /// Solves A x = rhs in place with `numeric`, the factors that `factorize` with this
    /// symbolic LU computed successfully.
    pub fn solve_in_place(&mut self, numeric: &LuNumeric, rhs: &mut [f64]) {
        let n = rhs.len();
        LuRef::new_unchecked(&self.symbolic, &numeric.0).solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(rhs, n, 1),
            Par::Seq,
            MemStack::new(&mut self.solve_scratch),
        );
    }
}

/// The fill-reducing ordering of a symbolic LDL^T.
#[derive(Clone, Copy, Debug)]
pub enum LdltOrdering<'a> {
    /// faer's approximate minimum degree.
    Amd,
    /// A permutation: `forward[i]` is the unknown eliminated i-th, `inverse` its inverse
    /// (panics in `LdltSymbolic::try_new` if they are not inverse permutations of 0..n).
    Custom {
        /// Position -> unknown.
        forward: &'a [usize],
        /// Unknown -> position.
        inverse: &'a [usize],
    },
}

/// faer's symbolic sparse LDL^T (Cholesky structure) of the lower triangle of a symmetric
/// pattern, with the work buffer of numeric factorisations and solves with one right-hand
/// side in f64 or f32.
pub struct LdltSymbolic {
    symbolic: SymbolicCholesky<usize>,
    scratch: MemBuffer,
}

impl LdltSymbolic {
    /// The symbolic LDL^T of `lower`, the pattern of a lower triangle with its diagonal,
    /// under `ordering`.
    pub fn try_new(lower: Pattern<'_>, ordering: LdltOrdering<'_>) -> Result<Self, FaerError> {
        let ordering = match ordering {
            LdltOrdering::Amd => SymmetricOrdering::Amd,
            LdltOrdering::Custom { forward, inverse } => {
                SymmetricOrdering::Custom(PermRef::new_checked(forward, inverse, lower.n()))
            }
        };
        let symbolic = factorize_symbolic_cholesky(
            lower.0,
            Side::Lower,
            ordering,
            CholeskySymbolicParams::default(),
        )?;
        let scratch = MemBuffer::new(StackReq::any_of(&[
            symbolic.factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
            symbolic.factorize_numeric_ldlt_scratch::<f32>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f32>(1, Par::Seq),
        ]));
        Ok(Self { symbolic, scratch })
    }

    /// Stored values of the factor (the length of `factorize_*`'s output).
    pub fn len_val(&self) -> usize {
        self.symbolic.len_val()
    }

    /// The numeric LDL^T (no regularisation) in double precision of the lower triangle
    /// `values` of `lower` (the pattern of `try_new`) into `factor` (resized to
    /// `len_val`). False when faer reports a zero pivot.
    pub fn factorize_f64(
        &mut self,
        lower: Pattern<'_>,
        values: &[f64],
        factor: &mut Vec<f64>,
    ) -> bool {
        self.factorize(lower, values, factor)
    }

    /// As `factorize_f64`, in single precision.
    pub fn factorize_f32(
        &mut self,
        lower: Pattern<'_>,
        values: &[f32],
        factor: &mut Vec<f32>,
    ) -> bool {
        self.factorize(lower, values, factor)
    }

    /// Solves S x = rhs in place with `factor`, a double-precision factor of this symbolic
    /// LDL^T (`factorize_f64`; panics if its length is not `len_val`).
    pub fn solve_in_place_f64(&mut self, factor: &[f64], rhs: &mut [f64]) {
        self.solve_in_place(factor, rhs);
    }

    /// As `solve_in_place_f64`, with a single-precision factor (`factorize_f32`).
    pub fn solve_in_place_f32(&mut self, factor: &[f32], rhs: &mut [f32]) {
        self.solve_in_place(factor, rhs);
    }

    // The two precisions' bodies; instantiated only here, by the functions above.
    fn factorize<T: faer::traits::ComplexField>(
        &mut self,
        lower: Pattern<'_>,
        values: &[T],
        factor: &mut Vec<T>,
    ) -> bool {
        factor.resize(self.symbolic.len_val(), T::zero_impl());
        self.symbolic
            .factorize_numeric_ldlt(
                factor,
                SparseColMatRef::new(lower.0, values),
                Side::Lower,
                LdltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut self.scratch),
                Default::default(),
            )
            .is_ok()
    }

    fn solve_in_place<T: faer::traits::ComplexField>(&mut self, factor: &[T], rhs: &mut [T]) {
        let n = rhs.len();
        LdltRef::new(&self.symbolic, factor).solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(rhs, n, 1),
            Par::Seq,
            MemStack::new(&mut self.scratch),
        );
    }
}
