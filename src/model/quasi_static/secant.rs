//! Multi-secant correction of the kept factorisation (modified Newton with memory).
//!
//! The kept LU is of a tangent M assembled some increments ago; the true tangent K has
//! drifted from it since (the Hertz stiffness of each contact grows with its overlap), and
//! the plain modified-Newton step M^-1 r then contracts the residual only by the relative
//! error of M (measured on the cube: 1e-3 right after a factorisation, growing to about 0.4
//! some 40 communication steps later). Every accepted Newton iteration gives a secant pair
//! of the true tangent: the change of the unknowns s = du_new - du_old and the fall of the
//! residual y = r_old - r_new, with K s = y to first order. With the last pairs as the
//! columns of S and Y, the inverse
//!
//!   H = M^-1 + (S - M^-1 Y) (Y^T W^2 Y)^-1 Y^T W^2
//!
//! satisfies H Y = S (it is exact on the span of the pairs) and equals M^-1 on the
//! complement (the multi-secant "type II" update of Broyden's method, as in Anderson
//! acceleration; Fang and Saad, Numer. Linear Algebra Appl. 16 (2009) 197-221). Applying it
//! needs one solve with M, not one per pair:
//!
//!   H r = M^-1 (r - Y g) + S g,   g = argmin_g || W (r - Y g) ||,
//!
//! with W the weights of the residual norm (1 on forces, 1 / particle radius on torques, so
//! that torques count in newtons as in the convergence criterion). The least-squares problem
//! is solved by the normal equations (the Gram matrix of the weighted y, kept up to date
//! as pairs come and go, so that a step costs O(m n), not O(m^2 n)), by a Cholesky
//! factorisation that takes the pairs latest first and leaves out a pair whose y is nearly
//! dependent on the later ones.
//!
//! Not part of the convergence criterion: the solver still takes the correction it applies
//! and tests the residual and the correction's energy exactly as without the memory.

/// Secant pairs kept (the latest ones).
pub const MEMORY: usize = 8;
/// A pair whose weighted y has a part orthogonal to the later ones below this fraction of
/// its norm is left out of the least-squares problem (it adds no direction, only
/// round-off; the Cholesky pivot is that part squared).
const DEPENDENCE: f64 = 1e-6;

/// The secant memory and its work buffers.
#[derive(Default)]
pub struct Secant {
    /// Slots of pairs: s (unknowns) and W y (weighted residual change).
    s: Vec<Vec<f64>>,
    yw: Vec<Vec<f64>>,
    /// Age stamp per slot (larger = later), `None` when empty.
    stamp: Vec<Option<u64>>,
    next_stamp: u64,
    /// Gram matrix G[a][b] = (W y_a) . (W y_b) of the slots, MEMORY x MEMORY row-major.
    gram: Vec<f64>,
    /// Slots in the order of the last projection (latest first) and their coefficients g
    /// (0 for a pair left out).
    order: Vec<usize>,
    g: Vec<f64>,
    /// Work: Cholesky factor (row-major, m x m) and W r.
    chol: Vec<f64>,
    rw: Vec<f64>,
    slots: Vec<(u64, usize)>,
    kept: Vec<bool>,
}

/// Dot product of equally long slices with four partial sums (partial sum k takes the
/// entries k, k + 4, ...; the order is fixed, so results are reproducible). Compiled also
/// for AVX2 (no FMA: the same operations, the same bits), chosen at run time.
#[multiversion::multiversion(targets("x86_64+avx2+avx"))]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "dot of slices of different lengths");
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        let (x, y): (&[f64; 4], &[f64; 4]) = (x.try_into().unwrap(), y.try_into().unwrap());
        acc = [
            acc[0] + x[0] * y[0],
            acc[1] + x[1] * y[1],
            acc[2] + x[2] * y[2],
            acc[3] + x[3] * y[3],
        ];
    }
    let mut sum = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ra.iter().zip(rb) {
        sum += x * y;
    }
    sum
}

/// o_i -= (g y_i) iw_i for every i (the same operations in every build: vectorised, no
/// FMA, so the same bits). Compiled also for AVX2, chosen at run time.
#[multiversion::multiversion(targets("x86_64+avx2+avx"))]
fn sub_scaled(o: &mut [f64], g: f64, y: &[f64], iw: &[f64]) {
    assert!(
        y.len() == o.len() && iw.len() == o.len(),
        "slices of different lengths"
    );
    for i in 0..o.len() {
        o[i] -= g * y[i] * iw[i];
    }
}

/// a_i += g b_i for every i (as [`sub_scaled`]).
#[multiversion::multiversion(targets("x86_64+avx2+avx"))]
fn add_scaled(a: &mut [f64], g: f64, b: &[f64]) {
    assert_eq!(a.len(), b.len(), "slices of different lengths");
    for i in 0..a.len() {
        a[i] += g * b[i];
    }
}

impl Secant {
    /// Forgets every pair (after a new factorisation, a cut or a new layout).
    pub fn clear(&mut self) {
        self.stamp.iter_mut().for_each(|s| *s = None);
        self.g.clear();
        self.order.clear();
    }

    /// Number of pairs kept.
    pub fn len(&self) -> usize {
        self.stamp.iter().filter(|s| s.is_some()).count()
    }

    /// Adds the pair (s, y) of an accepted iteration: s = du_new - du_old, y = r_old -
    /// r_new, `w` the weights of the residual norm per unknown; the oldest pair goes when
    /// the memory is full. A pair with a zero s or y is ignored.
    pub fn push(&mut self, s: &[f64], r_old: &[f64], r_new: &[f64], w: &[f64]) {
        if self.stamp.len() != MEMORY {
            self.s = vec![Vec::new(); MEMORY];
            self.yw = vec![Vec::new(); MEMORY];
            self.stamp = vec![None; MEMORY];
            self.gram = vec![0.0; MEMORY * MEMORY];
        }
        if s.iter().all(|v| *v == 0.0) || r_old == r_new {
            return;
        }
        // An empty slot, else the oldest.
        let slot = (0..MEMORY)
            .min_by_key(|&k| self.stamp[k].map_or((0, 0), |t| (1, t)))
            .unwrap_or(0);
        self.s[slot].clear();
        self.s[slot].extend_from_slice(s);
        let yw = &mut self.yw[slot];
        yw.clear();
        yw.extend(
            r_old
                .iter()
                .zip(r_new)
                .zip(w)
                .map(|((a, b), w)| (a - b) * w),
        );
        self.stamp[slot] = Some(self.next_stamp);
        self.next_stamp += 1;
        for k in 0..MEMORY {
            if self.stamp[k].is_some() {
                let v = dot(&self.yw[slot], &self.yw[k]);
                self.gram[slot * MEMORY + k] = v;
                self.gram[k * MEMORY + slot] = v;
            }
        }
    }

    /// Writes r - Y g into `rhs` (to be solved with M), g the weighted least-squares
    /// coefficients of `r` on the kept y; `w` the weights per unknown and `inv_w` their
    /// inverses.
    pub fn project(&mut self, r: &[f64], w: &[f64], inv_w: &[f64], rhs: &mut [f64]) {
        rhs.copy_from_slice(r);
        self.order.clear();
        self.g.clear();
        let mut slots = std::mem::take(&mut self.slots);
        slots.clear();
        slots.extend((0..self.stamp.len()).filter_map(|k| self.stamp[k].map(|t| (t, k))));
        slots.sort_unstable_by(|a, b| b.cmp(a));
        self.order.extend(slots.iter().map(|&(_, k)| k));
        self.slots = slots;
        if self.order.is_empty() {
            return;
        }
        let m = self.order.len();
        self.rw.clear();
        self.rw.extend(r.iter().zip(w).map(|(a, b)| a * b));
        // b = Y^T W^2 r.
        let mut b = std::mem::take(&mut self.g);
        b.clear();
        b.extend(self.order.iter().map(|&k| dot(&self.yw[k], &self.rw)));
        // Cholesky of G (latest first), leaving out dependent pairs (zero row and column,
        // unit pivot, b = 0).
        self.chol.clear();
        self.chol.resize(m * m, 0.0);
        let mut kept = std::mem::take(&mut self.kept);
        kept.clear();
        kept.resize(m, true);
        for i in 0..m {
            for j in 0..=i {
                let mut v = self.gram[self.order[i] * MEMORY + self.order[j]];
                for k in 0..j {
                    v -= self.chol[i * m + k] * self.chol[j * m + k];
                }
                if i == j {
                    let diag = self.gram[self.order[i] * MEMORY + self.order[i]];
                    if v > DEPENDENCE * DEPENDENCE * diag && diag > 0.0 {
                        self.chol[i * m + i] = v.sqrt();
                    } else {
                        kept[i] = false;
                        for k in 0..i {
                            self.chol[i * m + k] = 0.0;
                        }
                        self.chol[i * m + i] = 1.0;
                        b[i] = 0.0;
                    }
                } else if kept[i] && kept[j] {
                    self.chol[i * m + j] = v / self.chol[j * m + j];
                } else {
                    self.chol[i * m + j] = 0.0;
                }
            }
        }
        // G g = b: forward, then backward substitution.
        let mut g = b;
        for i in 0..m {
            let mut v = g[i];
            for k in 0..i {
                v -= self.chol[i * m + k] * g[k];
            }
            g[i] = v / self.chol[i * m + i];
        }
        for i in (0..m).rev() {
            let mut v = g[i];
            for k in i + 1..m {
                v -= self.chol[k * m + i] * g[k];
            }
            g[i] = if kept[i] {
                v / self.chol[i * m + i]
            } else {
                0.0
            };
        }
        // rhs = r - Y g = W^-1 (W r - (W Y) g).
        for (i, &k) in self.order.iter().enumerate() {
            if g[i] != 0.0 {
                sub_scaled(rhs, g[i], &self.yw[k], inv_w);
            }
        }
        self.g = g;
        self.kept = kept;
    }

    /// Adds S g of the last [`Self::project`] to `step` (the solve of its `rhs` with M).
    pub fn correct(&self, step: &mut [f64]) {
        for (&g, &k) in self.g.iter().zip(&self.order) {
            if g != 0.0 {
                add_scaled(step, g, &self.s[k]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On a linear problem K x = b with a wrong M (here the identity), the corrected inverse
    /// reproduces K^-1 on the span of the pairs: after n independent pairs of a 3 x 3
    /// system it is K^-1 exactly (to round-off), so one corrected step solves the system.
    /// A plain M^-1 step would leave the residual of (I - K) x, not 1e-12 of it.
    #[test]
    fn full_memory_inverts_a_linear_map() {
        let k = [[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]];
        let mul = |x: &[f64]| -> Vec<f64> {
            (0..3)
                .map(|i| (0..3).map(|j| k[i][j] * x[j]).sum())
                .collect()
        };
        let mut sec = Secant::default();
        let w = [1.0, 1.0, 1.0];
        for s in [[1.0, 0.0, 0.2], [0.0, 1.0, -0.3], [0.1, 0.2, 1.0]] {
            // y = r_old - r_new = K s (r = b - K x).
            let zero = [0.0; 3];
            sec.push(&s, &mul(&s), &zero, &[1.0; 3]);
        }
        let b = [1.0, -2.0, 0.5];
        let mut rhs = [0.0; 3];
        sec.project(&b, &w, &w, &mut rhs);
        // M = identity: the solve with M is rhs itself.
        let mut step = rhs;
        sec.correct(&mut step);
        let kx = mul(&step);
        for i in 0..3 {
            assert!((kx[i] - b[i]).abs() < 1e-12, "{i}: {} vs {}", kx[i], b[i]);
        }
    }

    /// A dependent pair (a multiple of a kept one) is left out, not kept as a near-singular
    /// column of the least-squares problem.
    #[test]
    fn dependent_pairs_are_dropped() {
        let mut sec = Secant::default();
        let zero = [0.0; 2];
        sec.push(&[1.0, 0.0], &[2.0, 0.0], &zero, &[1.0; 2]);
        sec.push(&[2.0, 0.0], &[4.0, 0.0], &zero, &[1.0; 2]);
        let mut rhs = [0.0; 2];
        sec.project(&[1.0, 1.0], &[1.0, 1.0], &[1.0, 1.0], &mut rhs);
        // The later pair is used, the earlier (dependent) one left out.
        assert_eq!(sec.g.iter().filter(|g| **g != 0.0).count(), 1);
        // The y direction (1, 0) is projected out, (0, 1) is left for M.
        assert!(rhs[0].abs() < 1e-15 && (rhs[1] - 1.0).abs() < 1e-15);
    }
}
