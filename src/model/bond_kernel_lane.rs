//! Lane types for the bond kernel: the force law of [`super::bond`] is written once, generic
//! over a [`Lane`] of `f64` values, and runs with `f64` itself (one bond: the public scalar
//! functions) and with [`F64x`] (4 or 8 bonds side by side, or 1 for the kernel's exact
//! recompute of a bond: the kernel of
//! [`super::bond_kernel`]).
//!
//! Owns: the lane arithmetic. [`F64x`] is a plain array whose operations, with
//! `#[inline(always)]`, do one scalar operation per lane, written out lane by lane for 1, 4
//! and 8 lanes (`each_lane!`; a loop for other widths): inlined into a function compiled
//! for AVX2 or AVX-512, LLVM's SLP vectoriser turns each into one vector instruction per
//! register (the kernel checks this in its docs); in a baseline x86-64 build they become
//! SSE2 pairs. Every lane performs the
//! same IEEE operations in the same order as the scalar code (no fused multiply-add: Rust never
//! contracts `a * b + c`, and nothing here calls `mul_add`), so all lane widths and instruction
//! sets give the same bits.

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

/// A lane of `f64` values with IEEE arithmetic per lane, comparisons to masks and selects.
pub trait Lane:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// One flag per lane.
    type Mask: Copy
        + BitAnd<Output = Self::Mask>
        + BitOr<Output = Self::Mask>
        + Not<Output = Self::Mask>;
    /// Number of lanes.
    const LANES: usize;
    /// Every lane `v`.
    fn splat(v: f64) -> Self;
    /// Square root per lane (correctly rounded, as `f64::sqrt`).
    fn sqrt(self) -> Self;
    /// Absolute value per lane.
    fn abs(self) -> Self;
    /// `self < rhs` per lane (false where either is NaN).
    fn lt(self, rhs: Self) -> Self::Mask;
    /// `self > rhs` per lane (false where either is NaN).
    fn gt(self, rhs: Self) -> Self::Mask;
    /// `self == rhs` per lane (false where either is NaN; -0.0 equals +0.0).
    fn equal(self, rhs: Self) -> Self::Mask;
    /// Per lane: `a` where `m` is set, else `b`.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    /// True when any lane of `m` is set.
    fn any(m: Self::Mask) -> bool;
    /// Lane `k` of `m`.
    fn mask_lane(m: Self::Mask, k: usize) -> bool;
    /// Lane `k`.
    fn lane(self, k: usize) -> f64;
    /// Sets lane `k` to `v`.
    fn set_lane(&mut self, k: usize, v: f64);
}

impl Lane for f64 {
    type Mask = bool;
    const LANES: usize = 1;
    #[inline(always)]
    fn splat(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn lt(self, rhs: Self) -> bool {
        self < rhs
    }
    #[inline(always)]
    fn gt(self, rhs: Self) -> bool {
        self > rhs
    }
    #[inline(always)]
    fn equal(self, rhs: Self) -> bool {
        self == rhs
    }
    #[inline(always)]
    fn select(m: bool, a: Self, b: Self) -> Self {
        if m {
            a
        } else {
            b
        }
    }
    #[inline(always)]
    fn any(m: bool) -> bool {
        m
    }
    #[inline(always)]
    fn mask_lane(m: bool, _k: usize) -> bool {
        m
    }
    #[inline(always)]
    fn lane(self, _k: usize) -> f64 {
        self
    }
    #[inline(always)]
    fn set_lane(&mut self, _k: usize, v: f64) {
        *self = v;
    }
}

/// `N` lanes of `f64`, one bond per lane.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C, align(64))]
pub struct F64x<const N: usize>(pub [f64; N]);

/// A mask of `N` lanes: all bits set (true) or clear (false) per lane, as the vector compare
/// instructions produce it, so that selects become blends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(C, align(64))]
pub struct MaskX<const N: usize>(pub [u64; N]);

/// Runs `$body` once per lane index `$k` of an `$n`-lane value. For the widths the kernels
/// use (1, 4 and 8 lanes) the lanes are written out one after the other (straight-line code:
/// `$n` is a constant in every monomorphised copy, so the other arms fold away before any
/// loop pass runs); any other width loops. The lane operations are inlined thousands of
/// times into each compiled copy of the bond kernel, and as loops LLVM's loop passes (loop
/// rotation above all) took about 60 % of the optimisation time of this crate
/// (`-Z llvm-time-trace`, docs/testing.md); unrolled here, LLVM vectorises the same
/// straight-line lanes it got from unrolling the loops itself.
macro_rules! each_lane {
    ($n:expr, |$k:ident| $body:block) => {
        match $n {
            1 => {
                each_lane!(@ $k, $body, 0)
            }
            4 => {
                each_lane!(@ $k, $body, 0, 1, 2, 3)
            }
            8 => {
                each_lane!(@ $k, $body, 0, 1, 2, 3, 4, 5, 6, 7)
            }
            _ => {
                for $k in 0..$n {
                    $body
                }
            }
        }
    };
    (@ $k:ident, $body:block, $($i:literal),+) => {{
        $({
            let $k: usize = $i;
            $body
        })+
    }};
}

macro_rules! lanewise {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const N: usize> $tr for F64x<N> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, rhs: Self) -> Self {
                let mut out = [0.0; N];
                each_lane!(N, |k| {
                    out[k] = self.0[k] $op rhs.0[k];
                });
                F64x(out)
            }
        }
    };
}
lanewise!(Add, add, +);
lanewise!(Sub, sub, -);
lanewise!(Mul, mul, *);
lanewise!(Div, div, /);

impl<const N: usize> Neg for F64x<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        let mut out = [0.0; N];
        each_lane!(N, |k| {
            out[k] = -self.0[k];
        });
        F64x(out)
    }
}

macro_rules! maskwise {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const N: usize> $tr for MaskX<N> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, rhs: Self) -> Self {
                let mut out = [0; N];
                each_lane!(N, |k| {
                    out[k] = self.0[k] $op rhs.0[k];
                });
                MaskX(out)
            }
        }
    };
}
maskwise!(BitAnd, bitand, &);
maskwise!(BitOr, bitor, |);

impl<const N: usize> Not for MaskX<N> {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        let mut out = [0; N];
        each_lane!(N, |k| {
            out[k] = !self.0[k];
        });
        MaskX(out)
    }
}

impl<const N: usize> Lane for F64x<N> {
    type Mask = MaskX<N>;
    const LANES: usize = N;
    #[inline(always)]
    fn splat(v: f64) -> Self {
        let mut out = [0.0; N];
        each_lane!(N, |k| {
            out[k] = v;
        });
        F64x(out)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let mut out = [0.0; N];
        each_lane!(N, |k| {
            out[k] = self.0[k].sqrt();
        });
        F64x(out)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        let mut out = [0.0; N];
        each_lane!(N, |k| {
            out[k] = self.0[k].abs();
        });
        F64x(out)
    }
    #[inline(always)]
    fn lt(self, rhs: Self) -> MaskX<N> {
        let mut out = [0; N];
        each_lane!(N, |k| {
            out[k] = if self.0[k] < rhs.0[k] { u64::MAX } else { 0 };
        });
        MaskX(out)
    }
    #[inline(always)]
    fn gt(self, rhs: Self) -> MaskX<N> {
        rhs.lt(self)
    }
    #[inline(always)]
    fn equal(self, rhs: Self) -> MaskX<N> {
        let mut out = [0; N];
        each_lane!(N, |k| {
            out[k] = if self.0[k] == rhs.0[k] { u64::MAX } else { 0 };
        });
        MaskX(out)
    }
    #[inline(always)]
    fn select(m: MaskX<N>, a: Self, b: Self) -> Self {
        let mut out = [0.0; N];
        each_lane!(N, |k| {
            // Bitwise blend: the same bits as `if m { a } else { b }` for a full/empty mask.
            out[k] = f64::from_bits((a.0[k].to_bits() & m.0[k]) | (b.0[k].to_bits() & !m.0[k]));
        });
        F64x(out)
    }
    #[inline(always)]
    fn any(m: MaskX<N>) -> bool {
        let mut acc = 0;
        each_lane!(N, |k| {
            acc |= m.0[k];
        });
        acc != 0
    }
    #[inline(always)]
    fn mask_lane(m: MaskX<N>, k: usize) -> bool {
        m.0[k] != 0
    }
    #[inline(always)]
    fn lane(self, k: usize) -> f64 {
        self.0[k]
    }
    #[inline(always)]
    fn set_lane(&mut self, k: usize, v: f64) {
        self.0[k] = v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The operands of [`check_lanes`]: NaN, signed zero, subnormal-range and large values.
    const A: [f64; 8] = [1.5, -0.0, 3.0e-300, f64::NAN, 7.0, -2.5, 1e10, 0.1];
    const B: [f64; 8] = [0.3, 2.0, -1.0, 1.0, 7.0, 4.0, -1e-10, 0.2];

    /// Each lane of an `N`-lane value built from the first `N` of [`A`] and [`B`] does what
    /// `f64` does, bit for bit, including the select (a blend that picked the wrong operand
    /// or mixed bits would differ), the masks and `any`. Each lane's operands differ from its
    /// neighbours', so a written-out lane that read or wrote another lane's index fails.
    fn check_lanes<const N: usize>() {
        let mut a = F64x::<N>::splat(0.0);
        let mut b = F64x::<N>::splat(0.0);
        for k in 0..N {
            a.set_lane(k, A[k]);
            b.set_lane(k, B[k]);
        }
        let m = a.lt(b);
        let sel = F64x::select(m, a, b);
        let s = F64x::<N>::splat(-4.25);
        for k in 0..N {
            let (x, y) = (A[k], B[k]);
            let at = format!("{N} lanes, lane {k}");
            assert_eq!((a + b).0[k].to_bits(), (x + y).to_bits(), "{at}");
            assert_eq!((a - b).0[k].to_bits(), (x - y).to_bits(), "{at}");
            assert_eq!((a * b).0[k].to_bits(), (x * y).to_bits(), "{at}");
            assert_eq!((a / b).0[k].to_bits(), (x / y).to_bits(), "{at}");
            assert_eq!((-a).0[k].to_bits(), (-x).to_bits(), "{at}");
            assert_eq!(a.abs().0[k].to_bits(), x.abs().to_bits(), "{at}");
            assert_eq!(b.abs().sqrt().0[k].to_bits(), y.abs().sqrt().to_bits());
            assert_eq!(s.lane(k).to_bits(), (-4.25f64).to_bits(), "{at}");
            assert_eq!(F64x::mask_lane(m, k), x < y, "{at}");
            assert_eq!(F64x::mask_lane(a.gt(b), k), x > y, "{at}");
            assert_eq!(F64x::mask_lane(a.equal(b), k), x == y, "{at}");
            assert_eq!(F64x::mask_lane(!m, k), x >= y || x.is_nan(), "{at}");
            assert_eq!(F64x::mask_lane(m & a.gt(s), k), x < y && x > -4.25);
            assert_eq!(
                F64x::mask_lane(a.equal(b) | a.gt(s), k),
                x == y || x > -4.25
            );
            let want = if x < y { x } else { y };
            assert_eq!(sel.0[k].to_bits(), want.to_bits(), "{at}");
            // `any` sees a mask set in lane k alone.
            let mut only = F64x::<N>::splat(0.0);
            only.set_lane(k, 1.0);
            assert!(F64x::any(only.gt(F64x::splat(0.0))), "{at}");
        }
        assert!(!F64x::any(F64x::<N>::splat(1.0).lt(F64x::splat(1.0))));
    }

    /// Every width the kernels use (1, 4 and 8 lanes, written out lane by lane in
    /// `each_lane!`) and one that loops (2 lanes).
    #[test]
    fn lanes_match_scalar_bits() {
        check_lanes::<1>();
        check_lanes::<2>();
        check_lanes::<4>();
        check_lanes::<8>();
        // -0.0 equals +0.0, NaN equals nothing (as `==` on f64).
        let z = F64x([-0.0, 0.0, f64::NAN, 1.0]).equal(F64x([0.0, -0.0, f64::NAN, 1.0]));
        assert_eq!(z.0.map(|m| m != 0), [true, true, false, true]);
    }
}
