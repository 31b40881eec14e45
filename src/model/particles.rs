//! Particle state in structure-of-arrays layout, and the velocity Verlet half-steps.
//!
//! Owns: positions, velocities, orientations, angular velocities, mass properties, force and
//! torque accumulators, constraints. Does not compute forces.

use nalgebra::{UnitQuaternion, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// How a particle moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Constraint {
    /// Free: 6 degrees of freedom integrated from forces and torques.
    #[default]
    Free,
    /// Fixed in place, no rotation; its reaction is not counted on a platen.
    Fixed,
    /// Held by the bottom platen (fixed); the force it takes counts on the bottom platen.
    BottomPlaten,
    /// Held by the top platen (translates with it, no rotation); the force it takes counts
    /// on the top platen.
    TopPlaten,
}

/// Particle state, one entry per particle in each array.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Particles {
    /// Centre positions (m).
    pub position_m: Vec<Vector3<f64>>,
    /// Initial centre positions (m), for displacement output and constrained motion.
    pub initial_position_m: Vec<Vector3<f64>>,
    /// Velocities (m/s).
    pub velocity_m_s: Vec<Vector3<f64>>,
    /// Orientations (body to world).
    pub orientation: Vec<UnitQuaternion<f64>>,
    /// Angular velocities in the world frame (rad/s).
    pub angular_velocity_rad_s: Vec<Vector3<f64>>,
    /// Radii (m).
    pub radius_m: Vec<f64>,
    /// Masses (kg).
    pub mass_kg: Vec<f64>,
    /// Moments of inertia 2/5 m r^2 of the isotropic spheres (kg m^2).
    pub inertia_kg_m2: Vec<f64>,
    /// Force accumulators (N).
    pub force_n: Vec<Vector3<f64>>,
    /// Torque accumulators (N m).
    pub torque_n_m: Vec<Vector3<f64>>,
    /// Constant external forces (N), e.g. static test loads.
    pub external_force_n: Vec<Vector3<f64>>,
    /// Constant external torques (N m).
    pub external_torque_n_m: Vec<Vector3<f64>>,
    /// Constraints.
    pub constraint: Vec<Constraint>,
    /// 1/m for free particles, 0 for held ones (1/kg); derived, see
    /// [`Self::refresh_motion_factors`].
    #[serde(skip)]
    inv_mass_per_kg: Vec<f64>,
    /// 1/I for free particles, 0 for held ones (1/(kg m^2)); derived.
    #[serde(skip)]
    inv_inertia_per_kg_m2: Vec<f64>,
    /// 1 for free particles, 0 for held ones: the factor of the drift; derived.
    #[serde(skip)]
    mobility: Vec<f64>,
}

/// Particles per parallel work item of the integrator; below twice this it runs on one
/// thread.
pub const PARTICLE_CHUNK: usize = 2048;

/// One chunk of the arrays [`Particles::integrate`] works on.
type IntegrateChunk<'a> = (
    &'a mut [Vector3<f64>],
    &'a mut [Vector3<f64>],
    &'a mut [Vector3<f64>],
    &'a mut [UnitQuaternion<f64>],
    &'a [Vector3<f64>],
    &'a [Vector3<f64>],
    &'a [f64],
    &'a [f64],
    &'a [f64],
    &'a [f64],
    &'a [f64],
);

impl Particles {
    /// Spheres at rest with the given centres and radii and density (kg/m^3).
    pub fn new(centres_m: &[Vector3<f64>], radii_m: &[f64], density_kg_m3: f64) -> Self {
        let n = centres_m.len();
        let mass_kg: Vec<f64> = radii_m
            .iter()
            .map(|r| density_kg_m3 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r)
            .collect();
        // Solid sphere moment of inertia 2/5 m r^2.
        let inertia_kg_m2 = mass_kg
            .iter()
            .zip(radii_m)
            .map(|(m, r)| 0.4 * m * r * r)
            .collect();
        let mut particles = Self {
            position_m: centres_m.to_vec(),
            initial_position_m: centres_m.to_vec(),
            velocity_m_s: vec![Vector3::zeros(); n],
            orientation: vec![UnitQuaternion::identity(); n],
            angular_velocity_rad_s: vec![Vector3::zeros(); n],
            radius_m: radii_m.to_vec(),
            mass_kg,
            inertia_kg_m2,
            force_n: vec![Vector3::zeros(); n],
            torque_n_m: vec![Vector3::zeros(); n],
            external_force_n: vec![Vector3::zeros(); n],
            external_torque_n_m: vec![Vector3::zeros(); n],
            constraint: vec![Constraint::Free; n],
            inv_mass_per_kg: Vec::new(),
            inv_inertia_per_kg_m2: Vec::new(),
            mobility: Vec::new(),
        };
        particles.refresh_motion_factors();
        particles
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.position_m.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.position_m.is_empty()
    }

    /// Recomputes the integrator's per-particle factors from the masses, inertias and
    /// constraints: 1/m, 1/I and the mobility (1 free, 0 held). Call after changing any of
    /// them; [`super::World`] does so at the start of every `advance`.
    pub fn refresh_motion_factors(&mut self) {
        let free = |c: &Constraint| *c == Constraint::Free;
        self.inv_mass_per_kg = (self.mass_kg.iter().zip(&self.constraint))
            .map(|(m, c)| if free(c) { 1.0 / m } else { 0.0 })
            .collect();
        self.inv_inertia_per_kg_m2 = (self.inertia_kg_m2.iter().zip(&self.constraint))
            .map(|(i, c)| if free(c) { 1.0 / i } else { 0.0 })
            .collect();
        self.mobility = self
            .constraint
            .iter()
            .map(|c| if free(c) { 1.0 } else { 0.0 })
            .collect();
    }

    /// First half kick and drift of velocity Verlet for the free particles:
    /// v += F/m dt/2, w += T/I dt/2, x += v dt, q = exp(w dt) q.
    pub fn kick_drift(&mut self, dt_s: f64) {
        self.integrate(dt_s, false, true);
    }

    /// The second half kick of one step and the first half kick and drift of the next
    /// (same `dt_s`) in one pass: v += F/m dt/2 twice, w += T/I dt/2 twice, x += v dt,
    /// q = exp(w dt) q. The same operations in the same order as [`Self::kick`] then
    /// [`Self::kick_drift`] (the same bits), without storing the velocities in between.
    pub fn full_kick_drift(&mut self, dt_s: f64) {
        self.integrate(dt_s, true, true);
    }

    /// Second half kick of velocity Verlet for the free particles: v += F/m dt/2,
    /// w += T/I dt/2.
    pub fn kick(&mut self, dt_s: f64) {
        self.integrate(dt_s, true, false);
    }

    /// The velocity Verlet passes over a step `dt_s`: the closing half kick of the step
    /// that computed the current forces (`close`, written v += F (dt/2 / m)), then the
    /// opening half kick (v += F (1/m dt/2)) and the drift of the next step (`open`). Held
    /// particles keep their state without a branch in the kicks and the drift: 1/m = 1/I =
    /// mobility = 0 (the two
    /// half-kick forms are those of the original separate passes, kept for the same bits).
    /// In parallel above [`PARTICLE_CHUNK`] particles (each particle on its own: the same
    /// bits for any thread count).
    fn integrate(&mut self, dt_s: f64, close: bool, open: bool) {
        self.ensure_motion_factors();
        let n = self.len();
        let half = 0.5 * dt_s;
        let parts = (
            &mut self.velocity_m_s[..],
            &mut self.angular_velocity_rad_s[..],
            &mut self.position_m[..],
            &mut self.orientation[..],
            &self.force_n[..],
            &self.torque_n_m[..],
            &self.mass_kg[..],
            &self.inertia_kg_m2[..],
            &self.inv_mass_per_kg[..],
            &self.inv_inertia_per_kg_m2[..],
            &self.mobility[..],
        );
        let work = |(v, w, x, q, f, t, m, i, im, ii, mob): IntegrateChunk| {
            for k in 0..v.len() {
                if close {
                    v[k] += f[k] * ((half / m[k]) * mob[k]);
                    w[k] += t[k] * ((half / i[k]) * mob[k]);
                }
                if open {
                    v[k] += f[k] * (im[k] * half);
                    w[k] += t[k] * (ii[k] * half);
                    let h = dt_s * mob[k];
                    x[k] += v[k] * h;
                    // Held particles (h = 0) and exact rest skip the rotation: their
                    // orientation keeps its bits instead of being renormalised.
                    let theta = w[k] * h;
                    if theta != Vector3::zeros() {
                        let rot = UnitQuaternion::from_scaled_axis(theta);
                        q[k] = UnitQuaternion::new_normalize((rot * q[k]).into_inner());
                    }
                }
            }
        };
        if n >= 2 * PARTICLE_CHUNK {
            let (v, w, x, q, f, t, m, i, im, ii, mob) = parts;
            (
                v.par_chunks_mut(PARTICLE_CHUNK),
                w.par_chunks_mut(PARTICLE_CHUNK),
                x.par_chunks_mut(PARTICLE_CHUNK),
                q.par_chunks_mut(PARTICLE_CHUNK),
                f.par_chunks(PARTICLE_CHUNK),
                t.par_chunks(PARTICLE_CHUNK),
                m.par_chunks(PARTICLE_CHUNK),
                i.par_chunks(PARTICLE_CHUNK),
                im.par_chunks(PARTICLE_CHUNK),
                ii.par_chunks(PARTICLE_CHUNK),
                mob.par_chunks(PARTICLE_CHUNK),
            )
                .into_par_iter()
                .for_each(work);
        } else {
            work(parts);
        }
    }

    /// Refreshes the motion factors if they do not match the particle count (a state
    /// restored from a snapshot, which does not carry them).
    fn ensure_motion_factors(&mut self) {
        let n = self.len();
        if self.inv_mass_per_kg.len() != n
            || self.inv_inertia_per_kg_m2.len() != n
            || self.mobility.len() != n
        {
            self.refresh_motion_factors();
        }
    }

    /// Translational plus rotational kinetic energy (J) of all particles.
    pub fn kinetic_energy_j(&self) -> f64 {
        (0..self.len())
            .map(|i| {
                0.5 * self.mass_kg[i] * self.velocity_m_s[i].norm_squared()
                    + 0.5 * self.inertia_kg_m2[i] * self.angular_velocity_rad_s[i].norm_squared()
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four particles, one free and one of each held kind, with forces, torques, velocities
    /// and a tilted orientation; `n` copies of them (n = 1: the serial path; n large: the
    /// parallel one).
    fn particles(n: usize) -> Particles {
        let mut centres = Vec::new();
        for k in 0..4 * n {
            centres.push(Vector3::new(k as f64 * 1e-2, 0.0, 0.0));
        }
        let mut p = Particles::new(&centres, &vec![2e-3; 4 * n], 1200.0);
        let held = [
            Constraint::Free,
            Constraint::Fixed,
            Constraint::BottomPlaten,
            Constraint::TopPlaten,
        ];
        for k in 0..4 * n {
            let s = 1.0 + k as f64 * 1e-3;
            p.constraint[k] = held[k % 4];
            p.force_n[k] = Vector3::new(1e-3, -2e-3, 3e-3) * s;
            p.torque_n_m[k] = Vector3::new(-4e-6, 5e-6, 6e-6) * s;
            p.velocity_m_s[k] = Vector3::new(1e-3, 2e-3, -3e-3) * s;
            p.angular_velocity_rad_s[k] = Vector3::new(2.0, -1.0, 0.5) * s;
            p.orientation[k] = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, 0.2, -0.1) * s);
        }
        p.refresh_motion_factors();
        p
    }

    /// The fused pass is the closing half kick followed by the opening half kick and drift,
    /// bit for bit, on the serial and the parallel path; catches a fused pass with a full
    /// kick of another form (F dt/m: a different rounding) or a missing half.
    #[test]
    fn fused_pass_equals_kick_then_kick_drift() {
        for n in [1, PARTICLE_CHUNK] {
            let dt = 2.29e-6;
            let mut separate = particles(n);
            separate.kick(dt);
            separate.kick_drift(dt);
            let mut fused = particles(n);
            fused.full_kick_drift(dt);
            assert_eq!(fused, separate, "{} particles", 4 * n);
        }
    }

    /// Held particles keep their position, velocity and orientation through every pass,
    /// whatever their force and velocity (the top platen sets its particles' motion
    /// itself); the free one moves by the velocity Verlet formulas written out here.
    #[test]
    fn held_particles_keep_their_state_and_free_ones_follow_verlet() {
        let dt = 1e-3;
        let before = particles(1);
        let mut p = before.clone();
        p.kick_drift(dt);
        p.full_kick_drift(dt);
        p.kick(dt);
        for k in 1..4 {
            assert_eq!(
                p.position_m[k], before.position_m[k],
                "{:?}",
                p.constraint[k]
            );
            assert_eq!(p.velocity_m_s[k], before.velocity_m_s[k]);
            assert_eq!(
                p.angular_velocity_rad_s[k],
                before.angular_velocity_rad_s[k]
            );
            assert_eq!(p.orientation[k], before.orientation[k]);
        }
        // Free particle, constant force over two steps: v = v0 + 2 dt F/m,
        // x = x0 + 2 dt v0 + (dt^2 / 2 + 3 dt^2 / 2) F/m = x0 + 2 dt v0 + 2 dt^2 F/m.
        let m = 1200.0 * 4.0 / 3.0 * std::f64::consts::PI * 8e-9;
        let a = before.force_n[0] / m;
        let v = before.velocity_m_s[0] + a * (2.0 * dt);
        let x = before.position_m[0] + before.velocity_m_s[0] * (2.0 * dt) + a * (2.0 * dt * dt);
        assert!(
            (p.velocity_m_s[0] - v).norm() < 1e-15,
            "{}",
            p.velocity_m_s[0]
        );
        assert!((p.position_m[0] - x).norm() < 1e-15, "{}", p.position_m[0]);
    }
}
