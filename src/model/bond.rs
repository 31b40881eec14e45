//! The Timoshenko Beam Bond Model (TBBM), SPEC.md section 2.
//!
//! Owns: the beam section and its 12x12 element stiffness, the co-rotational (total)
//! force law between two particle centres, bond stresses, failure and bond strain. Bonds are
//! stored as flat arrays indexed by bond. Does not integrate particles.
//!
//! Formulation (total, co-rotational): each particle carries the bond's reference frame
//! attached to it at bonding. The co-rotated frame is the mean of the two attached frames,
//! turned by the smallest rotation that makes its x axis the current chord. Local
//! deformations are the axial stretch (L_now - L) and the rotation vectors of the two
//! attached frames relative to the co-rotated frame; local end forces come from the
//! Timoshenko element stiffness with zero chord-relative transverse displacements, and the
//! transverse end forces are taken from moment equilibrium at the current length, so every
//! bond force system balances exactly. A rigid motion of the pair leaves every local quantity
//! unchanged (objectivity, SPEC.md check 6.4).

use nalgebra::{Matrix3, SMatrix, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::bond_kernel_lane::Lane;

/// The 12x12 local element stiffness matrix (DOFs u, v, w, theta_x, theta_y, theta_z at end
/// i, then at end j).
pub type ElementMatrix = SMatrix<f64, 12, 12>;

/// A circular Timoshenko beam section and its material.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BeamSection {
    /// Undeformed length L, centre to centre (m).
    pub length_m: f64,
    /// Bond radius r_b (m).
    pub radius_m: f64,
    /// Young's modulus E_b (Pa).
    pub youngs_modulus_pa: f64,
    /// Shear modulus G_b (Pa).
    pub shear_modulus_pa: f64,
    /// Timoshenko shear coefficient kappa (1).
    pub shear_coefficient: f64,
}

impl BeamSection {
    /// Cross-section area A = pi r_b^2 (m^2).
    pub fn area_m2(&self) -> f64 {
        std::f64::consts::PI * self.radius_m.powi(2)
    }

    /// Second moment of area I = pi r_b^4 / 4 (m^4).
    pub fn inertia_m4(&self) -> f64 {
        0.25 * std::f64::consts::PI * self.radius_m.powi(4)
    }

    /// Polar moment J = 2 I (m^4).
    pub fn polar_m4(&self) -> f64 {
        2.0 * self.inertia_m4()
    }

    /// Shear parameter Phi = 12 E I / (kappa G A L^2) (1), SPEC.md section 2.
    pub fn shear_parameter(&self) -> f64 {
        12.0 * self.youngs_modulus_pa * self.inertia_m4()
            / (self.shear_coefficient
                * self.shear_modulus_pa
                * self.area_m2()
                * self.length_m.powi(2))
    }

    /// The stiffness coefficients used by the force law.
    pub fn coefficients(&self) -> BeamCoefficients {
        let l = self.length_m;
        let ei = self.youngs_modulus_pa * self.inertia_m4();
        let phi = self.shear_parameter();
        BeamCoefficients {
            axial_n_m: self.youngs_modulus_pa * self.area_m2() / l,
            torsion_n_m_rad: self.shear_modulus_pa * self.polar_m4() / l,
            // Timoshenko bending block with zero transverse displacements (Przemieniecki):
            // M_i = EI/((1+Phi)L) [(4+Phi) theta_i + (2-Phi) theta_j].
            bending_diag_n_m_rad: ei * (4.0 + phi) / ((1.0 + phi) * l),
            bending_off_n_m_rad: ei * (2.0 - phi) / ((1.0 + phi) * l),
        }
    }

    /// The standard two-node 3D Timoshenko beam element stiffness (Przemieniecki), local frame.
    pub fn element_matrix(&self) -> ElementMatrix {
        let l = self.length_m;
        let e = self.youngs_modulus_pa;
        let g = self.shear_modulus_pa;
        let a = self.area_m2();
        let i = self.inertia_m4();
        let j = self.polar_m4();
        let phi = self.shear_parameter();
        let mut k = ElementMatrix::zeros();
        let ea = e * a / l;
        let gj = g * j / l;
        // Axial: u_i (0), u_j (6).
        k[(0, 0)] = ea;
        k[(6, 6)] = ea;
        k[(0, 6)] = -ea;
        k[(6, 0)] = -ea;
        // Torsion: theta_x_i (3), theta_x_j (9).
        k[(3, 3)] = gj;
        k[(9, 9)] = gj;
        k[(3, 9)] = -gj;
        k[(9, 3)] = -gj;
        let c = e * i / ((1.0 + phi) * l.powi(3));
        // Bending 4x4 block; `s` = +1 for the x-y plane, -1 for the x-z plane.
        let block = |s: f64| -> [[f64; 4]; 4] {
            [
                [12.0, s * 6.0 * l, -12.0, s * 6.0 * l],
                [
                    s * 6.0 * l,
                    (4.0 + phi) * l * l,
                    -s * 6.0 * l,
                    (2.0 - phi) * l * l,
                ],
                [-12.0, -s * 6.0 * l, 12.0, -s * 6.0 * l],
                [
                    s * 6.0 * l,
                    (2.0 - phi) * l * l,
                    -s * 6.0 * l,
                    (4.0 + phi) * l * l,
                ],
            ]
        };
        // x-y plane: v_i (1), theta_z_i (5), v_j (7), theta_z_j (11).
        let xy = [1, 5, 7, 11];
        // x-z plane: w_i (2), theta_y_i (4), w_j (8), theta_y_j (10).
        let xz = [2, 4, 8, 10];
        for (dofs, s) in [(xy, 1.0), (xz, -1.0)] {
            let b = block(s);
            for r in 0..4 {
                for col in 0..4 {
                    k[(dofs[r], dofs[col])] = c * b[r][col];
                }
            }
        }
        k
    }
}

/// Stiffness coefficients of one bond derived from its [`BeamSection`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BeamCoefficients {
    /// Axial stiffness E A / L (N/m).
    pub axial_n_m: f64,
    /// Torsional stiffness G J / L (N m/rad).
    pub torsion_n_m_rad: f64,
    /// Bending (4 + Phi) E I / ((1 + Phi) L) (N m/rad).
    pub bending_diag_n_m_rad: f64,
    /// Bending (2 - Phi) E I / ((1 + Phi) L) (N m/rad).
    pub bending_off_n_m_rad: f64,
}

/// Local end loads of one bond: element nodal forces in the co-rotated frame (x along the
/// chord from i to j). `axial_n` is positive in tension.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LocalLoads {
    /// Axial force F_x (N), positive in tension.
    pub axial_n: f64,
    /// Transverse (shear) force (F_y, F_z) at end j (N); end i carries the opposite.
    pub shear_n: [f64; 2],
    /// Torsional moment M_x at end j (N m); end i carries the opposite.
    pub torsion_n_m: f64,
    /// Bending moments (M_y, M_z) at end i (N m).
    pub bending_i_n_m: [f64; 2],
    /// Bending moments (M_y, M_z) at end j (N m).
    pub bending_j_n_m: [f64; 2],
}

/// Bond stresses of SPEC.md section 2.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct BondStresses {
    /// sigma_Cmax (Pa): -min over both ends of F_x/A - r_b |M_b|/I.
    pub compressive_pa: f64,
    /// sigma_Tmax (Pa): max over both ends of F_x/A + r_b |M_b|/I.
    pub tensile_pa: f64,
    /// tau_max (Pa): |M_x| r_b/(2 I) + 4 |F_s|/(3 A).
    pub shear_pa: f64,
}

impl LocalLoads {
    /// TBBM bond stresses (SPEC.md section 2) for a bond of radius `radius_m`.
    pub fn stresses(&self, radius_m: f64) -> BondStresses {
        let a = std::f64::consts::PI * radius_m * radius_m;
        let i = 0.25 * std::f64::consts::PI * radius_m.powi(4);
        let axial = self.axial_n / a;
        let norm2 = |v: [f64; 2]| (v[0] * v[0] + v[1] * v[1]).sqrt();
        let mb_i = norm2(self.bending_i_n_m);
        let mb_j = norm2(self.bending_j_n_m);
        let c_i = axial - radius_m * mb_i / i;
        let c_j = axial - radius_m * mb_j / i;
        let t_i = axial + radius_m * mb_i / i;
        let t_j = axial + radius_m * mb_j / i;
        let shear = norm2(self.shear_n);
        BondStresses {
            compressive_pa: -c_i.min(c_j),
            tensile_pa: t_i.max(t_j),
            shear_pa: self.torsion_n_m.abs() * radius_m / (2.0 * i) + 4.0 * shear / (3.0 * a),
        }
    }
}

impl BondStresses {
    /// Quadratic mean sqrt((sigma_Cmax^2 + sigma_Tmax^2 + tau_max^2) / 3) (Pa): the bond
    /// stress of the published study's Figure 18 (bond stress maps). The signed values are
    /// squared, so a sigma_Tmax that is negative (a bond in pure compression) still counts.
    pub fn quadratic_mean_pa(&self) -> f64 {
        ((self.compressive_pa * self.compressive_pa
            + self.tensile_pa * self.tensile_pa
            + self.shear_pa * self.shear_pa)
            / 3.0)
            .sqrt()
    }
}

/// The global loads a bond applies to its two particles (restoring the undeformed beam).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BondAction {
    /// Force on particle j (N); particle i takes the opposite.
    pub force_on_j_n: Vector3<f64>,
    /// Moment on particle i (N m).
    pub moment_on_i_n_m: Vector3<f64>,
    /// Moment on particle j (N m).
    pub moment_on_j_n_m: Vector3<f64>,
}

/// Kinematic state of a bond: the local deformations in the co-rotated frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BondDeformation {
    /// Rotation from the co-rotated local frame to the world.
    pub frame: Matrix3<f64>,
    /// Current centre distance L_now (m).
    pub current_length_m: f64,
    /// L_now - L (m).
    pub stretch_m: f64,
    /// Rotation vector of end i's attached frame relative to the co-rotated frame (local, rad).
    pub theta_i: Vector3<f64>,
    /// Same for end j (local, rad).
    pub theta_j: Vector3<f64>,
}

/// A quaternion (w, i, j, k) of lanes: one rotation per bond of the lane.
#[derive(Debug, Clone, Copy)]
pub(crate) struct QuatL<T> {
    pub w: T,
    pub i: T,
    pub j: T,
    pub k: T,
}

/// A 3-vector of lanes.
#[derive(Debug, Clone, Copy)]
pub(crate) struct V3<T> {
    pub x: T,
    pub y: T,
    pub z: T,
}

impl QuatL<f64> {
    fn of(q: &UnitQuaternion<f64>) -> Self {
        let q = q.quaternion();
        QuatL {
            w: q.w,
            i: q.i,
            j: q.j,
            k: q.k,
        }
    }
}

impl V3<f64> {
    fn of(v: &Vector3<f64>) -> Self {
        V3 {
            x: v.x,
            y: v.y,
            z: v.z,
        }
    }

    fn vector(&self) -> Vector3<f64> {
        Vector3::new(self.x, self.y, self.z)
    }
}

impl<T: Lane> QuatL<T> {
    #[inline(always)]
    fn conj(self) -> Self {
        QuatL {
            w: self.w,
            i: -self.i,
            j: -self.j,
            k: -self.k,
        }
    }

    /// The sign-flipped quaternion (the same rotation) where `m` is set.
    #[inline(always)]
    fn negate_where(self, m: T::Mask) -> Self {
        QuatL {
            w: T::select(m, -self.w, self.w),
            i: T::select(m, -self.i, self.i),
            j: T::select(m, -self.j, self.j),
            k: T::select(m, -self.k, self.k),
        }
    }
}

/// Hamilton product a b, in the operation order of nalgebra's `Quaternion * Quaternion`.
#[inline(always)]
fn qmul<T: Lane>(a: &QuatL<T>, b: &QuatL<T>) -> QuatL<T> {
    QuatL {
        w: a.w * b.w - a.i * b.i - a.j * b.j - a.k * b.k,
        i: a.w * b.i + a.i * b.w + a.j * b.k - a.k * b.j,
        j: a.w * b.j - a.i * b.k + a.j * b.w + a.k * b.i,
        k: a.w * b.k + a.i * b.j - a.j * b.i + a.k * b.w,
    }
}

/// [`qmul`] for a right factor with b.i = 0 (the chord alignment): the terms with b.i left
/// out (they are +-0 and change no non-zero sum).
#[inline(always)]
fn qmul_b0<T: Lane>(a: &QuatL<T>, b: &QuatL<T>) -> QuatL<T> {
    QuatL {
        w: a.w * b.w - a.j * b.j - a.k * b.k,
        i: a.i * b.w + a.j * b.k - a.k * b.j,
        j: a.w * b.j - a.i * b.k + a.j * b.w,
        k: a.w * b.k + a.i * b.j + a.k * b.w,
    }
}

/// [`qmul`] for a left factor with a.i = 0 (the inverse chord alignment).
#[inline(always)]
fn qmul_a0<T: Lane>(a: &QuatL<T>, b: &QuatL<T>) -> QuatL<T> {
    QuatL {
        w: a.w * b.w - a.j * b.j - a.k * b.k,
        i: a.w * b.i + a.j * b.k - a.k * b.j,
        j: a.w * b.j + a.j * b.w + a.k * b.i,
        k: a.w * b.k - a.j * b.i + a.k * b.w,
    }
}

/// Cross product a x b (nalgebra's operation order).
#[inline(always)]
fn cross<T: Lane>(a: &V3<T>, b: &V3<T>) -> V3<T> {
    V3 {
        x: a.y * b.z - a.z * b.y,
        y: a.z * b.x - a.x * b.z,
        z: a.x * b.y - a.y * b.x,
    }
}

/// Normalises a non-zero quaternion with one division (nalgebra's norm of a 4-vector sums
/// (i^2 + k^2) + (j^2 + w^2)).
#[inline(always)]
fn normalized_l<T: Lane>(q: QuatL<T>) -> QuatL<T> {
    let inv = T::splat(1.0) / ((q.i * q.i + q.k * q.k) + (q.j * q.j + q.w * q.w)).sqrt();
    QuatL {
        w: q.w * inv,
        i: q.i * inv,
        j: q.j * inv,
        k: q.k * inv,
    }
}

/// Rotation vector (axis times angle, rad) of unit quaternions, in (-pi, pi], and the lanes
/// whose value is not exact: where `exact` is clear and the angle is not small, the lane
/// gets the series value anyway (the caller recomputes it or does not use it).
///
/// Angle = 2 atan2(s, w); the vector is v * 2 atan(x) / (x w) with x = s / w. For the small
/// rotations of bonds the series of atan(x)/x (error below x^10/11 < 1e-14 for x < 0.05)
/// avoids the atan2 call and the square root, for all lanes at once; the rare lanes beyond
/// take the exact form, one by one, where `exact` is set. With `exact` clear in every lane
/// the exact form is not compiled in, and the vector code has no branch.
#[inline(always)]
pub(crate) fn rotation_vector_l<T: Lane>(q: QuatL<T>, exact: T::Mask) -> (V3<T>, T::Mask) {
    let q = q.negate_where(q.w.lt(T::splat(0.0)));
    let (w, v) = (
        q.w,
        V3 {
            x: q.i,
            y: q.j,
            z: q.k,
        },
    );
    let s2 = v.x * v.x + v.y * v.y + v.z * v.z;
    let small = s2.lt(T::splat(0.0025) * w * w);
    let inv_w = T::splat(1.0) / w;
    let x2 = s2 * inv_w * inv_w;
    let series = T::splat(1.0)
        - x2 * (T::splat(1.0 / 3.0)
            - x2 * (T::splat(1.0 / 5.0) - x2 * (T::splat(1.0 / 7.0) - x2 / T::splat(9.0))));
    let f = T::splat(2.0) * series * inv_w;
    let mut out = V3 {
        x: v.x * f,
        y: v.y * f,
        z: v.z * f,
    };
    let large = !small & exact;
    let inexact = !small & !exact;
    if T::any(large) {
        for k in 0..T::LANES {
            if T::mask_lane(large, k) {
                let s = s2.lane(k).sqrt();
                let f = 2.0 * s.atan2(w.lane(k)) / s;
                out.x.set_lane(k, v.x.lane(k) * f);
                out.y.set_lane(k, v.y.lane(k) * f);
                out.z.set_lane(k, v.z.lane(k) * f);
            }
        }
    }
    (out, inexact)
}

/// Square root of unit quaternions (half the rotation), without trigonometry:
/// normalise(q + 1) on the hemisphere w >= 0.
#[inline(always)]
fn half_rotation_l<T: Lane>(q: QuatL<T>) -> QuatL<T> {
    let mut h = q.negate_where(q.w.lt(T::splat(0.0)));
    h.w = h.w + T::splat(1.0);
    normalized_l(h)
}

/// Rotation vector of one unit quaternion (the one-lane [`rotation_vector_l`]).
#[cfg(test)]
fn rotation_vector(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    rotation_vector_l(QuatL::of(q), true).0.vector()
}

/// Half the rotation of one unit quaternion (the one-lane [`half_rotation_l`]).
#[cfg(test)]
fn half_rotation(q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let h = half_rotation_l(QuatL::of(q));
    UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(h.w, h.i, h.j, h.k))
}

/// Normalises a non-zero quaternion with one division.
fn normalized(q: nalgebra::Quaternion<f64>) -> UnitQuaternion<f64> {
    let inv = 1.0 / q.norm();
    UnitQuaternion::new_unchecked(q * inv)
}

/// The smallest rotation taking unit vector `a` onto unit vector `b`, accurate for tiny
/// angles (quaternion (1 + a.b, a x b), normalised); a half turn for opposite vectors.
pub fn shortest_arc(a: &Vector3<f64>, b: &Vector3<f64>) -> UnitQuaternion<f64> {
    let w = 1.0 + a.dot(b);
    if w < 1e-12 {
        // Opposite: a half turn about any axis normal to a.
        let helper = if a.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let axis = nalgebra::Unit::new_normalize(a.cross(&helper));
        return UnitQuaternion::from_axis_angle(&axis, std::f64::consts::PI);
    }
    let c = a.cross(b);
    normalized(nalgebra::Quaternion::new(w, c.x, c.y, c.z))
}

/// The co-rotated deformation of the bonds of a lane ([`BondDeformation`] per lane, the
/// frame as a row-major matrix).
#[derive(Debug, Clone, Copy)]
pub(crate) struct DeformationL<T> {
    /// Rotation from the co-rotated local frame to the world, rows.
    pub frame: [[T; 3]; 3],
    /// L_now (m).
    pub current_length_m: T,
    /// L_now - L (m).
    pub stretch_m: T,
    /// Rotation vector of end i's attached frame relative to the co-rotated one (rad).
    pub theta_i: V3<T>,
    /// Same for end j (rad).
    pub theta_j: V3<T>,
}

/// The particle states and bond reference data a lane of bonds reads.
#[derive(Debug, Clone, Copy)]
pub(crate) struct BondInputL<T> {
    pub x_i: V3<T>,
    pub x_j: V3<T>,
    pub q_i: QuatL<T>,
    pub q_j: QuatL<T>,
    pub attach_i: QuatL<T>,
    pub attach_j: QuatL<T>,
    /// Undeformed length L (m).
    pub length_m: T,
}

/// Co-rotated deformation of a lane of bonds (SPEC.md section 2, total formulation): the one
/// law behind [`deformation`] (one lane) and the bond kernel (4 or 8 lanes). `exact` marks
/// the lanes whose large-angle rotation vectors are computed exactly; the mask returned
/// marks the others that are beyond the series range (their deformation is not exact).
#[inline(always)]
pub(crate) fn deformation_l<T: Lane>(
    b: &BondInputL<T>,
    exact: T::Mask,
) -> (DeformationL<T>, T::Mask) {
    let chord = V3 {
        x: b.x_j.x - b.x_i.x,
        y: b.x_j.y - b.x_i.y,
        z: b.x_j.z - b.x_i.z,
    };
    let current_length_m = (chord.x * chord.x + chord.y * chord.y + chord.z * chord.z).sqrt();
    let end_i = qmul(&b.q_i, &b.attach_i);
    let end_j = qmul(&b.q_j, &b.attach_j);
    // Mean of the two attached frames: end_i composed with half the relative rotation.
    let rel = qmul(&end_i.conj(), &end_j);
    let half = half_rotation_l(rel);
    let mean = qmul(&end_i, &half);
    // The chord in the mean frame (nalgebra's inverse_transform_vector: the rotation by
    // conj(mean), t = 2 v x c, c + w t + v x t), over its length.
    let v = V3 {
        x: -mean.i,
        y: -mean.j,
        z: -mean.k,
    };
    let t0 = cross(&v, &chord);
    let two = T::splat(2.0);
    let t = V3 {
        x: t0.x * two,
        y: t0.y * two,
        z: t0.z * two,
    };
    let c2 = cross(&v, &t);
    let inv_len = T::splat(1.0) / current_length_m;
    let e = V3 {
        x: (t.x * mean.w + c2.x + chord.x) * inv_len,
        y: (t.y * mean.w + c2.y + chord.y) * inv_len,
        z: (t.z * mean.w + c2.z + chord.z) * inv_len,
    };
    // Smallest rotation taking the mean frame's x axis onto the chord, in the mean frame
    // ([`shortest_arc`] from x: quaternion (1 + e.x, 0, -e.z, e.y), normalised; a half turn
    // about z for a chord opposite to x): frame = mean * align.
    let w = T::splat(1.0) + e.x;
    let opposite = w.lt(T::splat(1e-12));
    let inv = T::splat(1.0) / (e.y * e.y + (e.z * e.z + w * w)).sqrt();
    let half_turn = std::f64::consts::FRAC_PI_2;
    let align = QuatL {
        w: T::select(opposite, T::splat(half_turn.cos()), w * inv),
        i: T::splat(0.0),
        j: T::select(opposite, T::splat(0.0), -e.z * inv),
        k: T::select(opposite, T::splat(half_turn.sin()), e.y * inv),
    };
    let f = qmul_b0(&mean, &align);
    // The frame's rotation matrix (nalgebra's to_rotation_matrix).
    let (ww, ii, jj, kk) = (f.w * f.w, f.i * f.i, f.j * f.j, f.k * f.k);
    let ij = f.i * f.j * two;
    let wk = f.w * f.k * two;
    let wj = f.w * f.j * two;
    let ik = f.i * f.k * two;
    let jk = f.j * f.k * two;
    let wi = f.w * f.i * two;
    let frame = [
        [ww + ii - jj - kk, ij - wk, wj + ik],
        [wk + ij, ww - ii + jj - kk, jk - wi],
        [ik - wj, wi + jk, ww - ii - jj + kk],
    ];
    // Attached frames relative to the co-rotated one: conj(mean) end_i = conj(half) and
    // conj(mean) end_j = half (end_j = end_i half half, up to the sign of the quaternion).
    let align_inv = align.conj();
    let (theta_i, inexact_i) = rotation_vector_l(qmul_a0(&align_inv, &half.conj()), exact);
    let (theta_j, inexact_j) = rotation_vector_l(qmul_a0(&align_inv, &half), exact);
    let d = DeformationL {
        frame,
        current_length_m,
        stretch_m: current_length_m - b.length_m,
        theta_i,
        theta_j,
    };
    (d, inexact_i | inexact_j)
}

/// What the deformation of one bond depends on (SPEC.md section 2, total formulation): the
/// centres and orientations of its two particles and the bond's constant reference (attached
/// frames, undeformed length). One argument list for every evaluation of a single bond (the
/// reports, the bond energy, the quasi-static Jacobian, the benchmarks).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BondGeometry {
    /// Centre of particle i (m).
    pub x_i: Vector3<f64>,
    /// Centre of particle j (m).
    pub x_j: Vector3<f64>,
    /// Orientation of particle i.
    pub q_i: UnitQuaternion<f64>,
    /// Orientation of particle j.
    pub q_j: UnitQuaternion<f64>,
    /// The bond's reference frame in particle i's body frame.
    pub attach_i: UnitQuaternion<f64>,
    /// The bond's reference frame in particle j's body frame.
    pub attach_j: UnitQuaternion<f64>,
    /// Undeformed length L (m).
    pub length_m: f64,
}

/// Co-rotated deformation of a bond from the particle states (SPEC.md section 2, total
/// formulation). The one-lane [`deformation_l`].
pub fn deformation(g: &BondGeometry) -> BondDeformation {
    let (d, _) = deformation_l(
        &BondInputL {
            x_i: V3::of(&g.x_i),
            x_j: V3::of(&g.x_j),
            q_i: QuatL::of(&g.q_i),
            q_j: QuatL::of(&g.q_j),
            attach_i: QuatL::of(&g.attach_i),
            attach_j: QuatL::of(&g.attach_j),
            length_m: g.length_m,
        },
        true,
    );
    let m = d.frame;
    BondDeformation {
        frame: Matrix3::new(
            m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2],
        ),
        current_length_m: d.current_length_m,
        stretch_m: d.stretch_m,
        theta_i: d.theta_i.vector(),
        theta_j: d.theta_j.vector(),
    }
}

/// [`BeamCoefficients`] of a lane of bonds.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CoefficientsL<T> {
    /// E A / L (N/m).
    pub axial_n_m: T,
    /// G J / L (N m/rad).
    pub torsion_n_m_rad: T,
    /// (4 + Phi) E I / ((1 + Phi) L) (N m/rad).
    pub bending_diag_n_m_rad: T,
    /// (2 - Phi) E I / ((1 + Phi) L) (N m/rad).
    pub bending_off_n_m_rad: T,
}

/// [`LocalLoads`] of a lane of bonds.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LoadsL<T> {
    pub axial_n: T,
    pub shear_n: [T; 2],
    pub torsion_n_m: T,
    pub bending_i_n_m: [T; 2],
    pub bending_j_n_m: [T; 2],
}

/// [`BondAction`] of a lane of bonds.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ActionL<T> {
    pub force_on_j_n: V3<T>,
    pub moment_on_i_n_m: V3<T>,
    pub moment_on_j_n_m: V3<T>,
}

/// Local end loads of a lane of bonds (Timoshenko element, zero chord-relative transverse
/// displacements; shear forces from moment equilibrium at the current length): the one law
/// behind [`BeamCoefficients::local_loads`] and the bond kernel.
#[inline(always)]
pub(crate) fn local_loads_l<T: Lane>(c: &CoefficientsL<T>, d: &DeformationL<T>) -> LoadsL<T> {
    let (ti, tj) = (d.theta_i, d.theta_j);
    let kd = c.bending_diag_n_m_rad;
    let ko = c.bending_off_n_m_rad;
    // Bending moments, both planes (x-y: theta_z; x-z: theta_y).
    let mz_i = kd * ti.z + ko * tj.z;
    let mz_j = ko * ti.z + kd * tj.z;
    let my_i = kd * ti.y + ko * tj.y;
    let my_j = ko * ti.y + kd * tj.y;
    let l = d.current_length_m;
    LoadsL {
        axial_n: c.axial_n_m * d.stretch_m,
        // Moment equilibrium of the element: F_yj L = -(M_zi + M_zj), F_zj L = M_yi + M_yj.
        shear_n: [-(mz_i + mz_j) / l, (my_i + my_j) / l],
        torsion_n_m: c.torsion_n_m_rad * (tj.x - ti.x),
        bending_i_n_m: [my_i, mz_i],
        bending_j_n_m: [my_j, mz_j],
    }
}

/// -(frame v) with nalgebra's order of the matrix-vector sums.
#[inline(always)]
fn neg_rotate<T: Lane>(m: &[[T; 3]; 3], v: &V3<T>) -> V3<T> {
    V3 {
        x: -(m[0][0] * v.x + m[0][1] * v.y + m[0][2] * v.z),
        y: -(m[1][0] * v.x + m[1][1] * v.y + m[1][2] * v.z),
        z: -(m[2][0] * v.x + m[2][1] * v.y + m[2][2] * v.z),
    }
}

/// Global loads of a lane of bonds on their particles: the negative of the element nodal
/// forces turned to the world (the bond restores its undeformed shape; stretching pulls the
/// particles together). The one law behind [`LocalLoads::action`] and the bond kernel.
#[inline(always)]
pub(crate) fn action_l<T: Lane>(l: &LoadsL<T>, frame: &[[T; 3]; 3]) -> ActionL<T> {
    let f_j = V3 {
        x: l.axial_n,
        y: l.shear_n[0],
        z: l.shear_n[1],
    };
    let m_i = V3 {
        x: -l.torsion_n_m,
        y: l.bending_i_n_m[0],
        z: l.bending_i_n_m[1],
    };
    let m_j = V3 {
        x: l.torsion_n_m,
        y: l.bending_j_n_m[0],
        z: l.bending_j_n_m[1],
    };
    ActionL {
        force_on_j_n: neg_rotate(frame, &f_j),
        moment_on_i_n_m: neg_rotate(frame, &m_i),
        moment_on_j_n_m: neg_rotate(frame, &m_j),
    }
}

impl BeamCoefficients {
    /// The coefficients as a one-lane [`CoefficientsL`].
    fn lane(&self) -> CoefficientsL<f64> {
        CoefficientsL {
            axial_n_m: self.axial_n_m,
            torsion_n_m_rad: self.torsion_n_m_rad,
            bending_diag_n_m_rad: self.bending_diag_n_m_rad,
            bending_off_n_m_rad: self.bending_off_n_m_rad,
        }
    }

    /// Local end loads for a deformation (Timoshenko element, zero chord-relative transverse
    /// displacements; shear forces from moment equilibrium at the current length). The
    /// one-lane [`local_loads_l`].
    pub fn local_loads(&self, d: &BondDeformation) -> LocalLoads {
        let m = &d.frame;
        let dl = DeformationL {
            frame: [
                [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
                [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
                [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
            ],
            current_length_m: d.current_length_m,
            stretch_m: d.stretch_m,
            theta_i: V3::of(&d.theta_i),
            theta_j: V3::of(&d.theta_j),
        };
        let l = local_loads_l(&self.lane(), &dl);
        LocalLoads {
            axial_n: l.axial_n,
            shear_n: l.shear_n,
            torsion_n_m: l.torsion_n_m,
            bending_i_n_m: l.bending_i_n_m,
            bending_j_n_m: l.bending_j_n_m,
        }
    }

    /// Elastic strain energy of the bond (J) for a deformation.
    pub fn strain_energy_j(&self, d: &BondDeformation) -> f64 {
        let (ti, tj) = (d.theta_i, d.theta_j);
        let bend = |a: f64, b: f64| {
            0.5 * self.bending_diag_n_m_rad * (a * a + b * b) + self.bending_off_n_m_rad * a * b
        };
        0.5 * self.axial_n_m * d.stretch_m.powi(2)
            + 0.5 * self.torsion_n_m_rad * (tj.x - ti.x).powi(2)
            + bend(ti.y, tj.y)
            + bend(ti.z, tj.z)
    }
}

impl LocalLoads {
    /// Global loads on the particles: the negative of the element nodal forces (the bond
    /// restores its undeformed shape; stretching pulls the particles together).
    pub fn action(&self, frame: &Matrix3<f64>) -> BondAction {
        let l = LoadsL {
            axial_n: self.axial_n,
            shear_n: self.shear_n,
            torsion_n_m: self.torsion_n_m,
            bending_i_n_m: self.bending_i_n_m,
            bending_j_n_m: self.bending_j_n_m,
        };
        let m = frame;
        let a = action_l(
            &l,
            &[
                [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
                [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
                [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
            ],
        );
        BondAction {
            force_on_j_n: a.force_on_j_n.vector(),
            moment_on_i_n_m: a.moment_on_i_n_m.vector(),
            moment_on_j_n_m: a.moment_on_j_n_m.vector(),
        }
    }
}

/// All bonds, as flat arrays indexed by bond.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Bonds {
    /// Particle index pairs (i, j).
    pub ends: Vec<(u32, u32)>,
    /// Sections.
    pub section: Vec<BeamSection>,
    /// Stiffness coefficients (derived from `section`, kept for the hot loop).
    pub coefficients: Vec<BeamCoefficients>,
    /// Reference frame of the bond in particle i's body frame.
    pub attach_i: Vec<UnitQuaternion<f64>>,
    /// Reference frame of the bond in particle j's body frame.
    pub attach_j: Vec<UnitQuaternion<f64>>,
    /// Compressive strength (Pa).
    pub compressive_strength_pa: Vec<f64>,
    /// Tensile strength (Pa).
    pub tensile_strength_pa: Vec<f64>,
    /// Shear strength (Pa).
    pub shear_strength_pa: Vec<f64>,
    /// False once broken (for good).
    pub intact: Vec<bool>,
}

/// Reference frame whose x axis points along `dir` (any orthonormal y, z across it).
pub fn reference_frame(dir: &Vector3<f64>) -> UnitQuaternion<f64> {
    shortest_arc(&Vector3::x(), dir)
}

impl Bonds {
    /// Number of bonds, intact or not.
    pub fn len(&self) -> usize {
        self.ends.len()
    }

    /// True when there are no bonds.
    pub fn is_empty(&self) -> bool {
        self.ends.is_empty()
    }

    /// Number of intact bonds.
    pub fn intact_count(&self) -> usize {
        self.intact.iter().filter(|&&b| b).count()
    }

    /// The geometry of bond `k` with its particles at `position_m` (m) and `orientation`.
    pub fn geometry(
        &self,
        k: usize,
        position_m: &[Vector3<f64>],
        orientation: &[UnitQuaternion<f64>],
    ) -> BondGeometry {
        let (i, j) = (self.ends[k].0 as usize, self.ends[k].1 as usize);
        BondGeometry {
            x_i: position_m[i],
            x_j: position_m[j],
            q_i: orientation[i],
            q_j: orientation[j],
            attach_i: self.attach_i[k],
            attach_j: self.attach_j[k],
            length_m: self.section[k].length_m,
        }
    }
}

/// Whether a bond with these stresses fails (SPEC.md section 2: first exceedance).
pub fn fails(s: &BondStresses, compressive_pa: f64, tensile_pa: f64, shear_pa: f64) -> bool {
    s.compressive_pa > compressive_pa || s.tensile_pa > tensile_pa || s.shear_pa > shear_pa
}

/// Bond strain eps_b = |L - L_now| / L (1), SPEC.md section 2.
pub fn bond_strain(length_m: f64, current_length_m: f64) -> f64 {
    (length_m - current_length_m).abs() / length_m
}

/// Printed gap of a bond l = L_b - r_i - r_j (m): the free length of bond material between
/// the two particle surfaces (0.25 mm in the cube of the reference study).
pub fn bond_gap_m(length_m: f64, radius_i_m: f64, radius_j_m: f64) -> f64 {
    length_m - radius_i_m - radius_j_m
}

/// Gap strain |L - L_now| / l (1): the change of centre distance over the printed gap
/// l = L_b - r_i - r_j instead of over L_b (eq. 12 of the reference study divides by L_b).
/// The particles are rigid, so the whole change of centre distance is taken up by the gap.
/// `None` for a bond without a gap (l <= 0: its particles touch or overlap at build time).
pub fn bond_gap_strain(length_m: f64, current_length_m: f64, gap_m: f64) -> Option<f64> {
    (gap_m > 0.0).then(|| (length_m - current_length_m).abs() / gap_m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SymmetricEigen;

    fn reference_section() -> BeamSection {
        BeamSection {
            length_m: 4.25e-3,
            radius_m: 1.3e-3,
            youngs_modulus_pa: 136e6,
            shear_modulus_pa: 136e6 / 2.8,
            shear_coefficient: 0.9,
        }
    }

    #[test]
    fn shear_parameter_is_about_0_9() {
        let phi = reference_section().shear_parameter();
        assert!((phi - 0.9).abs() < 0.1, "Phi = {phi}");
    }

    /// Check 6.1: symmetric, exactly six zero-energy modes, rigid modes give zero force.
    #[test]
    fn element_matrix_rigid_modes() {
        let s = reference_section();
        let k = s.element_matrix();
        assert!((k - k.transpose()).abs().max() < 1e-12 * k.abs().max());
        let eig = SymmetricEigen::new(k);
        let kmax = eig.eigenvalues.abs().max();
        let zero = eig
            .eigenvalues
            .iter()
            .filter(|v| v.abs() < 1e-10 * kmax)
            .count();
        assert_eq!(zero, 6, "eigenvalues {:?}", eig.eigenvalues);
        assert!(eig.eigenvalues.iter().all(|v| *v > -1e-10 * kmax));
        let l = s.length_m;
        // Rigid translations along x, y, z.
        for axis in 0..3 {
            let mut d = SMatrix::<f64, 12, 1>::zeros();
            d[axis] = 1.0;
            d[6 + axis] = 1.0;
            assert!((k * d).abs().max() < 1e-9 * kmax);
        }
        // Rigid rotations about x, y, z (about end i): u_j = theta x (L, 0, 0).
        for axis in 0..3 {
            let theta = Vector3::ith(axis, 1.0);
            let uj = theta.cross(&Vector3::new(l, 0.0, 0.0));
            let mut d = SMatrix::<f64, 12, 1>::zeros();
            for c in 0..3 {
                d[3 + c] = theta[c];
                d[6 + c] = uj[c];
                d[9 + c] = theta[c];
            }
            assert!((k * d).abs().max() < 1e-9 * kmax * l, "axis {axis}");
        }
    }

    /// The co-rotational force law linearises to the element matrix.
    #[test]
    fn force_law_matches_element_matrix() {
        let s = reference_section();
        let k = s.element_matrix();
        let c = s.coefficients();
        let l = s.length_m;
        let eps = 1e-8;
        let d12 = [
            0.3, -0.7, 0.5, 0.9, -0.4, 0.2, -0.6, 0.8, -0.1, 0.35, 0.75, -0.55,
        ];
        let mut d = SMatrix::<f64, 12, 1>::zeros();
        for (k2, v) in d12.iter().enumerate() {
            d[k2] = v * eps * if k2 % 6 < 3 { l } else { 1.0 };
        }
        // Bond along x, particles at 0 and L, displaced by d.
        let x_i = Vector3::new(d[0], d[1], d[2]);
        let x_j = Vector3::new(l + d[6], d[7], d[8]);
        let q_i = UnitQuaternion::from_scaled_axis(Vector3::new(d[3], d[4], d[5]));
        let q_j = UnitQuaternion::from_scaled_axis(Vector3::new(d[9], d[10], d[11]));
        let id = UnitQuaternion::identity();
        let def = deformation(&BondGeometry {
            x_i,
            x_j,
            q_i,
            q_j,
            attach_i: id,
            attach_j: id,
            length_m: l,
        });
        let act = c.local_loads(&def).action(&def.frame);
        let f_lin = k * d;
        let got = [
            -act.force_on_j_n,
            act.moment_on_i_n_m,
            act.force_on_j_n,
            act.moment_on_j_n_m,
        ];
        for blk in 0..4 {
            for comp in 0..3 {
                let expect = -f_lin[3 * blk + comp];
                let scale = f_lin.abs().max() * if blk % 2 == 1 { l } else { 1.0 };
                let g = got[blk][comp];
                assert!(
                    (g - expect).abs() < 1e-5 * scale,
                    "dof {} got {g} expected {expect}",
                    3 * blk + comp
                );
            }
        }
    }

    #[test]
    fn stretching_pulls_together() {
        let s = reference_section();
        let c = s.coefficients();
        let id = UnitQuaternion::identity();
        let l = s.length_m;
        let def = deformation(&BondGeometry {
            x_i: Vector3::zeros(),
            x_j: Vector3::new(l * 1.001, 0.0, 0.0),
            q_i: id,
            q_j: id,
            attach_i: id,
            attach_j: id,
            length_m: l,
        });
        let loads = c.local_loads(&def);
        assert!(loads.axial_n > 0.0);
        let act = loads.action(&def.frame);
        assert!(act.force_on_j_n.x < 0.0);
        let st = loads.stresses(s.radius_m);
        assert!((st.tensile_pa - loads.axial_n / s.area_m2()).abs() < 1e-6);
        assert!((st.compressive_pa + loads.axial_n / s.area_m2()).abs() < 1e-6);
    }

    #[test]
    fn rotation_helpers() {
        for angle in [1e-9, 1e-4, 0.04, 0.3, 2.0, 3.1] {
            let axis = nalgebra::Unit::new_normalize(Vector3::new(0.2, -0.5, 0.8));
            let q = UnitQuaternion::from_axis_angle(&axis, angle);
            let v = rotation_vector(&q);
            assert!((v - axis.into_inner() * angle).norm() < 1e-14 * angle.max(1.0));
            let h = half_rotation(&q);
            assert!((h.angle() - 0.5 * angle).abs() < 1e-14);
            assert!((h * h).angle_to(&q) < 1e-12);
        }
    }

    #[test]
    fn stress_formulas() {
        let loads = LocalLoads {
            axial_n: -2.0,
            shear_n: [3.0, 4.0],
            torsion_n_m: 1e-3,
            bending_i_n_m: [0.0, 2e-3],
            bending_j_n_m: [-1e-3, 0.0],
        };
        let r = 1.3e-3;
        let a = std::f64::consts::PI * r * r;
        let i = 0.25 * std::f64::consts::PI * r.powi(4);
        let s = loads.stresses(r);
        assert!((s.compressive_pa - (2.0 / a + r * 2e-3 / i)).abs() < 1e-3);
        assert!((s.tensile_pa - (-2.0 / a + r * 2e-3 / i)).abs() < 1e-3);
        assert!((s.shear_pa - (1e-3 * r / (2.0 * i) + 4.0 * 5.0 / (3.0 * a))).abs() < 1e-3);
        assert!(fails(&s, 1.0, 1e12, 1e12));
        assert!(!fails(&s, 1e12, 1e12, 1e12));
        assert!((bond_strain(2.0, 1.9) - 0.05).abs() < 1e-12);
    }

    /// Hand values: the stresses 3, -4 and 5 Pa give sqrt((9 + 16 + 25) / 3) = sqrt(50/3)
    /// = 4.0824829 Pa; a wrong normalisation (sum, no root, mean of magnitudes 4) is caught.
    #[test]
    fn quadratic_mean_stress_hand_value() {
        let s = BondStresses {
            compressive_pa: 3.0,
            tensile_pa: -4.0,
            shear_pa: 5.0,
        };
        assert!((s.quadratic_mean_pa() - 4.082_482_904_638_63).abs() < 1e-12);
        let zero = BondStresses::default();
        assert_eq!(zero.quadratic_mean_pa(), 0.0);
    }

    /// Hand values for the cube's bond (SPEC.md: L_b = 4.25 mm, r = 2 mm): gap 0.25 mm; a
    /// shortening by 0.025 mm is 10 % of the gap and 0.588 % of L_b (factor L_b / l = 17).
    #[test]
    fn gap_strain_hand_values() {
        let gap = bond_gap_m(4.25e-3, 2e-3, 2e-3);
        assert!((gap - 0.25e-3).abs() < 1e-15);
        let e_gap = bond_gap_strain(4.25e-3, 4.225e-3, gap).unwrap();
        assert!((e_gap - 0.1).abs() < 1e-12, "{e_gap}");
        let e_lb = bond_strain(4.25e-3, 4.225e-3);
        assert!((e_lb - 0.025 / 4.25).abs() < 1e-12);
        // stretching counts alike (absolute value)
        assert!((bond_gap_strain(4.25e-3, 4.275e-3, gap).unwrap() - 0.1).abs() < 1e-12);
        // unequal particles: l = 4.6 - 2.1 - 2.2 = 0.3 mm
        assert!((bond_gap_m(4.6e-3, 2.1e-3, 2.2e-3) - 0.3e-3).abs() < 1e-15);
        assert_eq!(bond_gap_strain(4.0e-3, 3.9e-3, 0.0), None);
        assert_eq!(bond_gap_strain(4.0e-3, 3.9e-3, -1e-4), None);
    }
}
