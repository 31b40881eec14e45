//! Forward-mode dual numbers with `N` derivative components, and the few vector and
//! quaternion operations the linearised force laws need, generic over [`Re`] so that the
//! same code runs on `f64` (to check it against the model's laws) and on [`Dual`] (to
//! differentiate them).
//!
//! Every operation is `#[inline(always)]`: called out of line, the bond Jacobian
//! (`linearize::bond_jacobian`, 12 components) cost 17.3 k instructions per bond, inlined
//! 12.0 k (callgrind, the cube and spherical_random alike), with the same operations and
//! so the same bits. (Compiling it also for AVX2, as the solves are, is not done: the
//! code generated uses a VEX `movq` that valgrind 3.19 cannot decode, so the profiles
//! of the ramp would end in SIGILL.)

#![allow(clippy::needless_range_loop)] // index loops over parallel arrays read clearer

use std::ops::{Add, Div, Mul, Neg, Sub};

/// A real scalar: `f64` or a [`Dual`].
pub trait Re:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// A constant.
    fn c(v: f64) -> Self;
    /// The value (the real part).
    fn v(&self) -> f64;
    /// Square root.
    fn sqrt(self) -> Self;
    /// Four-quadrant arc tangent of `self / x`.
    fn atan2(self, x: Self) -> Self;
    /// `self * k` for a constant `k`.
    fn sc(self, k: f64) -> Self;
}

impl Re for f64 {
    #[inline(always)]
    fn c(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn v(&self) -> f64 {
        *self
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        f64::atan2(self, x)
    }
    #[inline(always)]
    fn sc(self, k: f64) -> Self {
        self * k
    }
}

/// A dual number v + sum_k d_k eps_k (eps_k eps_l = 0): the value and its `N` partial
/// derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dual<const N: usize> {
    /// Value.
    pub v: f64,
    /// Partial derivatives.
    pub d: [f64; N],
}

impl<const N: usize> Dual<N> {
    /// The independent variable number `k` at value `v`.
    #[inline(always)]
    pub fn var(v: f64, k: usize) -> Self {
        let mut d = [0.0; N];
        d[k] = 1.0;
        Self { v, d }
    }

    /// v + (derivative part of `self`) scaled: chain rule helper, f(self) with f' = `slope`.
    #[inline(always)]
    fn chain(self, v: f64, slope: f64) -> Self {
        let mut d = self.d;
        for x in &mut d {
            *x *= slope;
        }
        Self { v, d }
    }
}

impl<const N: usize> Add for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn add(mut self, o: Self) -> Self {
        self.v += o.v;
        for k in 0..N {
            self.d[k] += o.d[k];
        }
        self
    }
}

impl<const N: usize> Sub for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn sub(mut self, o: Self) -> Self {
        self.v -= o.v;
        for k in 0..N {
            self.d[k] -= o.d[k];
        }
        self
    }
}

impl<const N: usize> Mul for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        let mut d = [0.0; N];
        for k in 0..N {
            d[k] = self.d[k] * o.v + self.v * o.d[k];
        }
        Self { v: self.v * o.v, d }
    }
}

impl<const N: usize> Div for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let inv = 1.0 / o.v;
        let q = self.v * inv;
        let mut d = [0.0; N];
        for k in 0..N {
            d[k] = (self.d[k] - q * o.d[k]) * inv;
        }
        Self { v: q, d }
    }
}

impl<const N: usize> Neg for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.chain(-self.v, -1.0)
    }
}

impl<const N: usize> Re for Dual<N> {
    #[inline(always)]
    fn c(v: f64) -> Self {
        Self { v, d: [0.0; N] }
    }
    #[inline(always)]
    fn v(&self) -> f64 {
        self.v
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let s = self.v.sqrt();
        self.chain(s, 0.5 / s)
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        // d atan2(y, x) = (x dy - y dx) / (x^2 + y^2).
        let (y, xv) = (self.v, x.v);
        let r2 = y * y + xv * xv;
        let mut d = [0.0; N];
        for k in 0..N {
            d[k] = (xv * self.d[k] - y * x.d[k]) / r2;
        }
        Self { v: y.atan2(xv), d }
    }
    #[inline(always)]
    fn sc(self, k: f64) -> Self {
        self.chain(self.v * k, k)
    }
}

/// A 3-vector of [`Re`].
pub type V3<T> = [T; 3];

/// Constant vector.
#[inline(always)]
pub fn vc<T: Re>(v: &nalgebra::Vector3<f64>) -> V3<T> {
    [T::c(v.x), T::c(v.y), T::c(v.z)]
}

/// a + b.
#[inline(always)]
pub fn add<T: Re>(a: V3<T>, b: V3<T>) -> V3<T> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// a - b.
#[inline(always)]
pub fn sub<T: Re>(a: V3<T>, b: V3<T>) -> V3<T> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// a s.
#[inline(always)]
pub fn mul<T: Re>(a: V3<T>, s: T) -> V3<T> {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// a k for a constant k.
#[inline(always)]
pub fn scl<T: Re>(a: V3<T>, k: f64) -> V3<T> {
    [a[0].sc(k), a[1].sc(k), a[2].sc(k)]
}

/// a . b.
#[inline(always)]
pub fn dot<T: Re>(a: V3<T>, b: V3<T>) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// a x b.
#[inline(always)]
pub fn cross<T: Re>(a: V3<T>, b: V3<T>) -> V3<T> {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// |a| (not at a = 0 for a dual).
#[inline(always)]
pub fn norm<T: Re>(a: V3<T>) -> T {
    dot(a, a).sqrt()
}

/// A quaternion (w, x, y, z) of [`Re`].
#[derive(Debug, Clone, Copy)]
pub struct Q<T> {
    /// Scalar part.
    pub w: T,
    /// Vector part.
    pub v: V3<T>,
}

impl<T: Re> Q<T> {
    /// Constant quaternion.
    #[inline(always)]
    pub fn c(q: &nalgebra::UnitQuaternion<f64>) -> Self {
        let q = q.quaternion();
        Self {
            w: T::c(q.w),
            v: [T::c(q.i), T::c(q.j), T::c(q.k)],
        }
    }

    /// Hamilton product self * o.
    #[inline(always)]
    pub fn mul(&self, o: &Self) -> Self {
        Self {
            w: self.w * o.w - dot(self.v, o.v),
            v: add(add(mul(o.v, self.w), mul(self.v, o.w)), cross(self.v, o.v)),
        }
    }

    /// Conjugate (the inverse of a unit quaternion).
    #[inline(always)]
    pub fn conj(&self) -> Self {
        Self {
            w: self.w,
            v: [-self.v[0], -self.v[1], -self.v[2]],
        }
    }

    /// Negation (the same rotation).
    #[inline(always)]
    pub fn neg(&self) -> Self {
        Self {
            w: -self.w,
            v: [-self.v[0], -self.v[1], -self.v[2]],
        }
    }

    /// Normalised (one division, as `bond::normalized`).
    #[inline(always)]
    pub fn normalized(&self) -> Self {
        let n = (self.w * self.w + dot(self.v, self.v)).sqrt();
        let inv = T::c(1.0) / n;
        Self {
            w: self.w * inv,
            v: mul(self.v, inv),
        }
    }

    /// Rotates a vector: q v q^-1 (unit q), as v + 2 w (u x v) + 2 u x (u x v).
    #[inline(always)]
    pub fn rotate(&self, a: V3<T>) -> V3<T> {
        let t = scl(cross(self.v, a), 2.0);
        add(add(a, mul(t, self.w)), cross(self.v, t))
    }
}
