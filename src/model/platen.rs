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
    /// The particles that can touch a platen until the next refresh, ascending
    /// ([`Self::refresh_candidates`]); derived, not state.
    #[serde(skip)]
    pub candidates: Vec<u32>,
    /// Top platen surface z at the last refresh (m).
    #[serde(skip)]
    candidates_top_z_m: f64,
    /// The particle count of the last refresh; 0 = never refreshed (a new or restored state).
    #[serde(skip)]
    candidates_for: usize,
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
            candidates: Vec::new(),
            candidates_top_z_m: f64::NAN,
            candidates_for: 0,
        }
    }

    /// Refreshes [`Self::candidates`], the particles that can touch a platen, when `force`
    /// is set (the neighbour list was rebuilt), when they were never built for this particle
    /// count, or when the top platen has come down by more than `reach_m` since the last
    /// refresh. The caller guarantees that no particle moves by more than `reach_m` between
    /// two forced refreshes (the neighbour list's skin: it is rebuilt when a particle moved
    /// half of it). A particle is a candidate when its gap to the bottom platen is below
    /// 1.5 reach (it moves at most one reach) or to the top one below 2.5 reach (it moves up
    /// to one reach, the platen down by up to one more); half a reach to spare. Histories of
    /// particles that stop being candidates are reset (they cannot be touching).
    pub fn refresh_candidates(
        &mut self,
        positions: &[Vector3<f64>],
        radii: &[f64],
        reach_m: f64,
        force: bool,
    ) {
        let top_z = self.top_z_m();
        let stale = force
            || self.candidates_for != positions.len()
            || self.candidates_top_z_m - top_z > reach_m;
        if !stale {
            return;
        }
        let old = std::mem::take(&mut self.candidates);
        let (bottom_z, bottom_reach, top_reach) = (self.bottom_z_m, 1.5 * reach_m, 2.5 * reach_m);
        self.candidates
            .extend((0..positions.len() as u32).filter(|&i| {
                let (z, r) = (positions[i as usize].z, radii[i as usize]);
                (z - r) - bottom_z < bottom_reach || top_z - (z + r) < top_reach
            }));
        // Old candidates not in the new list (both ascending) leave with zero histories.
        let mut k = 0;
        for &i in &old {
            while k < self.candidates.len() && self.candidates[k] < i {
                k += 1;
            }
            if (k == self.candidates.len() || self.candidates[k] != i)
                && (i as usize) < self.bottom_history_m.len()
            {
                self.bottom_history_m[i as usize] = Vector3::zeros();
                self.top_history_m[i as usize] = Vector3::zeros();
            }
        }
        self.candidates_top_z_m = top_z;
        self.candidates_for = positions.len();
    }

    /// z of the top platen surface now (m).
    pub fn top_z_m(&self) -> f64 {
        self.top_z0_m - self.displacement_m
    }

    /// Where the two platen surfaces are and how they move now.
    #[inline]
    pub fn planes(&self) -> PlatenPlanes {
        PlatenPlanes {
            bottom_z_m: self.bottom_z_m,
            top_z_m: self.top_z_m(),
            top_velocity_m_s: -Vector3::z() * self.velocity_m_s,
        }
    }

    /// The tangential histories of every particle with the platen on `side` (m).
    #[inline]
    pub fn history_m(&self, side: PlatenSide) -> &[Vector3<f64>] {
        match side {
            PlatenSide::Bottom => &self.bottom_history_m,
            PlatenSide::Top => &self.top_history_m,
        }
    }

    /// [`Self::history_m`], mutable.
    #[inline]
    pub fn history_m_mut(&mut self, side: PlatenSide) -> &mut [Vector3<f64>] {
        match side {
            PlatenSide::Bottom => &mut self.bottom_history_m,
            PlatenSide::Top => &mut self.top_history_m,
        }
    }
}

/// One of the two platens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlatenSide {
    /// The bottom platen (fixed), under the particles.
    Bottom = 0,
    /// The top platen (moving down by the prescribed displacement), over the particles.
    Top = 1,
}

impl PlatenSide {
    /// Both platens, bottom first: the order of every loop over them.
    pub const BOTH: [PlatenSide; 2] = [PlatenSide::Bottom, PlatenSide::Top];

    /// Unit normal from the platen (body 1 of its contacts) to the particles (body 2): +z
    /// for the bottom platen, -z for the top one.
    #[inline]
    pub fn normal(self) -> Vector3<f64> {
        match self {
            PlatenSide::Bottom => Vector3::z(),
            PlatenSide::Top => -Vector3::z(),
        }
    }
}

/// The two platen surfaces at one instant ([`Platens::planes`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlatenPlanes {
    /// z of the bottom platen surface (m).
    pub bottom_z_m: f64,
    /// z of the top platen surface (m).
    pub top_z_m: f64,
    /// Velocity of the top platen (m/s), -z while it moves down.
    pub top_velocity_m_s: Vector3<f64>,
}

impl PlatenPlanes {
    /// z of the surface of the platen on `side` (m).
    #[inline]
    pub fn surface_z_m(&self, side: PlatenSide) -> f64 {
        match side {
            PlatenSide::Bottom => self.bottom_z_m,
            PlatenSide::Top => self.top_z_m,
        }
    }

    /// Overlap (m) of a sphere of radius `r_m` centred at height `z_m` with the platen on
    /// `side`, positive when they touch.
    #[inline]
    pub fn overlap_m(&self, side: PlatenSide, z_m: f64, r_m: f64) -> f64 {
        match side {
            PlatenSide::Bottom => self.bottom_z_m - (z_m - r_m),
            PlatenSide::Top => (z_m + r_m) - self.top_z_m,
        }
    }

    /// Velocity of the platen on `side` (m/s); the bottom platen stands still.
    #[inline]
    pub fn velocity_m_s(&self, side: PlatenSide) -> Vector3<f64> {
        match side {
            PlatenSide::Bottom => Vector3::zeros(),
            PlatenSide::Top => self.top_velocity_m_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Candidates: the particles within 1.5 reach of the bottom platen or 2.5 reach of the
    /// top one; kept while the top platen comes down by at most one reach, refreshed after
    /// (catches a list never refreshed for the moving platen, or one without margin); a
    /// particle that leaves the list leaves with zero histories.
    #[test]
    fn platen_candidates_follow_the_platen_and_reset_leavers() {
        let r = 1.0;
        // Bottom particle touching the bottom platen (z - r = 0), middle one at z = 10,
        // top one touching the top platen (z + r = 20).
        let mut pos = vec![
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(0.0, 0.0, 10.0),
            Vector3::new(0.0, 0.0, 19.0),
        ];
        let radii = vec![r; 3];
        let mut p = Platens::touching(&pos, &radii);
        let reach = 0.1;
        p.refresh_candidates(&pos, &radii, reach, false);
        assert_eq!(p.candidates, vec![0, 2]);
        // The middle particle brought to a gap of 0.11 below the platen at u = 0.09: the
        // platen has come down by 0.09 <= reach, nothing forces a refresh, the list stays.
        p.displacement_m = 0.09;
        pos[1].z = 18.8;
        p.refresh_candidates(&pos, &radii, reach, false);
        assert_eq!(p.candidates, vec![0, 2]);
        // At u = 0.11 the platen has come down by more than one reach: refreshed, and the
        // middle particle (gap 19.89 - 19.8 = 0.09 < 2.5 reach) is in.
        p.displacement_m = 0.11;
        p.refresh_candidates(&pos, &radii, reach, false);
        assert_eq!(p.candidates, vec![0, 1, 2]);
        // The bottom particle lifted to a gap of 0.2 (>= 1.5 reach = 0.15) leaves at the
        // next forced refresh (a neighbour-list rebuild), with its histories reset.
        p.bottom_history_m[0] = Vector3::new(1e-6, 0.0, 0.0);
        p.top_history_m[0] = Vector3::new(0.0, 2e-6, 0.0);
        pos[0].z = 1.2;
        p.refresh_candidates(&pos, &radii, reach, true);
        assert_eq!(p.candidates, vec![1, 2]);
        assert_eq!(p.bottom_history_m[0], Vector3::zeros());
        assert_eq!(p.top_history_m[0], Vector3::zeros());
    }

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
