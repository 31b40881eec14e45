//! Right-preconditioned GMRES without restarts (Saad, "Iterative Methods for Sparse Linear
//! Systems", 2nd ed., algorithm 9.5 with the preconditioned vectors kept as in FGMRES,
//! algorithm 9.6): the Krylov solver of the iterative method in `sparse`. faer 0.24 offers
//! BiCGStab, CG and LSMR but no GMRES; BiCGStab applies the preconditioner twice per
//! iteration, GMRES once, and GMRES minimises the residual over the whole Krylov space, so
//! on the nearly symmetric tangent preconditioned by the LDL^T of its symmetric part it
//! needs fewer preconditioner applications (the cost that dominates: one application reads
//! the whole factor twice).
//!
//! Tried and dropped (2026-12-15, `diamond_block_11`, `tests/quasi_static_large.rs`):
//! recycling the preconditioned Krylov vectors of the latest solves (up to 24 kept, their
//! images under the current K orthonormalised, GCRO-style augmentation of the Krylov
//! space) raised the GMRES iterations per solve from 8-13 to up to 36; used only for the
//! initial guess (the least-squares solution over their span), it cut the initial residual
//! to 0.37-0.96 of ||r|| (about half an iteration) for 24 extra products with K and the
//! Gram-Schmidt, ~0.3 s per solve. The slow directions of successive Newton right-hand
//! sides are not shared enough for that.

/// Work vectors, kept between solves (no allocation per solve once grown).
#[derive(Default)]
pub struct Gmres {
    /// Orthonormal Krylov basis v_0 .. v_m (each of length n).
    v: Vec<Vec<f64>>,
    /// Preconditioned basis z_j = M^-1 v_j (the solution is x = sum y_j z_j).
    z: Vec<Vec<f64>>,
    /// Hessenberg matrix, column j holds h_{0..=j+1, j} (rotated in place).
    h: Vec<Vec<f64>>,
    /// Givens rotations (cos, sin) and the rotated right-hand side beta e_1.
    rot: Vec<(f64, f64)>,
    g: Vec<f64>,
    /// ||b - A x|| / ||b|| of the minimiser over the Krylov space at the end of the last
    /// solve (also when it stopped short of the tolerance; infinite after a non-finite
    /// value).
    last_relative_residual: f64,
}

impl Gmres {
    /// Solves A x = b from x = 0 to ||b - A x|| <= `rel_tol` ||b|| in at most `max_iters`
    /// iterations (each one `apply_a` and one `precond`, which solves M y = v in place);
    /// returns the iterations, or `None` when the tolerance was not reached (x then the
    /// minimiser over the Krylov space of `max_iters` iterations, its relative residual
    /// [`Self::last_relative_residual`]) or a value was not finite (x unspecified).
    pub fn solve(
        &mut self,
        mut apply_a: impl FnMut(&[f64], &mut [f64]),
        mut precond: impl FnMut(&mut [f64]),
        b: &[f64],
        x: &mut [f64],
        rel_tol: f64,
        max_iters: usize,
    ) -> Option<usize> {
        let n = b.len();
        x.fill(0.0);
        let beta = norm(b);
        self.last_relative_residual = if beta.is_finite() { 0.0 } else { f64::INFINITY };
        if beta == 0.0 {
            return Some(0);
        }
        if !beta.is_finite() {
            return None;
        }
        self.grow(n, max_iters);
        self.rot.clear();
        self.g.clear();
        self.g.push(beta);
        for (v, &bi) in self.v[0].iter_mut().zip(b) {
            *v = bi / beta;
        }
        let target = rel_tol * beta;
        for j in 0..max_iters {
            // z_j = M^-1 v_j, w = A z_j (written into v_{j+1}).
            self.z[j].copy_from_slice(&self.v[j]);
            precond(&mut self.z[j]);
            let (head, tail) = self.v.split_at_mut(j + 1);
            let w = &mut tail[0];
            apply_a(&self.z[j], w);
            // Modified Gram-Schmidt.
            let h = &mut self.h[j];
            h.clear();
            for vi in head.iter() {
                let hij = dot(w, vi);
                for (wk, vk) in w.iter_mut().zip(vi) {
                    *wk -= hij * vk;
                }
                h.push(hij);
            }
            let hn = norm(w);
            h.push(hn);
            if hn > 0.0 {
                for wk in w.iter_mut() {
                    *wk /= hn;
                }
            }
            // Apply the previous rotations to the new column, then annihilate h_{j+1,j}.
            for (i, &(c, s)) in self.rot.iter().enumerate() {
                let (a, b) = (h[i], h[i + 1]);
                h[i] = c * a + s * b;
                h[i + 1] = -s * a + c * b;
            }
            let (a, b) = (h[j], h[j + 1]);
            let r = a.hypot(b);
            if !(r.is_finite() && r > 0.0) {
                self.last_relative_residual = f64::INFINITY;
                return None;
            }
            let (c, s) = (a / r, b / r);
            h[j] = r;
            h[j + 1] = 0.0;
            self.rot.push((c, s));
            let gj = self.g[j];
            self.g[j] = c * gj;
            self.g.push(-s * gj);
            // |g_{j+1}| is the residual norm of the minimiser over the Krylov space.
            self.last_relative_residual = self.g[j + 1].abs() / beta;
            if self.g[j + 1].abs() <= target || hn == 0.0 {
                self.finish(j + 1, x);
                return Some(j + 1);
            }
        }
        // Out of iterations: x is the minimiser over the Krylov space all the same (its
        // relative residual `last_relative_residual`), for a caller that can use it.
        self.finish(max_iters, x);
        None
    }

    /// x = sum_{i < m} y_i z_i with R y = g (R the rotated Hessenberg, upper triangular).
    fn finish(&mut self, m: usize, x: &mut [f64]) {
        let mut y = self.g[..m].to_vec();
        for i in (0..m).rev() {
            for k in i + 1..m {
                y[i] -= self.h[k][i] * y[k];
            }
            y[i] /= self.h[i][i];
        }
        for (yi, zi) in y.iter().zip(&self.z) {
            for (xk, zk) in x.iter_mut().zip(zi) {
                *xk += yi * zk;
            }
        }
    }

    /// ||b - A x|| / ||b|| reached by the last solve (diagnostics: how far a solve that
    /// returned `None` stopped from its tolerance).
    pub fn last_relative_residual(&self) -> f64 {
        self.last_relative_residual
    }

    fn grow(&mut self, n: usize, max_iters: usize) {
        for buf in [&mut self.v, &mut self.z] {
            if buf.first().is_some_and(|v| v.len() != n) {
                buf.clear();
            }
        }
        self.v.resize_with(max_iters + 1, || vec![0.0; n]);
        self.z.resize_with(max_iters, || vec![0.0; n]);
        self.h.resize_with(max_iters, Vec::new);
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A = tridiag(-1, 4, -1.5) (unsymmetric, diagonally dominant) of size 50, b = A x*
    /// with x*_k = sin(k): GMRES without preconditioner and with the Jacobi one (M = 4 I)
    /// recovers x* to 1e-10 relative with rel_tol 1e-12 (the residual bound times
    /// cond(A) <= (4 + 2.5) / (4 - 2.5) ~ 4.3). Catches a wrong rotation, a wrong back
    /// substitution and a solution assembled from the unpreconditioned basis (with M = 4 I
    /// that would be 4x too large).
    #[test]
    fn solves_an_unsymmetric_tridiagonal_system() {
        let n = 50;
        let apply = |x: &[f64], out: &mut [f64]| {
            for i in 0..n {
                out[i] = 4.0 * x[i];
                if i > 0 {
                    out[i] -= x[i - 1];
                }
                if i + 1 < n {
                    out[i] -= 1.5 * x[i + 1];
                }
            }
        };
        let xs: Vec<f64> = (0..n).map(|k| (k as f64).sin()).collect();
        let mut b = vec![0.0; n];
        apply(&xs, &mut b);
        let mut g = Gmres::default();
        for jacobi in [false, true] {
            let mut x = vec![0.0; n];
            let it = g
                .solve(
                    apply,
                    |v: &mut [f64]| {
                        if jacobi {
                            v.iter_mut().for_each(|a| *a /= 4.0)
                        }
                    },
                    &b,
                    &mut x,
                    1e-12,
                    n,
                )
                .expect("converges within n iterations");
            let err = x
                .iter()
                .zip(&xs)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt()
                / norm(&xs);
            assert!(
                err < 1e-10,
                "jacobi {jacobi}: {it} iterations, error {err:.2e}"
            );
        }
    }

    /// Too few iterations for the tolerance: `None`, not a silent inaccurate answer.
    #[test]
    fn reports_failure_to_reach_the_tolerance() {
        let n = 50;
        let apply = |x: &[f64], out: &mut [f64]| {
            for i in 0..n {
                out[i] = 2.0 * x[i] - if i > 0 { x[i - 1] } else { 0.0 };
                if i + 1 < n {
                    out[i] -= x[i + 1];
                }
            }
        };
        let b = vec![1.0; n];
        let mut x = vec![0.0; n];
        assert_eq!(
            Gmres::default().solve(apply, |_: &mut [f64]| {}, &b, &mut x, 1e-12, 3),
            None
        );
    }
}
