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

/// Rotation vector (axis times angle, rad) of a unit quaternion, in (-pi, pi].
fn rotation_vector(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let q = q.quaternion();
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    };
    let s2 = v.norm_squared();
    // Angle = 2 atan2(s, w); the vector is v * 2 atan(x) / (x w) with x = s / w. For the
    // small rotations of bonds the series of atan(x)/x (error below x^10/11 < 1e-14 for
    // x < 0.05) avoids the atan2 call and the square root.
    if s2 < 0.0025 * w * w {
        let inv_w = 1.0 / w;
        let x2 = s2 * inv_w * inv_w;
        let series = 1.0 - x2 * (1.0 / 3.0 - x2 * (1.0 / 5.0 - x2 * (1.0 / 7.0 - x2 / 9.0)));
        v * (2.0 * series * inv_w)
    } else {
        let s = s2.sqrt();
        v * (2.0 * s.atan2(w) / s)
    }
}

/// Square root of a unit quaternion (half the rotation), without trigonometry:
/// normalise(q + 1) on the hemisphere w >= 0.
fn half_rotation(q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let mut h = *q.quaternion();
    if h.w < 0.0 {
        h = -h;
    }
    h.w += 1.0;
    normalized(h)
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

/// Co-rotated deformation of a bond from the particle states (SPEC.md section 2, total
/// formulation). `attach_i`, `attach_j` are the bond's reference frame in the body frames
/// of particles i and j; `q_i`, `q_j` the particle orientations.
pub fn deformation(
    x_i: &Vector3<f64>,
    x_j: &Vector3<f64>,
    q_i: &UnitQuaternion<f64>,
    q_j: &UnitQuaternion<f64>,
    attach_i: &UnitQuaternion<f64>,
    attach_j: &UnitQuaternion<f64>,
    length_m: f64,
) -> BondDeformation {
    let chord = x_j - x_i;
    let current_length_m = chord.norm();
    let end_i = q_i * attach_i;
    let end_j = q_j * attach_j;
    // Mean of the two attached frames: end_i composed with half the relative rotation.
    let rel = end_i.inverse() * end_j;
    let half = half_rotation(&rel);
    let mean = end_i * half;
    // Smallest rotation taking the mean frame's x axis onto the chord, expressed in the mean
    // frame: frame = mean * align_local (= align_world * mean).
    let e1_local = mean.inverse_transform_vector(&chord) * (1.0 / current_length_m);
    let align_local = shortest_arc(&Vector3::x(), &e1_local);
    let frame_q = mean * align_local;
    // Attached frames relative to the co-rotated one: conj(mean) end_i = conj(half) and
    // conj(mean) end_j = half (end_j = end_i half half, up to the sign of the quaternion).
    let align_inv = align_local.inverse();
    BondDeformation {
        frame: frame_q.to_rotation_matrix().into_inner(),
        current_length_m,
        stretch_m: current_length_m - length_m,
        theta_i: rotation_vector(&(align_inv * half.inverse())),
        theta_j: rotation_vector(&(align_inv * half)),
    }
}

impl BeamCoefficients {
    /// Local end loads for a deformation (Timoshenko element, zero chord-relative transverse
    /// displacements; shear forces from moment equilibrium at the current length).
    pub fn local_loads(&self, d: &BondDeformation) -> LocalLoads {
        let (ti, tj) = (d.theta_i, d.theta_j);
        let kd = self.bending_diag_n_m_rad;
        let ko = self.bending_off_n_m_rad;
        // Bending moments, both planes (x-y: theta_z; x-z: theta_y).
        let mz_i = kd * ti.z + ko * tj.z;
        let mz_j = ko * ti.z + kd * tj.z;
        let my_i = kd * ti.y + ko * tj.y;
        let my_j = ko * ti.y + kd * tj.y;
        let l = d.current_length_m;
        LocalLoads {
            axial_n: self.axial_n_m * d.stretch_m,
            // Moment equilibrium of the element: F_yj L = -(M_zi + M_zj), F_zj L = M_yi + M_yj.
            shear_n: [-(mz_i + mz_j) / l, (my_i + my_j) / l],
            torsion_n_m: self.torsion_n_m_rad * (tj.x - ti.x),
            bending_i_n_m: [my_i, mz_i],
            bending_j_n_m: [my_j, mz_j],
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
        let f_j = Vector3::new(self.axial_n, self.shear_n[0], self.shear_n[1]);
        let m_i = Vector3::new(
            -self.torsion_n_m,
            self.bending_i_n_m[0],
            self.bending_i_n_m[1],
        );
        let m_j = Vector3::new(
            self.torsion_n_m,
            self.bending_j_n_m[0],
            self.bending_j_n_m[1],
        );
        BondAction {
            force_on_j_n: -(frame * f_j),
            moment_on_i_n_m: -(frame * m_i),
            moment_on_j_n_m: -(frame * m_j),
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
    /// Local end loads of the last force evaluation.
    pub loads: Vec<LocalLoads>,
    /// Current centre distance at the last force evaluation (m).
    pub current_length_m: Vec<f64>,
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
        let def = deformation(&x_i, &x_j, &q_i, &q_j, &id, &id, l);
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
        let def = deformation(
            &Vector3::zeros(),
            &Vector3::new(l * 1.001, 0.0, 0.0),
            &id,
            &id,
            &id,
            &id,
            l,
        );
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
