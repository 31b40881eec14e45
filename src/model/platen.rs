//! The two rigid platens normal to z: the bottom one fixed, the top one at a prescribed
//! displacement u(t) >= 0 (positive down) measured from where it first touches the highest
//! particle. Owns their positions, the platen-particle tangential histories and the
//! reaction forces of the last force evaluation.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// How the top platen moves during one `advance` of duration D, starting from displacement
/// u0 at local time tau = 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum PlatenPath {
    /// Linear ramp from u0 to `displacement_m` over the step: reaches it at tau = D.
    LinearTo {
        /// Displacement at the end of the step (m).
        displacement_m: f64,
    },
    /// Second-order Taylor path of the FMI input derivatives, made continuous: the host's
    /// polynomial p(tau) = u + v tau + a tau^2 / 2 (u = the input set for the start of the
    /// step) plus the offset between the platen's current displacement u0 and u, fading out
    /// linearly over the step: u(tau) = p(tau) + (u0 - u)(1 - tau / D). It starts where the
    /// platen is (no jump when the host's u differs from u0) and ends at p(D), where the
    /// host expects the input at the end of the step.
    Taylor {
        /// The host's displacement at tau = 0, u (m).
        displacement_m: f64,
        /// First derivative (m/s).
        velocity_m_s: f64,
        /// Second derivative (m/s^2).
        acceleration_m_s2: f64,
    },
}

impl PlatenPath {
    /// Displacement (m) and velocity (m/s) at local time `tau_s` of a step of `duration_s`
    /// that started at displacement `u0_m`.
    pub fn at(&self, u0_m: f64, tau_s: f64, duration_s: f64) -> (f64, f64) {
        match *self {
            PlatenPath::LinearTo { displacement_m } => {
                let v = (displacement_m - u0_m) / duration_s;
                let u = if tau_s >= duration_s {
                    displacement_m
                } else {
                    u0_m + v * tau_s
                };
                (u, v)
            }
            PlatenPath::Taylor {
                displacement_m,
                velocity_m_s,
                acceleration_m_s2,
            } => {
                let offset = u0_m - displacement_m;
                let taylor = |tau: f64| {
                    displacement_m + velocity_m_s * tau + 0.5 * acceleration_m_s2 * tau * tau
                };
                let u = if tau_s >= duration_s {
                    taylor(duration_s)
                } else {
                    taylor(tau_s) + offset * (1.0 - tau_s / duration_s)
                };
                (
                    u,
                    velocity_m_s + acceleration_m_s2 * tau_s - offset / duration_s,
                )
            }
        }
    }

    /// The largest platen speed |du/dtau| anywhere on the path over a step of `duration_s`
    /// from `u0_m` (m/s). Both paths have a speed linear in tau (constant for the ramp), so
    /// its largest magnitude is at one of the two ends.
    pub fn max_speed_m_s(&self, u0_m: f64, duration_s: f64) -> f64 {
        let (_, v0) = self.at(u0_m, 0.0, duration_s);
        let (_, v1) = self.at(u0_m, duration_s, duration_s);
        v0.abs().max(v1.abs())
    }

    /// The displacement at the end of a step of `duration_s` (m).
    pub fn end(&self, u0_m: f64, duration_s: f64) -> f64 {
        self.at(u0_m, duration_s, duration_s).0
    }
}

/// Platen state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Platens {
    /// z of the bottom platen surface (m).
    pub bottom_z_m: f64,
    /// z of the top platen surface at u = 0 (m).
    pub top_z0_m: f64,
    /// Current top platen displacement u (m), positive down.
    pub displacement_m: f64,
    /// Current top platen velocity du/dt (m/s), positive down.
    pub velocity_m_s: f64,
    /// Tangential history per particle with the bottom platen (m).
    pub bottom_history_m: Vec<Vector3<f64>>,
    /// Tangential history per particle with the top platen (m).
    pub top_history_m: Vec<Vector3<f64>>,
    /// False when the platens are switched off (free-flight tests).
    pub enabled: bool,
    /// Force of the particles on the top platen, +z = compression (N).
    pub top_reaction_n: f64,
    /// Force of the particles on the bottom platen, -z = compression, reported positive in
    /// compression (N).
    pub bottom_reaction_n: f64,
}

impl Platens {
    /// Platens touching the lowest and highest particle surfaces.
    pub fn touching(positions: &[Vector3<f64>], radii: &[f64]) -> Self {
        let bottom = positions
            .iter()
            .zip(radii)
            .map(|(p, r)| p.z - r)
            .fold(f64::INFINITY, f64::min);
        let top = positions
            .iter()
            .zip(radii)
            .map(|(p, r)| p.z + r)
            .fold(f64::NEG_INFINITY, f64::max);
        Self {
            bottom_z_m: bottom,
            top_z0_m: top,
            displacement_m: 0.0,
            velocity_m_s: 0.0,
            enabled: true,
            bottom_history_m: vec![Vector3::zeros(); positions.len()],
            top_history_m: vec![Vector3::zeros(); positions.len()],
            top_reaction_n: 0.0,
            bottom_reaction_n: 0.0,
        }
    }

    /// z of the top platen surface now (m).
    pub fn top_z_m(&self) -> f64 {
        self.top_z0_m - self.displacement_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_path_reaches_target() {
        let p = PlatenPath::LinearTo {
            displacement_m: 1e-3,
        };
        assert_eq!(p.end(0.5e-3, 0.1), 1e-3);
        let (u, v) = p.at(0.5e-3, 0.05, 0.1);
        assert!((u - 0.75e-3).abs() < 1e-15 && (v - 5e-3).abs() < 1e-15);
        let t = PlatenPath::Taylor {
            displacement_m: 1e-3,
            velocity_m_s: 2e-3,
            acceleration_m_s2: 4e-3,
        };
        // The platen where the host says it is (u0 = u): the plain Taylor polynomial.
        let (u, v) = t.at(1e-3, 0.5, 1.0);
        assert!((u - (1e-3 + 1e-3 + 0.5e-3)).abs() < 1e-15 && (v - 4e-3).abs() < 1e-15);
    }

    /// A Taylor path (u = 22 um, v = 3 mm/s, a = -4 m/s^2) from a platen at u0 = 20 um,
    /// over D = 1 ms.
    fn probe() -> (PlatenPath, f64, f64) {
        let p = PlatenPath::Taylor {
            displacement_m: 22e-6,
            velocity_m_s: 3e-3,
            acceleration_m_s2: -4.0,
        };
        (p, 20e-6, 1e-3)
    }

    #[test]
    fn taylor_path_is_continuous_from_the_current_position() {
        let (p, u0, d) = probe();
        // Starts where the platen is, not at the host's 22 um.
        assert_eq!(p.at(u0, 0.0, d).0, u0);
        // Ends at the host's polynomial: 22e-6 + 3e-3 * 1e-3 - 0.5 * 4 * 1e-6 = 23e-6 m.
        assert!((p.end(u0, d) - 23e-6).abs() < 1e-18, "{}", p.end(u0, d));
        // Continuous everywhere: a sub-step of 1/1000 of the step moves it by at most
        // max speed x sub-step (mean value theorem), with 1e-15 m of round-off.
        let vmax = p.max_speed_m_s(u0, d);
        let n = 1000;
        for k in 0..n {
            let (a, b) = (k as f64 * d / n as f64, (k + 1) as f64 * d / n as f64);
            let du = (p.at(u0, b, d).0 - p.at(u0, a, d).0).abs();
            assert!(du <= vmax * (b - a) + 1e-15, "sub-step {k}: {du:e} m");
        }
    }

    #[test]
    fn taylor_velocity_is_the_derivative_of_the_path() {
        let (p, u0, d) = probe();
        // Closed form: v(tau) = 3e-3 - 4 tau - (20e-6 - 22e-6) / 1e-3 = 5e-3 - 4 tau (m/s).
        for tau in [0.0, 0.25e-3, 0.5e-3, 1e-3] {
            assert!((p.at(u0, tau, d).1 - (5e-3 - 4.0 * tau)).abs() < 1e-15);
        }
        // Central difference of u at tau = 0.4 ms, step 1 us: exact for a quadratic up to
        // round-off (1e-20 m / 2e-6 s = 5e-15 m/s).
        let (t, e) = (0.4e-3, 1e-6);
        let fd = (p.at(u0, t + e, d).0 - p.at(u0, t - e, d).0) / (2.0 * e);
        assert!((fd - (5e-3 - 4.0 * t)).abs() < 1e-9, "{fd}");
    }

    #[test]
    fn max_speed_covers_the_whole_path() {
        // v(tau) = 5e-3 - 4 tau: 5e-3 m/s at the start, |5e-3 - 4e-3| = 1e-3 m/s at the end.
        let (p, u0, d) = probe();
        assert!((p.max_speed_m_s(u0, d) - 5e-3).abs() < 1e-15);
        // A path whose mean and end speeds are small but that reverses: v = 0.3 m/s at the
        // start, -0.3 m/s at the end (a = -600 m/s^2 over 1 ms), mean 0.
        let r = PlatenPath::Taylor {
            displacement_m: 0.0,
            velocity_m_s: 0.3,
            acceleration_m_s2: -600.0,
        };
        assert!((r.max_speed_m_s(0.0, 1e-3) - 0.3).abs() < 1e-12);
        // A ramp: its constant speed, (1e-3 - 0.5e-3) / 0.1 = 5e-3 m/s.
        let l = PlatenPath::LinearTo {
            displacement_m: 1e-3,
        };
        assert!((l.max_speed_m_s(0.5e-3, 0.1) - 5e-3).abs() < 1e-15);
    }
}
