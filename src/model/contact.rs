//! Hertz-Mindlin (no slip) contacts with Coulomb friction, restitution damping and optional
//! rolling friction (SPEC.md section 3), composed of separate normal, tangential, damping and
//! rolling parts.
//!
//! Owns: the contact force law for one contact and its tangential history. Does not know
//! which bodies touch (see [`super::neighbor`] and [`super::world`]).

use nalgebra::Vector3;

/// Effective properties of a contact pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactPair {
    /// Effective Young's modulus E*, 1/E* = (1-nu1^2)/E1 + (1-nu2^2)/E2 (Pa).
    pub e_star_pa: f64,
    /// Effective shear modulus G*, 1/G* = (2-nu1)/G1 + (2-nu2)/G2 (Pa).
    pub g_star_pa: f64,
    /// Effective radius R*, 1/R* = 1/R1 + 1/R2 (m).
    pub r_star_m: f64,
    /// Effective mass m*, 1/m* = 1/m1 + 1/m2 (kg).
    pub m_star_kg: f64,
    /// Damping ratio beta = ln e / sqrt(ln^2 e + pi^2) (1, <= 0).
    pub beta: f64,
    /// Coulomb friction coefficient (1).
    pub friction: f64,
    /// Rolling friction coefficient (1).
    pub rolling_friction: f64,
}

/// Effective modulus of two elastic bodies (Pa): 1/E* = (1-nu1^2)/E1 + (1-nu2^2)/E2.
pub fn effective_youngs(e1: f64, nu1: f64, e2: f64, nu2: f64) -> f64 {
    1.0 / ((1.0 - nu1 * nu1) / e1 + (1.0 - nu2 * nu2) / e2)
}

/// Effective shear modulus (Pa): 1/G* = (2-nu1)/G1 + (2-nu2)/G2.
pub fn effective_shear(g1: f64, nu1: f64, g2: f64, nu2: f64) -> f64 {
    1.0 / ((2.0 - nu1) / g1 + (2.0 - nu2) / g2)
}

/// Harmonic combination 1/(1/a + 1/b); an infinite argument drops out (a platen).
pub fn harmonic(a: f64, b: f64) -> f64 {
    1.0 / (1.0 / a + 1.0 / b)
}

/// Damping ratio from a coefficient of restitution (Hertz-Mindlin with damping as in common
/// commercial DEM): beta = ln e / sqrt(ln^2 e + pi^2).
pub fn damping_ratio(restitution: f64) -> f64 {
    let ln_e = restitution.ln();
    ln_e / (ln_e * ln_e + std::f64::consts::PI.powi(2)).sqrt()
}

/// Force of one contact on body 2 (body 1 takes the opposite), and its rolling torque.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactForce {
    /// Normal force on body 2 along the normal (N): positive repulsive; slightly negative
    /// only near the end of a damped impact, while the dashpot pulls.
    pub normal_n: f64,
    /// Total force on body 2 (N).
    pub force_on_2_n: Vector3<f64>,
    /// Tangential part of the force on body 2 (N).
    pub tangential_on_2_n: Vector3<f64>,
    /// Rolling-resistance torque on body 2 (N m); body 1 takes the opposite.
    pub rolling_torque_on_2_n_m: Vector3<f64>,
}

impl ContactPair {
    /// Hertz normal force F_n = 4/3 E* sqrt(R*) delta^(3/2) (N).
    pub fn hertz_normal_n(&self, overlap_m: f64) -> f64 {
        self.hertz_from_root(overlap_m, self.contact_root_m(overlap_m))
    }

    /// sqrt(R* delta) (m), the radius of the Hertz contact area, shared by the force and
    /// both stiffnesses (one square root per contact instead of a power and three roots).
    fn contact_root_m(&self, overlap_m: f64) -> f64 {
        (self.r_star_m * overlap_m).sqrt()
    }

    /// Hertz normal force 4/3 E* sqrt(R* delta) delta (N) from `root` = sqrt(R* delta).
    fn hertz_from_root(&self, overlap_m: f64, root_m: f64) -> f64 {
        4.0 / 3.0 * self.e_star_pa * root_m * overlap_m
    }

    /// Hertz normal stiffness S_n = 2 E* sqrt(R* delta) (N/m).
    pub fn normal_stiffness_n_m(&self, overlap_m: f64) -> f64 {
        2.0 * self.e_star_pa * self.contact_root_m(overlap_m)
    }

    /// Mindlin tangential stiffness S_t = 8 G* sqrt(R* delta) (N/m).
    pub fn tangential_stiffness_n_m(&self, overlap_m: f64) -> f64 {
        8.0 * self.g_star_pa * self.contact_root_m(overlap_m)
    }

    /// Dashpot coefficient 2 sqrt(5/6) |beta| sqrt(S m*) (N s/m) for stiffness `s`.
    pub fn dashpot_n_s_m(&self, stiffness_n_m: f64) -> f64 {
        2.0 * (5.0f64 / 6.0).sqrt() * self.beta.abs() * (stiffness_n_m * self.m_star_kg).sqrt()
    }

    /// Hertz elastic energy (J) at an overlap: 8/15 E* sqrt(R*) delta^(5/2).
    pub fn hertz_energy_j(&self, overlap_m: f64) -> f64 {
        8.0 / 15.0 * self.e_star_pa * self.r_star_m.sqrt() * overlap_m.powf(2.5)
    }

    /// Evaluates the contact. `normal` is the unit normal from body 1 to body 2, `v_rel` the
    /// velocity of body 2's contact point relative to body 1's (m/s), `w_rel` the relative
    /// angular velocity w2 - w1 (rad/s), `history` the accumulated tangential displacement
    /// (m), updated in place, over a step `dt_s`.
    pub fn evaluate(
        &self,
        overlap_m: f64,
        normal: &Vector3<f64>,
        v_rel: &Vector3<f64>,
        w_rel: &Vector3<f64>,
        history: &mut Vector3<f64>,
        dt_s: f64,
    ) -> ContactForce {
        let root = self.contact_root_m(overlap_m);
        // Hertz normal and Mindlin tangential stiffnesses (SPEC.md section 3), as in
        // `normal_stiffness_n_m` and `tangential_stiffness_n_m`.
        let s_n = 2.0 * self.e_star_pa * root;
        let s_t = 8.0 * self.g_star_pa * root;
        let v_n = v_rel.dot(normal);
        let v_t = v_rel - normal * v_n;
        // Normal part: Hertz spring plus dashpot against the normal relative velocity. Not
        // clipped at zero: near the end of a damped impact the dashpot pulls briefly while
        // the bodies separate (as in LIGGGHTS with limitForce off). The 2 sqrt(5/6) dashpot
        // reproduces the set restitution only so; clipped, e = 0.5 would give 0.550.
        let f_n = self.hertz_from_root(overlap_m, root) - self.dashpot_n_s_m(s_n) * v_n;
        // Friction and rolling resistance scale with the compressive part only.
        let f_press = f_n.max(0.0);
        // Tangential part: keep the history in the current tangent plane (same magnitude),
        // then add this step's tangential displacement.
        let h_norm = history.norm();
        let mut h = *history - normal * history.dot(normal);
        let hp = h.norm();
        if hp > 0.0 {
            h *= h_norm / hp;
        }
        h += v_t * dt_s;
        let eta_t = self.dashpot_n_s_m(s_t);
        let mut f_t = -(h * s_t) - v_t * eta_t;
        // Coulomb limit: when sliding, rescale the spring so that |F_t| = mu F_n.
        let limit = self.friction * f_press;
        let ft_norm = f_t.norm();
        if ft_norm > limit {
            f_t *= if ft_norm > 0.0 { limit / ft_norm } else { 0.0 };
            h = if s_t > 0.0 {
                -(f_t + v_t * eta_t) / s_t
            } else {
                Vector3::zeros()
            };
        }
        *history = h;
        // Rolling friction, constant directional torque model: -mu_r R* F_n w/|w|.
        let mut rolling = Vector3::zeros();
        if self.rolling_friction > 0.0 {
            let w = w_rel - normal * w_rel.dot(normal);
            let wn = w.norm();
            if wn > 1e-12 {
                rolling = -w * (self.rolling_friction * self.r_star_m * f_press / wn);
            }
        }
        ContactForce {
            normal_n: f_n,
            force_on_2_n: normal * f_n + f_t,
            tangential_on_2_n: f_t,
            rolling_torque_on_2_n_m: rolling,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair() -> ContactPair {
        ContactPair {
            e_star_pa: 1e9,
            g_star_pa: 4e8,
            r_star_m: 1e-3,
            m_star_kg: 1e-5,
            beta: damping_ratio(0.9),
            friction: 0.3,
            rolling_friction: 0.0,
        }
    }

    #[test]
    fn hertz_formulas() {
        let p = pair();
        let d = 1e-5;
        let f = p.hertz_normal_n(d);
        assert!((f - 4.0 / 3.0 * 1e9 * (1e-3f64).sqrt() * d.powf(1.5)).abs() < 1e-12 * f);
        // Stiffness is dF/d(delta).
        let fd =
            (p.hertz_normal_n(d * (1.0 + 1e-6)) - p.hertz_normal_n(d * (1.0 - 1e-6))) / (2e-6 * d);
        assert!((fd - p.normal_stiffness_n_m(d)).abs() < 1e-6 * fd);
        assert!((damping_ratio(1.0)).abs() < 1e-15);
        assert!(damping_ratio(0.9) < 0.0);
        assert!((effective_youngs(1.1e9, 0.3, 182e9, 0.3) - 1.2015e9).abs() < 1e6);
    }

    #[test]
    fn repulsive_and_friction_capped() {
        let p = pair();
        let n = Vector3::z();
        let mut h = Vector3::zeros();
        // Body 2 slides along +x fast: friction on 2 is along -x and capped at mu F_n.
        let f = p.evaluate(
            1e-5,
            &n,
            &Vector3::new(1.0, 0.0, 0.0),
            &Vector3::zeros(),
            &mut h,
            1e-3,
        );
        assert!(f.force_on_2_n.z > 0.0);
        assert!(f.tangential_on_2_n.x < 0.0);
        assert!((f.tangential_on_2_n.norm() - 0.3 * f.normal_n).abs() < 1e-9 * f.normal_n);
        // Small slow tangential displacement sticks: spring force = -S_t h.
        let mut h = Vector3::new(1e-9, 0.0, 0.0);
        let f = p.evaluate(1e-5, &n, &Vector3::zeros(), &Vector3::zeros(), &mut h, 1e-6);
        assert!((f.tangential_on_2_n.x + p.tangential_stiffness_n_m(1e-5) * 1e-9).abs() < 1e-12);
    }

    /// Constant directional torque: magnitude mu_r R* F_n, against the relative rolling.
    #[test]
    fn rolling_friction_opposes_rolling() {
        let p = ContactPair {
            rolling_friction: 0.1,
            ..pair()
        };
        let n = Vector3::z();
        let mut h = Vector3::zeros();
        let w = Vector3::new(0.0, 3.0, 0.0);
        let f = p.evaluate(1e-5, &n, &Vector3::zeros(), &w, &mut h, 1e-6);
        let expect = 0.1 * p.r_star_m * f.normal_n;
        assert!(
            (f.rolling_torque_on_2_n_m + Vector3::new(0.0, expect, 0.0)).norm() < 1e-12 * expect
        );
        // Spin about the normal is not rolling.
        let f = p.evaluate(
            1e-5,
            &n,
            &Vector3::zeros(),
            &Vector3::new(0.0, 0.0, 3.0),
            &mut h,
            1e-6,
        );
        assert_eq!(f.rolling_torque_on_2_n_m, Vector3::zeros());
        // Off by default.
        let f = pair().evaluate(1e-5, &n, &Vector3::zeros(), &w, &mut h, 1e-6);
        assert_eq!(f.rolling_torque_on_2_n_m, Vector3::zeros());
    }

    /// A head-on collision with the dashpot returns the requested restitution, within 0.005
    /// (the 1e-9 s step resolves the contact in about 2e4 steps). Catches a dashpot without
    /// its sqrt(5/6) (e = 0.9 -> 0.891, 0.5 -> 0.466) and a normal force clipped at zero
    /// (0.5 -> 0.55).
    #[test]
    fn restitution_is_reproduced() {
        for e in [0.9, 0.5] {
            let p = ContactPair {
                beta: damping_ratio(e),
                ..pair()
            };
            let n = Vector3::z();
            // Body 2 approaches a fixed body 1 (m* = m2) at 0.1 m/s.
            let m = p.m_star_kg;
            let (mut x, mut v) = (0.0f64, -0.1f64);
            let dt = 1e-9;
            let mut h = Vector3::zeros();
            loop {
                let overlap = -x;
                let f = if overlap > 0.0 {
                    p.evaluate(
                        overlap,
                        &n,
                        &Vector3::new(0.0, 0.0, v),
                        &Vector3::zeros(),
                        &mut h,
                        dt,
                    )
                    .force_on_2_n
                    .z
                } else {
                    0.0
                };
                v += f / m * dt;
                x += v * dt;
                if x > 0.0 && v > 0.0 {
                    break;
                }
            }
            let got = v / 0.1;
            assert!((got - e).abs() < 0.005, "set {e}, restitution {got}");
        }
    }
}
