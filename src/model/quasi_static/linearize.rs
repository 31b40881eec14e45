//! The force laws of the explicit solver written once more over a generic scalar [`Re`],
//! only to differentiate them with [`Dual`] numbers (forward mode) for the consistent
//! tangent. The residual never uses this file: it calls the model's own laws
//! (`bond::deformation`, `BeamCoefficients::local_loads`, `LocalLoads::action`,
//! `ContactPair::evaluate`). Tests check that this file reproduces those laws to round-off
//! on `f64` and that its derivatives match central finite differences of the real
//! residual, so a change of a law that is not mirrored here fails a test.

use nalgebra::{UnitQuaternion, Vector3};

use super::dual::{add, cross, dot, mul, norm, scl, sub, vc, Dual, Re, Q, V3};
use crate::model::bond::{BeamCoefficients, BondGeometry};
use crate::model::contact::ContactPair;

/// Loads of one bond on its two particles: force on i, moment on i, force on j, moment on
/// j (N, N m).
pub type BondLoads<T> = [V3<T>; 4];

/// Rotation vector of a unit quaternion (as `bond::rotation_vector`, same branches).
#[inline(always)]
fn rotation_vector<T: Re>(q: &Q<T>) -> V3<T> {
    let q = if q.w.v() < 0.0 { q.neg() } else { *q };
    let (w, v) = (q.w, q.v);
    let s2 = dot(v, v);
    if s2.v() < 0.0025 * w.v() * w.v() {
        let inv_w = T::c(1.0) / w;
        let x2 = s2 * inv_w * inv_w;
        let one = T::c(1.0);
        let series = one
            - x2 * (T::c(1.0 / 3.0)
                - x2 * (T::c(1.0 / 5.0) - x2 * (T::c(1.0 / 7.0) - x2.sc(1.0 / 9.0))));
        mul(v, (series * inv_w).sc(2.0))
    } else {
        let s = s2.sqrt();
        mul(v, (s.atan2(w) / s).sc(2.0))
    }
}

/// Half rotation (as `bond::half_rotation`).
#[inline(always)]
fn half_rotation<T: Re>(q: &Q<T>) -> Q<T> {
    let mut h = if q.w.v() < 0.0 { q.neg() } else { *q };
    h.w = h.w + T::c(1.0);
    h.normalized()
}

/// The co-rotational TBBM loads (as `bond::deformation` + `local_loads` + `action`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn bond_loads<T: Re>(
    x_i: V3<T>,
    x_j: V3<T>,
    q_i: &Q<T>,
    q_j: &Q<T>,
    attach_i: &UnitQuaternion<f64>,
    attach_j: &UnitQuaternion<f64>,
    length_m: f64,
    c: &BeamCoefficients,
) -> BondLoads<T> {
    let chord = sub(x_j, x_i);
    let l = norm(chord);
    let end_i = q_i.mul(&Q::c(attach_i));
    let end_j = q_j.mul(&Q::c(attach_j));
    let rel = end_i.conj().mul(&end_j);
    let half = half_rotation(&rel);
    let mean = end_i.mul(&half);
    let e1 = mul(mean.conj().rotate(chord), T::c(1.0) / l);
    // shortest_arc(x, e1): quaternion (1 + x.e1, x cross e1), normalised.
    let align = Q {
        w: T::c(1.0) + e1[0],
        v: [T::c(0.0), -e1[2], e1[1]],
    }
    .normalized();
    let frame = mean.mul(&align);
    let align_inv = align.conj();
    let ti = rotation_vector(&align_inv.mul(&half.conj()));
    let tj = rotation_vector(&align_inv.mul(&half));
    // BeamCoefficients::local_loads.
    let kd = c.bending_diag_n_m_rad;
    let ko = c.bending_off_n_m_rad;
    let mz_i = ti[2].sc(kd) + tj[2].sc(ko);
    let mz_j = ti[2].sc(ko) + tj[2].sc(kd);
    let my_i = ti[1].sc(kd) + tj[1].sc(ko);
    let my_j = ti[1].sc(ko) + tj[1].sc(kd);
    let axial = (l - T::c(length_m)).sc(c.axial_n_m);
    let inv_l = T::c(1.0) / l;
    let shear_y = -(mz_i + mz_j) * inv_l;
    let shear_z = (my_i + my_j) * inv_l;
    let torsion = (tj[0] - ti[0]).sc(c.torsion_n_m_rad);
    // LocalLoads::action: the negative of the element nodal forces, to the world frame.
    let f_j = scl(frame.rotate([axial, shear_y, shear_z]), -1.0);
    let m_i = scl(frame.rotate([-torsion, my_i, mz_i]), -1.0);
    let m_j = scl(frame.rotate([torsion, my_j, mz_j]), -1.0);
    [scl(f_j, -1.0), m_i, f_j, m_j]
}

/// 12x12 Jacobian d(loads)/d(dx_i, dphi_i, dx_j, dphi_j) of a bond at a state, with the
/// rotations perturbed by spatial (world-frame) rotation increments, q -> exp(dphi) q.
/// Row-major: `jac[r][c]`, rows as [`BondLoads`] flattened.
pub fn bond_jacobian(g: &BondGeometry, c: &BeamCoefficients) -> [[f64; 12]; 12] {
    type D = Dual<12>;
    let pos = |x: &Vector3<f64>, k0: usize| -> V3<D> {
        [D::var(x.x, k0), D::var(x.y, k0 + 1), D::var(x.z, k0 + 2)]
    };
    // exp(dphi) to first order: (1, dphi / 2).
    let rot = |q: &UnitQuaternion<f64>, k0: usize| -> Q<D> {
        let h = |k: usize| D::var(0.0, k).sc(0.5);
        Q {
            w: D::c(1.0),
            v: [h(k0), h(k0 + 1), h(k0 + 2)],
        }
        .mul(&Q::c(q))
    };
    let loads = bond_loads(
        pos(&g.x_i, 0),
        pos(&g.x_j, 6),
        &rot(&g.q_i, 3),
        &rot(&g.q_j, 9),
        &g.attach_i,
        &g.attach_j,
        g.length_m,
        c,
    );
    flatten(&loads)
}

#[inline(always)]
fn flatten<const N: usize, const M: usize>(loads: &[V3<Dual<N>>; M]) -> [[f64; N]; 12] {
    let mut jac = [[0.0; N]; 12];
    for (b, v) in loads.iter().enumerate() {
        for (k, x) in v.iter().enumerate() {
            jac[3 * b + k] = x.d;
        }
    }
    jac
}

/// One Mindlin spring evaluation as `ContactPair::evaluate` with `beta = 0`: the trial
/// history from the committed one `history`, rotated into the tangent plane of `normal`,
/// plus the tangential part of the contact-point displacement increment `ds`; Coulomb return
/// mapping. Returns (normal force, tangential force on body 2, rolling torque on body 2).
fn spring<T: Re>(
    pair: &ContactPair,
    overlap: T,
    n: V3<T>,
    ds: V3<T>,
    dw: V3<T>,
    history: &Vector3<f64>,
) -> (T, V3<T>, V3<T>) {
    let sq_r_delta = (overlap.sc(pair.r_star_m)).sqrt();
    // Hertz normal force 4/3 E* sqrt(R*) delta^(3/2) = 4/3 E* delta sqrt(R* delta).
    let f_n = (overlap * sq_r_delta).sc(4.0 / 3.0 * pair.e_star_pa);
    let s_t = sq_r_delta.sc(8.0 * pair.g_star_pa);
    let hc = vc::<T>(history);
    let h_norm = history.norm();
    let mut h = sub(hc, mul(n, dot(hc, n)));
    let hp = norm_or_zero(h);
    if hp.v() > 0.0 {
        h = mul(h, T::c(h_norm) / hp);
    }
    let ds_t = sub(ds, mul(n, dot(ds, n)));
    h = add(h, ds_t);
    let mut f_t = scl(mul(h, s_t), -1.0);
    let limit = f_n.sc(pair.friction);
    let ft_norm = norm_or_zero(f_t);
    if ft_norm.v() > limit.v() {
        f_t = if ft_norm.v() > 0.0 {
            mul(f_t, limit / ft_norm)
        } else {
            [T::c(0.0); 3]
        };
    }
    let mut rolling = [T::c(0.0); 3];
    if pair.rolling_friction > 0.0 {
        let w = sub(dw, mul(n, dot(dw, n)));
        let wn = norm_or_zero(w);
        if wn.v() > 1e-12 {
            rolling = mul(w, -(f_n.sc(pair.rolling_friction * pair.r_star_m) / wn));
        }
    }
    (f_n, f_t, rolling)
}

/// |a|, and a zero (no derivative) for a = 0 where the norm is not differentiable.
fn norm_or_zero<T: Re>(a: V3<T>) -> T {
    if dot(a, a).v() > 0.0 {
        norm(a)
    } else {
        T::c(0.0)
    }
}

/// Loads of a particle-particle contact on (i, j): force on i, torque on i, force on j,
/// torque on j. Positions are the committed ones plus the trial increments `dx`, rotations
/// the trial rotation increments `theta`; `h_s` the increment's duration (it scales the
/// relative angular velocity of the rolling model only).
#[allow(clippy::too_many_arguments)]
pub fn particle_contact_loads<T: Re>(
    pair: &ContactPair,
    x_i: V3<T>,
    x_j: V3<T>,
    dx_i: V3<T>,
    dx_j: V3<T>,
    theta_i: V3<T>,
    theta_j: V3<T>,
    r_i: f64,
    r_j: f64,
    history: &Vector3<f64>,
    h_s: f64,
) -> BondLoads<T> {
    let d = sub(x_j, x_i);
    let dist = norm(d);
    let overlap = T::c(r_i + r_j) - dist;
    let n = mul(d, T::c(1.0) / dist);
    // World::particle_contact: v_rel = (v_j + w_j x (-n r_j)) - (v_i + w_i x (n r_i)).
    let ds = sub(
        add(dx_j, cross(theta_j, scl(n, -r_j))),
        add(dx_i, cross(theta_i, scl(n, r_i))),
    );
    let dw = scl(sub(theta_j, theta_i), 1.0 / h_s);
    let (f_n, f_t, rolling) = spring(pair, overlap, n, ds, dw, history);
    let f_j = add(mul(n, f_n), f_t);
    let t_j = add(cross(scl(n, -r_j), f_t), rolling);
    let t_i = sub(cross(scl(n, r_i), scl(f_t, -1.0)), rolling);
    [scl(f_j, -1.0), t_i, f_j, t_j]
}

/// Jacobian (12x12) of [`particle_contact_loads`] w.r.t. (dx_i, theta_i, dx_j, theta_j).
#[allow(clippy::too_many_arguments)]
pub fn particle_contact_jacobian(
    pair: &ContactPair,
    x_i: &Vector3<f64>,
    x_j: &Vector3<f64>,
    dx_i: &Vector3<f64>,
    dx_j: &Vector3<f64>,
    theta_i: &Vector3<f64>,
    theta_j: &Vector3<f64>,
    r_i: f64,
    r_j: f64,
    history: &Vector3<f64>,
    h_s: f64,
) -> [[f64; 12]; 12] {
    type D = Dual<12>;
    let var = |x: &Vector3<f64>, k0: usize| -> V3<D> {
        [D::var(x.x, k0), D::var(x.y, k0 + 1), D::var(x.z, k0 + 2)]
    };
    // Positions x = x_c + dx: the same derivative as dx.
    let loads = particle_contact_loads(
        pair,
        var(x_i, 0),
        var(x_j, 6),
        var(dx_i, 0),
        var(dx_j, 6),
        var(theta_i, 3),
        var(theta_j, 9),
        r_i,
        r_j,
        history,
        h_s,
    );
    flatten(&loads)
}

/// Loads of a particle-platen contact on the particle: force, torque. `normal` from the
/// platen to the particle (+z bottom, -z top), `plane_z_m` the platen surface, `dplaten`
/// the platen's displacement increment.
#[allow(clippy::too_many_arguments)]
pub fn platen_contact_loads<T: Re>(
    pair: &ContactPair,
    x: V3<T>,
    dx: V3<T>,
    theta: V3<T>,
    r: f64,
    normal_z: f64,
    plane_z_m: f64,
    dplaten: &Vector3<f64>,
    history: &Vector3<f64>,
    h_s: f64,
) -> [V3<T>; 2] {
    // Overlap: bottom (n = +z) plane - (z - r); top (n = -z) (z + r) - plane.
    let overlap = if normal_z > 0.0 {
        T::c(plane_z_m + r) - x[2]
    } else {
        x[2] + T::c(r - plane_z_m)
    };
    let n = [T::c(0.0), T::c(0.0), T::c(normal_z)];
    let ds = sub(add(dx, cross(theta, scl(n, -r))), vc(dplaten));
    let dw = scl(theta, 1.0 / h_s);
    let (f_n, f_t, rolling) = spring(pair, overlap, n, ds, dw, history);
    let f = add(mul(n, f_n), f_t);
    let t = add(cross(scl(n, -r), f_t), rolling);
    [f, t]
}

/// Jacobian (6x6) of [`platen_contact_loads`] w.r.t. (dx, theta).
#[allow(clippy::too_many_arguments)]
pub fn platen_contact_jacobian(
    pair: &ContactPair,
    x: &Vector3<f64>,
    dx: &Vector3<f64>,
    theta: &Vector3<f64>,
    r: f64,
    normal_z: f64,
    plane_z_m: f64,
    dplaten: &Vector3<f64>,
    history: &Vector3<f64>,
    h_s: f64,
) -> [[f64; 6]; 6] {
    type D = Dual<6>;
    let var = |x: &Vector3<f64>, k0: usize| -> V3<D> {
        [D::var(x.x, k0), D::var(x.y, k0 + 1), D::var(x.z, k0 + 2)]
    };
    let [f, t] = platen_contact_loads(
        pair,
        var(x, 0),
        var(dx, 0),
        var(theta, 3),
        r,
        normal_z,
        plane_z_m,
        dplaten,
        history,
        h_s,
    );
    let mut jac = [[0.0; 6]; 6];
    for k in 0..3 {
        jac[k] = f[k].d;
        jac[3 + k] = t[k].d;
    }
    jac
}

/// The left Jacobian of SO(3): exp(theta + d) = exp(J_l(theta) d) exp(theta) to first
/// order. J_l = I + (1 - cos t)/t^2 K + (t - sin t)/t^3 K^2 with K = [theta]x, t = |theta|.
pub fn left_jacobian(theta: &Vector3<f64>) -> nalgebra::Matrix3<f64> {
    let t2 = theta.norm_squared();
    let (a, b) = if t2 < 1e-6 {
        // Series: a = 1/2 - t^2/24 + t^4/720, b = 1/6 - t^2/120 + t^4/5040.
        (
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
        )
    } else {
        let t = t2.sqrt();
        ((1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    };
    let k = theta.cross_matrix();
    nalgebra::Matrix3::identity() + k * a + k * k * b
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::bond::{self, BeamSection};

    fn coefficients() -> BeamCoefficients {
        BeamSection {
            length_m: 4.25e-3,
            radius_m: 1.3e-3,
            youngs_modulus_pa: 136e6,
            shear_modulus_pa: 136e6 / 2.8,
            shear_coefficient: 0.9,
        }
        .coefficients()
    }

    /// The f64 transcription equals the model's bond law to round-off for a deformed,
    /// finitely rotated bond (a change of the law that is not mirrored here fails).
    #[test]
    fn bond_transcription_matches_the_model() {
        let c = coefficients();
        let l = 4.25e-3;
        let x_i = Vector3::new(1e-4, -2e-4, 3e-4);
        let x_j = Vector3::new(3.1e-3, 2.4e-3, 1.2e-3);
        let a_i = bond::reference_frame(&Vector3::new(0.6, 0.7, 0.2).normalize());
        let a_j = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.2, 0.1)) * a_i;
        let q_i = UnitQuaternion::from_scaled_axis(Vector3::new(0.9, 0.4, -1.3));
        let q_j = UnitQuaternion::from_scaled_axis(Vector3::new(0.8, 0.5, -1.2));
        let d = bond::deformation(&bond::BondGeometry {
            x_i,
            x_j,
            q_i,
            q_j,
            attach_i: a_i,
            attach_j: a_j,
            length_m: l,
        });
        let act = c.local_loads(&d).action(&d.frame);
        let got = bond_loads::<f64>(
            vc(&x_i),
            vc(&x_j),
            &Q::c(&q_i),
            &Q::c(&q_j),
            &a_i,
            &a_j,
            l,
            &c,
        );
        let expect = [
            -act.force_on_j_n,
            act.moment_on_i_n_m,
            act.force_on_j_n,
            act.moment_on_j_n_m,
        ];
        let scale = act.force_on_j_n.norm();
        for b in 0..4 {
            for k in 0..3 {
                let s = if b % 2 == 1 { scale * l } else { scale };
                assert!(
                    (got[b][k] - expect[b][k]).abs() < 1e-12 * s,
                    "{b} {k}: {} vs {}",
                    got[b][k],
                    expect[b][k]
                );
            }
        }
    }

    /// The f64 transcription of the spring equals `ContactPair::evaluate` with beta = 0, for
    /// a sticking and a sliding increment with a committed history out of the tangent plane.
    #[test]
    fn spring_transcription_matches_the_model() {
        let pair = ContactPair {
            e_star_pa: 6e8,
            g_star_pa: 2.5e8,
            r_star_m: 1e-3,
            m_star_kg: 1e-5,
            beta: 0.0,
            friction: 0.3,
            rolling_friction: 0.05,
        };
        let n = Vector3::new(0.2, -0.3, 0.9).normalize();
        let history = Vector3::new(1e-7, 2e-7, -0.5e-7);
        for (ds, dw) in [
            (
                Vector3::new(1e-8, -2e-8, 3e-8),
                Vector3::new(1e-3, 0.0, 2e-3),
            ),
            (
                Vector3::new(4e-6, -2e-6, 1e-6),
                Vector3::new(0.0, -1e-3, 0.0),
            ),
        ] {
            let h_s = 1e-3;
            let overlap = 2e-6;
            let mut h = history;
            let f = pair.evaluate(overlap, &n, &(ds / h_s), &(dw / h_s), &mut h, h_s);
            let (f_n, f_t, rolling) =
                spring::<f64>(&pair, overlap, vc(&n), vc(&ds), vc(&(dw / h_s)), &history);
            assert!((f_n - f.normal_n).abs() < 1e-13 * f.normal_n);
            for k in 0..3 {
                assert!((f_t[k] - f.tangential_on_2_n[k]).abs() < 1e-13 * f.normal_n);
                assert!(
                    (rolling[k] - f.rolling_torque_on_2_n_m[k]).abs()
                        < 1e-13 * f.normal_n * pair.r_star_m
                );
            }
        }
    }

    /// J_l by finite differences of the exponential map.
    #[test]
    fn left_jacobian_is_the_derivative_of_exp() {
        for theta in [
            Vector3::new(1e-5, -2e-5, 3e-5),
            Vector3::new(0.3, -0.8, 1.1),
        ] {
            let jl = left_jacobian(&theta);
            let q = UnitQuaternion::from_scaled_axis(theta);
            for k in 0..3 {
                let e = 1e-7;
                let dp = UnitQuaternion::from_scaled_axis(theta + Vector3::ith(k, e));
                let dm = UnitQuaternion::from_scaled_axis(theta - Vector3::ith(k, e));
                // spatial increment: (dp q^-1) - (dm q^-1), as rotation vectors / (2e)
                let wp = (dp * q.inverse()).scaled_axis();
                let wm = (dm * q.inverse()).scaled_axis();
                let col = (wp - wm) / (2.0 * e);
                assert!(
                    (col - jl.column(k)).norm() < 1e-7,
                    "{k}: {col} vs {}",
                    jl.column(k)
                );
            }
        }
    }
}
