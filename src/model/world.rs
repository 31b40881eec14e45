//! The [`World`]: owns particles, bonds, contacts and platens, and advances them with
//! velocity Verlet (SPEC.md section 4). One entry point, [`World::advance`], moves the top
//! platen along a [`PlatenPath`] and integrates exactly to the end of the span.

use nalgebra::{SymmetricEigen, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::bond::{
    self, bond_gap_m, bond_gap_strain, bond_strain, fails, reference_frame, BeamSection,
    BondAction, Bonds, LocalLoads,
};
use super::contact::{damping_ratio, effective_shear, effective_youngs, harmonic, ContactPair};
use super::neighbor::NeighborList;
use super::particles::{Constraint, Particles};
use super::platen::{PlatenPath, Platens};
use super::{ModelError, Params};
use crate::structure::{cluster_labels, Structure};

/// Contact overlap, as a fraction of the smaller radius of the pair (a platen counts as
/// infinite), beyond which the run warns once that Hertz theory is out of its range: at
/// delta = 0.1 R the contact radius sqrt(R delta) is already 0.32 R, far from the small-strain
/// contact Hertz assumes.
pub const HERTZ_OVERLAP_WARNING_FRACTION: f64 = 0.1;

/// Bonds per parallel work item; below twice this the bond loop runs on one thread.
const BOND_CHUNK: usize = 1024;

/// The observables of the FMU (SPEC.md, FMI.md interface contract), SI units.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Observables {
    /// Simulation time (s).
    pub time_s: f64,
    /// Force on the top platen, positive in compression (N).
    pub reaction_force_n: f64,
    /// Force on the bottom platen, positive in compression (N).
    pub bottom_reaction_force_n: f64,
    /// Where the top platen is: displacement from first touch, positive down (m).
    pub applied_displacement_m: f64,
    /// Largest of sigma_Cmax, sigma_Tmax, tau_max over intact bonds (Pa).
    pub peak_bond_stress_pa: f64,
    /// Largest sigma_Cmax over intact bonds (Pa).
    pub max_compressive_bond_stress_pa: f64,
    /// Largest sigma_Tmax over intact bonds (Pa).
    pub max_tensile_bond_stress_pa: f64,
    /// Largest tau_max over intact bonds (Pa).
    pub max_shear_bond_stress_pa: f64,
    /// Largest bond strain |L - L_now| / L over intact bonds (1).
    pub max_bond_strain: f64,
    /// Number of intact bonds.
    pub intact_bonds: usize,
    /// Number of broken bonds.
    pub broken_bonds: usize,
    /// Kinetic energy of all particles (J).
    pub kinetic_energy_j: f64,
    /// Sum of sigma_Cmax over intact bonds (Pa).
    pub total_compressive_bond_stress_pa: f64,
    /// Sum of sigma_Tmax over intact bonds (Pa).
    pub total_tensile_bond_stress_pa: f64,
    /// Sum of tau_max over intact bonds (Pa).
    pub total_shear_bond_stress_pa: f64,
    /// Mean bond strain over intact bonds (1).
    pub mean_bond_strain: f64,
    /// Number of fragments: connected clusters of particles through intact bonds.
    pub fragments: usize,
    /// Mass of the largest fragment over the total particle mass (1).
    pub largest_fragment_mass_fraction: f64,
    /// Largest gap strain |L - L_now| / l over intact bonds, with the printed gap
    /// l = L - r_i - r_j (1); bonds without a gap (l <= 0) are left out.
    pub max_bond_gap_strain: f64,
    /// Mean gap strain |L - L_now| / l over intact bonds with a gap (1).
    pub mean_bond_gap_strain: f64,
    /// Largest quadratic-mean bond stress sqrt((sigma_Cmax^2 + sigma_Tmax^2 + tau_max^2) / 3)
    /// over intact bonds (Pa), the bond stress of the reference study's Figure 18.
    pub max_quadratic_mean_bond_stress_pa: f64,
}

/// Per-bond state for export.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BondReport {
    /// First particle.
    pub i: usize,
    /// Second particle.
    pub j: usize,
    /// Still intact.
    pub intact: bool,
    /// Undeformed length (m).
    pub length_m: f64,
    /// Bond (beam section) radius r_b (m).
    pub radius_m: f64,
    /// Current centre distance (m).
    pub current_length_m: f64,
    /// Bond strain (1).
    pub strain: f64,
    /// sigma_Cmax (Pa).
    pub compressive_stress_pa: f64,
    /// sigma_Tmax (Pa).
    pub tensile_stress_pa: f64,
    /// tau_max (Pa).
    pub shear_stress_pa: f64,
    /// Printed gap l = L - r_i - r_j (m).
    pub gap_m: f64,
    /// Gap strain |L - L_now| / l (1); `None` without a gap (l <= 0).
    pub gap_strain: Option<f64>,
    /// Quadratic-mean stress sqrt((sigma_Cmax^2 + sigma_Tmax^2 + tau_max^2) / 3) (Pa).
    pub quadratic_mean_stress_pa: f64,
    /// Local end loads.
    pub loads: LocalLoads,
}

/// What a contact of a particle touches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ContactPartner {
    /// Another particle (its index).
    Particle(usize),
    /// The bottom platen.
    BottomPlaten,
    /// The top platen.
    TopPlaten,
}

/// One active contact for export (the contact-force network).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContactReport {
    /// The particle (for a particle pair, the lower index).
    pub i: usize,
    /// What it touches.
    pub partner: ContactPartner,
    /// Contact point (m): the middle of the overlap.
    pub point_m: Vector3<f64>,
    /// Normal force magnitude of the contact model (N, the `normal_n` of its evaluation).
    pub normal_force_n: f64,
    /// Tangential (Mindlin, Coulomb-capped) force magnitude (N).
    pub tangential_force_n: f64,
}

/// Per-particle state for export.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ParticleReport {
    /// Centre (m).
    pub position_m: Vector3<f64>,
    /// Displacement from the initial centre (m).
    pub displacement_m: Vector3<f64>,
    /// Velocity (m/s).
    pub velocity_m_s: Vector3<f64>,
    /// Angular velocity (rad/s).
    pub angular_velocity_rad_s: Vector3<f64>,
    /// Radius (m).
    pub radius_m: f64,
}

/// The critical time steps of SPEC.md section 4 (s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CriticalSteps {
    /// Rayleigh step pi r_p sqrt(rho/G_p) / (0.1631 nu_p + 0.8766) (s).
    pub rayleigh_s: f64,
    /// Bond step 2 / omega_max of one bond between two free particles (s).
    pub bond_s: f64,
}

impl CriticalSteps {
    /// The smaller of the two (s).
    pub fn critical_s(&self) -> f64 {
        self.rayleigh_s.min(self.bond_s)
    }
}

/// Contact material constants (pair-independent parts).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct ContactMaterials {
    pp_e_star_pa: f64,
    pp_g_star_pa: f64,
    pp_beta: f64,
    pl_e_star_pa: f64,
    pl_g_star_pa: f64,
    pl_beta: f64,
}

/// A touching particle pair as the contact law sees it ([`World::particle_contact`]).
pub(super) struct ParticleContact {
    pub(super) pair: ContactPair,
    /// Overlap of the two spheres (m), > 0.
    pub(super) overlap_m: f64,
    /// Unit normal from particle i to particle j.
    pub(super) normal: Vector3<f64>,
    /// Velocity of j's contact point relative to i's (m/s).
    pub(super) v_rel_m_s: Vector3<f64>,
    /// Angular velocity of j relative to i (rad/s).
    pub(super) w_rel_rad_s: Vector3<f64>,
    /// Radius of particle i (m).
    pub(super) radius_i_m: f64,
    /// Radius of particle j (m).
    pub(super) radius_j_m: f64,
}

/// The whole simulation state. `Clone` and serde give FMU state snapshots.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct World {
    pub(super) params: Params,
    structure_name: String,
    pub(super) particles: Particles,
    pub(super) bonds: Bonds,
    pub(super) neighbors: NeighborList,
    pub(super) platens: Platens,
    materials: ContactMaterials,
    critical: CriticalSteps,
    dt_s: f64,
    pub(super) time_s: f64,
    steps: u64,
    /// True once the Hertz range warning (an overlap beyond
    /// [`HERTZ_OVERLAP_WARNING_FRACTION`]) has been raised in this run.
    overlap_warned: bool,
    /// Scratch buffer of per-bond actions (not state).
    #[serde(skip)]
    actions: Vec<BondAction>,
    /// Warnings for the user (structure checks at build, contact-range checks while
    /// stepping), drained by [`World::take_warnings`]; not state.
    #[serde(skip)]
    warnings: Vec<String>,
    /// Work buffers and the reusable factorisation of the quasi-static solver (not state).
    #[serde(skip)]
    pub(super) quasi_static: super::quasi_static::Cache,
}

/// Rayleigh time step pi r sqrt(rho/G) / (0.1631 nu + 0.8766) (s), SPEC.md section 4.
pub fn rayleigh_time_step_s(radius_m: f64, density_kg_m3: f64, shear_pa: f64, poisson: f64) -> f64 {
    std::f64::consts::PI * radius_m * (density_kg_m3 / shear_pa).sqrt()
        / (0.1631 * poisson + 0.8766)
}

/// Critical step 2 / omega_max of one bond between two free particles (s): omega_max^2 is
/// the largest eigenvalue of M^-1/2 K M^-1/2 with the 12x12 element matrix K and the
/// lumped masses and inertias of the two particles.
pub fn bond_time_step_s(section: &BeamSection, m: [f64; 2], inertia: [f64; 2]) -> f64 {
    let k = section.element_matrix();
    let mut inv_sqrt = [0.0; 12];
    for (d, v) in inv_sqrt.iter_mut().enumerate() {
        let end = d / 6;
        *v = 1.0 / if d % 6 < 3 { m[end] } else { inertia[end] }.sqrt();
    }
    let a = nalgebra::SMatrix::<f64, 12, 12>::from_fn(|r, c| k[(r, c)] * inv_sqrt[r] * inv_sqrt[c]);
    let w2 = SymmetricEigen::new(a).eigenvalues.max();
    2.0 / w2.sqrt()
}

impl World {
    /// Builds a world: validates `params`, creates bonds by the structure's rule, places
    /// the platens touching the lowest and highest particles, and fixes the time step.
    pub fn new(params: &Params, structure: &Structure) -> Result<Self, ModelError> {
        params.validate()?;
        structure.check_no_overlap()?;
        let pairs = structure.bond_pairs(params.bond_contact_radius_m)?;
        let warnings = structure.connectivity_warnings(&pairs);
        let particles = Particles::new(
            &structure.centres_m,
            &structure.radii_m,
            params.particle_density_kg_m3,
        );
        let n_b = pairs.len();
        let mut bonds = Bonds {
            ends: Vec::with_capacity(n_b),
            section: Vec::with_capacity(n_b),
            coefficients: Vec::with_capacity(n_b),
            attach_i: Vec::with_capacity(n_b),
            attach_j: Vec::with_capacity(n_b),
            compressive_strength_pa: Vec::with_capacity(n_b),
            tensile_strength_pa: Vec::with_capacity(n_b),
            shear_strength_pa: Vec::with_capacity(n_b),
            intact: vec![true; n_b],
            loads: vec![LocalLoads::default(); n_b],
            current_length_m: Vec::with_capacity(n_b),
        };
        let mut rng = ChaCha8Rng::seed_from_u64(params.seed ^ 0x5eed_b0d5);
        let cov = params.bond_strength_cov;
        let mut draw = |mean: f64| -> f64 {
            if cov <= 0.0 {
                return mean;
            }
            // Normal(mean, cov mean) truncated at zero: redraw non-positive values.
            let normal = Normal::new(mean, cov * mean).expect("finite positive sigma");
            for _ in 0..1000 {
                let v = normal.sample(&mut rng);
                if v > 0.0 {
                    return v;
                }
            }
            f64::MIN_POSITIVE
        };
        for &(i, j) in &pairs {
            let d = structure.centres_m[j] - structure.centres_m[i];
            let length_m = d.norm();
            let section = BeamSection {
                length_m,
                radius_m: params.bond_radius_multiplier
                    * structure.radii_m[i].min(structure.radii_m[j]),
                youngs_modulus_pa: params.bond_youngs_modulus_pa,
                shear_modulus_pa: params.bond_shear_modulus_pa(),
                shear_coefficient: params.bond_shear_coefficient,
            };
            let frame = reference_frame(&(d / length_m));
            bonds.ends.push((i as u32, j as u32));
            bonds.section.push(section);
            bonds.coefficients.push(section.coefficients());
            // Particles start with identity orientation: the attached frames are the frame.
            bonds.attach_i.push(frame);
            bonds.attach_j.push(frame);
            bonds
                .compressive_strength_pa
                .push(draw(params.bond_compressive_strength_pa));
            bonds
                .tensile_strength_pa
                .push(draw(params.bond_tensile_strength_pa));
            bonds
                .shear_strength_pa
                .push(draw(params.bond_shear_strength_pa));
            bonds.current_length_m.push(length_m);
        }
        let g_p = params.particle_shear_modulus_pa();
        let r_min = structure
            .radii_m
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min);
        let r_max = structure.radii_m.iter().cloned().fold(0.0, f64::max);
        let rayleigh_s = rayleigh_time_step_s(
            r_min,
            params.particle_density_kg_m3,
            g_p,
            params.particle_poisson_ratio,
        );
        let bond_s = Self::min_bond_step(&bonds, &particles);
        let critical = CriticalSteps { rayleigh_s, bond_s };
        let dt_s = if params.time_step_s > 0.0 {
            if params.time_step_s > critical.critical_s() {
                return Err(ModelError::TimeStepTooLarge {
                    requested_s: params.time_step_s,
                    critical_s: critical.critical_s(),
                    rayleigh_s,
                    bond_s,
                });
            }
            params.time_step_s
        } else {
            params.time_step_safety_factor * critical.critical_s()
        };
        let e_pl = params.platen_youngs_modulus_pa();
        let materials = ContactMaterials {
            pp_e_star_pa: effective_youngs(
                params.particle_youngs_modulus_pa,
                params.particle_poisson_ratio,
                params.particle_youngs_modulus_pa,
                params.particle_poisson_ratio,
            ),
            pp_g_star_pa: effective_shear(
                g_p,
                params.particle_poisson_ratio,
                g_p,
                params.particle_poisson_ratio,
            ),
            pp_beta: damping_ratio(params.particle_restitution),
            pl_e_star_pa: effective_youngs(
                params.particle_youngs_modulus_pa,
                params.particle_poisson_ratio,
                e_pl,
                params.platen_poisson_ratio,
            ),
            pl_g_star_pa: effective_shear(
                g_p,
                params.particle_poisson_ratio,
                params.platen_shear_modulus_pa,
                params.platen_poisson_ratio,
            ),
            pl_beta: damping_ratio(params.platen_restitution),
        };
        let platens = Platens::touching(&structure.centres_m, &structure.radii_m);
        let mut world = Self {
            params: params.clone(),
            structure_name: structure.name.clone(),
            particles,
            bonds,
            neighbors: NeighborList::new(0.2 * r_max),
            platens,
            materials,
            critical,
            dt_s,
            time_s: 0.0,
            steps: 0,
            overlap_warned: false,
            actions: Vec::new(),
            warnings,
            quasi_static: Default::default(),
        };
        world.compute_forces(0.0);
        Ok(world)
    }

    fn min_bond_step(bonds: &Bonds, particles: &Particles) -> f64 {
        use std::collections::HashMap;
        let mut cache: HashMap<[u64; 4], f64> = HashMap::new();
        let mut min_s = f64::INFINITY;
        // Quantise to ~1e-9 relative so that lattice bonds share one eigen solve.
        let q = |v: f64| (v * 1e9 / v.abs().max(1e-300)).round() as u64 ^ v.to_bits() >> 20;
        for (b, &(i, j)) in bonds.ends.iter().enumerate() {
            let (i, j) = (i as usize, j as usize);
            let s = &bonds.section[b];
            let (mi, mj) = (particles.mass_kg[i], particles.mass_kg[j]);
            let key = [q(s.length_m), q(s.radius_m), q(mi.min(mj)), q(mi.max(mj))];
            let step = *cache.entry(key).or_insert_with(|| {
                bond_time_step_s(
                    s,
                    [mi, mj],
                    [particles.inertia_kg_m2[i], particles.inertia_kg_m2[j]],
                )
            });
            min_s = min_s.min(step);
        }
        min_s
    }

    /// Parameters in use.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Name of the structure this world was built from.
    pub fn structure_name(&self) -> &str {
        &self.structure_name
    }

    /// Simulation time (s).
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Integration time step in use (s); `advance` uses steps of at most this size.
    pub fn time_step_s(&self) -> f64 {
        self.dt_s
    }

    /// The critical time steps (s).
    pub fn critical_steps(&self) -> CriticalSteps {
        self.critical
    }

    /// Number of integration steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Current top platen displacement (m).
    pub fn platen_displacement_m(&self) -> f64 {
        self.platens.displacement_m
    }

    /// Particle state (read only).
    pub fn particles(&self) -> &Particles {
        &self.particles
    }

    /// Particle state, mutable: for tests and special set-ups (constraints, external loads,
    /// prescribed motion). Call [`Self::evaluate_forces`] after changing positions.
    pub fn particles_mut(&mut self) -> &mut Particles {
        &mut self.particles
    }

    /// Bond state (read only).
    pub fn bonds(&self) -> &Bonds {
        &self.bonds
    }

    /// Platen state (read only).
    pub fn platens(&self) -> &Platens {
        &self.platens
    }

    /// Sets how particle `i` moves.
    pub fn set_constraint(&mut self, i: usize, c: Constraint) {
        self.particles.constraint[i] = c;
        if c != Constraint::Free {
            self.particles.velocity_m_s[i] = Vector3::zeros();
            self.particles.angular_velocity_rad_s[i] = Vector3::zeros();
        }
    }

    /// Switches the platens on or off (off: no platen contacts, zero reactions), e.g. for
    /// free-vibration and static beam checks.
    pub fn set_platens_enabled(&mut self, enabled: bool) {
        self.platens.enabled = enabled;
        self.compute_forces(0.0);
    }

    /// Recomputes all forces at the current state without advancing time.
    pub fn evaluate_forces(&mut self) {
        self.compute_forces(0.0);
    }

    /// Advances by `duration_s` with the top platen on `path`, integrating exactly to
    /// t + duration in equal steps no larger than the time step.
    pub fn advance(&mut self, duration_s: f64, path: &PlatenPath) -> Result<(), ModelError> {
        if !(duration_s.is_finite() && duration_s > 0.0) {
            return Err(ModelError::InvalidInput {
                name: "step size",
                value: duration_s,
                reason: "must be finite and > 0",
            });
        }
        let values = match *path {
            PlatenPath::LinearTo { displacement_m } => [displacement_m, 0.0, 0.0],
            PlatenPath::Taylor {
                displacement_m,
                velocity_m_s,
                acceleration_m_s2,
            } => [displacement_m, velocity_m_s, acceleration_m_s2],
        };
        for (k, v) in values.iter().enumerate() {
            if !v.is_finite() {
                return Err(ModelError::InvalidInput {
                    name: [
                        "platen_displacement",
                        "platen_displacement derivative",
                        "platen_displacement second derivative",
                    ][k],
                    value: *v,
                    reason: "must be finite",
                });
            }
        }
        let u0 = self.platens.displacement_m;
        let u_end = path.end(u0, duration_s);
        if u_end < 0.0 {
            return Err(ModelError::InvalidInput {
                name: "platen_displacement",
                value: u_end,
                reason: "must be >= 0 (the platen cannot rise above its first-touch position)",
            });
        }
        // Fastest platen speed anywhere along the path (the mean speed of the step is one of
        // the values it takes).
        let speed = path.max_speed_m_s(u0, duration_s);
        let limit = self.params.max_platen_speed_m_s;
        if speed > limit {
            return Err(ModelError::PlatenTooFast {
                from_m: u0,
                to_m: u_end,
                duration_s,
                speed_m_s: speed,
                limit_m_s: limit,
            });
        }
        let n = ((duration_s / self.dt_s) * (1.0 - 1e-12)).ceil().max(1.0) as u64;
        let h = duration_s / n as f64;
        let t0 = self.time_s;
        for k in 1..=n {
            let tau = if k == n { duration_s } else { k as f64 * h };
            let (u, v) = path.at(u0, tau, duration_s);
            self.step(h, u, v);
            self.time_s = t0 + tau;
        }
        self.check_finite()
    }

    fn check_finite(&self) -> Result<(), ModelError> {
        let bad = |what| {
            Err(ModelError::Unstable {
                time_s: self.time_s,
                what,
            })
        };
        if !self
            .particles
            .position_m
            .iter()
            .all(|p| p.iter().all(|c| c.is_finite()))
        {
            return bad("a particle position");
        }
        if !self
            .particles
            .velocity_m_s
            .iter()
            .all(|p| p.iter().all(|c| c.is_finite()))
        {
            return bad("a particle velocity");
        }
        if !(self.platens.top_reaction_n.is_finite() && self.platens.bottom_reaction_n.is_finite())
        {
            return bad("a platen reaction force");
        }
        Ok(())
    }

    /// One velocity Verlet step of `h` seconds, ending with the platen at `u_m` moving at
    /// `v_m_s` (kick-drift, forces, kick).
    fn step(&mut self, h: f64, u_m: f64, v_m_s: f64) {
        self.particles.kick_drift(h);
        self.platens.displacement_m = u_m;
        self.platens.velocity_m_s = v_m_s;
        let p = &mut self.particles;
        for i in 0..p.len() {
            if p.constraint[i] == Constraint::TopPlaten {
                p.position_m[i] = p.initial_position_m[i] - Vector3::z() * u_m;
                p.velocity_m_s[i] = -Vector3::z() * v_m_s;
            }
        }
        self.compute_forces(h);
        self.particles.kick(h);
        self.steps += 1;
    }

    /// Forces and torques at the current positions; `h` advances the tangential histories.
    fn compute_forces(&mut self, h: f64) {
        let g = self.params.gravity_m_s2;
        {
            let p = &mut self.particles;
            for i in 0..p.len() {
                p.force_n[i] = p.external_force_n[i] - Vector3::z() * (g * p.mass_kg[i]);
                p.torque_n_m[i] = p.external_torque_n_m[i];
            }
        }
        self.bond_forces();
        self.contact_forces(h);
        self.platen_forces(h);
        let p = &mut self.particles;
        let damping = self.params.global_damping_per_s;
        if damping > 0.0 {
            // Only free particles: held ones move with the platens, and their reaction
            // must not include an artificial drag.
            for i in (0..p.len()).filter(|&i| p.constraint[i] == Constraint::Free) {
                let m = p.mass_kg[i];
                let inertia = p.inertia_kg_m2[i];
                p.force_n[i] -= p.velocity_m_s[i] * (damping * m);
                p.torque_n_m[i] -= p.angular_velocity_rad_s[i] * (damping * inertia);
            }
        }
        // Reactions of particles held by the platens.
        for i in 0..p.len() {
            match p.constraint[i] {
                Constraint::TopPlaten => self.platens.top_reaction_n += p.force_n[i].z,
                Constraint::BottomPlaten => self.platens.bottom_reaction_n -= p.force_n[i].z,
                _ => {}
            }
        }
    }

    /// TBBM bond forces: per-bond actions in parallel into a buffer, then accumulated in
    /// bond order (the same bits for any thread count).
    fn bond_forces(&mut self) {
        let n_b = self.bonds.len();
        self.actions.resize(n_b, BondAction::default());
        let particles = &self.particles;
        let b = &mut self.bonds;
        let ends = &b.ends;
        let coefficients = &b.coefficients;
        let sections = &b.section;
        let attach_i = &b.attach_i;
        let attach_j = &b.attach_j;
        let sc = &b.compressive_strength_pa;
        let st = &b.tensile_strength_pa;
        let ss = &b.shear_strength_pa;
        let work = |idx: usize,
                    intact: &mut bool,
                    loads: &mut LocalLoads,
                    len_now: &mut f64,
                    action: &mut BondAction| {
            let (i, j) = (ends[idx].0 as usize, ends[idx].1 as usize);
            if !*intact {
                // A broken bond only reports its current length (bond strain export).
                *len_now = (particles.position_m[j] - particles.position_m[i]).norm();
                *loads = LocalLoads::default();
                *action = BondAction::default();
                return;
            }
            let d = bond::deformation(
                &particles.position_m[i],
                &particles.position_m[j],
                &particles.orientation[i],
                &particles.orientation[j],
                &attach_i[idx],
                &attach_j[idx],
                sections[idx].length_m,
            );
            *len_now = d.current_length_m;
            let l = coefficients[idx].local_loads(&d);
            let s = l.stresses(sections[idx].radius_m);
            if fails(&s, sc[idx], st[idx], ss[idx]) {
                // Breakage is permanent; a broken bond carries nothing from now on.
                *intact = false;
                *loads = LocalLoads::default();
                *action = BondAction::default();
            } else {
                *loads = l;
                *action = l.action(&d.frame);
            }
        };
        let intact = &mut b.intact;
        let loads = &mut b.loads;
        let len_now = &mut b.current_length_m;
        let actions = &mut self.actions;
        if n_b >= 2 * BOND_CHUNK {
            intact
                .par_chunks_mut(BOND_CHUNK)
                .zip(loads.par_chunks_mut(BOND_CHUNK))
                .zip(len_now.par_chunks_mut(BOND_CHUNK))
                .zip(actions.par_chunks_mut(BOND_CHUNK))
                .enumerate()
                .for_each(|(c, (((it, lo), ln), ac))| {
                    for k in 0..it.len() {
                        work(
                            c * BOND_CHUNK + k,
                            &mut it[k],
                            &mut lo[k],
                            &mut ln[k],
                            &mut ac[k],
                        );
                    }
                });
        } else {
            for k in 0..n_b {
                work(
                    k,
                    &mut intact[k],
                    &mut loads[k],
                    &mut len_now[k],
                    &mut actions[k],
                );
            }
        }
        let p = &mut self.particles;
        for (k, a) in self.actions.iter().enumerate() {
            let (i, j) = (self.bonds.ends[k].0 as usize, self.bonds.ends[k].1 as usize);
            p.force_n[i] -= a.force_on_j_n;
            p.force_n[j] += a.force_on_j_n;
            p.torque_n_m[i] += a.moment_on_i_n_m;
            p.torque_n_m[j] += a.moment_on_j_n_m;
        }
    }

    /// Effective mass of a pair: constrained particles count as infinitely heavy.
    fn effective_mass(&self, i: usize, j: usize) -> f64 {
        let m = |k: usize| {
            if self.particles.constraint[k] == Constraint::Free {
                self.particles.mass_kg[k]
            } else {
                f64::INFINITY
            }
        };
        let (mi, mj) = (m(i), m(j));
        if mi.is_infinite() && mj.is_infinite() {
            harmonic(self.particles.mass_kg[i], self.particles.mass_kg[j])
        } else {
            harmonic(mi, mj)
        }
    }

    /// The Hertz-Mindlin contact of particles i and j (SPEC.md section 3) at the current
    /// positions and velocities, or `None` when their spheres do not overlap: the contact
    /// constants, the overlap, the normal from i to j and the relative velocities of j
    /// against i at the contact point. One definition for the force loop and the reports.
    pub(super) fn particle_contact(&self, i: usize, j: usize) -> Option<ParticleContact> {
        let mat = &self.materials;
        let p = &self.particles;
        let d = p.position_m[j] - p.position_m[i];
        let dist = d.norm();
        let (ri, rj) = (p.radius_m[i], p.radius_m[j]);
        let overlap = ri + rj - dist;
        if overlap <= 0.0 || dist == 0.0 {
            return None;
        }
        let n = d / dist;
        let v_rel = (p.velocity_m_s[j] + p.angular_velocity_rad_s[j].cross(&(-n * rj)))
            - (p.velocity_m_s[i] + p.angular_velocity_rad_s[i].cross(&(n * ri)));
        let w_rel = p.angular_velocity_rad_s[j] - p.angular_velocity_rad_s[i];
        let pair = ContactPair {
            e_star_pa: mat.pp_e_star_pa,
            g_star_pa: mat.pp_g_star_pa,
            r_star_m: harmonic(ri, rj),
            m_star_kg: self.effective_mass(i, j),
            beta: mat.pp_beta,
            friction: self.params.particle_friction,
            rolling_friction: self.params.rolling_friction,
        };
        Some(ParticleContact {
            pair,
            overlap_m: overlap,
            normal: n,
            v_rel_m_s: v_rel,
            w_rel_rad_s: w_rel,
            radius_i_m: ri,
            radius_j_m: rj,
        })
    }

    /// The Hertz-Mindlin constants of particle i against a platen (R* = r_i, m* = m_i: the
    /// platen is flat and kinematic).
    pub(super) fn platen_contact_pair(&self, i: usize) -> ContactPair {
        let mat = &self.materials;
        let p = &self.particles;
        ContactPair {
            e_star_pa: mat.pl_e_star_pa,
            g_star_pa: mat.pl_g_star_pa,
            r_star_m: p.radius_m[i],
            m_star_kg: p.mass_kg[i],
            beta: mat.pl_beta,
            friction: self.params.platen_friction,
            rolling_friction: self.params.rolling_friction,
        }
    }

    /// Hertz-Mindlin particle-particle contacts over the neighbour list.
    fn contact_forces(&mut self, h: f64) {
        self.neighbors
            .update(&self.particles.position_m, &self.particles.radius_m);
        for k in 0..self.neighbors.pairs.len() {
            let (i, j) = self.neighbors.pairs[k];
            let (i, j) = (i as usize, j as usize);
            let Some(c) = self.particle_contact(i, j) else {
                self.neighbors.history_m[k] = Vector3::zeros();
                continue;
            };
            let (ri, rj) = (c.radius_i_m, c.radius_j_m);
            if c.overlap_m > HERTZ_OVERLAP_WARNING_FRACTION * ri.min(rj) && !self.overlap_warned {
                let what = format!("particles {i} and {j}");
                self.warn_overlap(&what, c.overlap_m, ri.min(rj));
            }
            let (n, pair) = (c.normal, c.pair);
            let f = pair.evaluate(
                c.overlap_m,
                &n,
                &c.v_rel_m_s,
                &c.w_rel_rad_s,
                &mut self.neighbors.history_m[k],
                h,
            );
            let p = &mut self.particles;
            p.force_n[j] += f.force_on_2_n;
            p.force_n[i] -= f.force_on_2_n;
            p.torque_n_m[j] += (-n * rj).cross(&f.tangential_on_2_n) + f.rolling_torque_on_2_n_m;
            p.torque_n_m[i] += (n * ri).cross(&(-f.tangential_on_2_n)) - f.rolling_torque_on_2_n_m;
        }
    }

    /// Hertz-Mindlin contacts with the two platens and their reaction forces.
    fn platen_forces(&mut self, h: f64) {
        if !self.platens.enabled {
            self.platens.top_reaction_n = 0.0;
            self.platens.bottom_reaction_n = 0.0;
            return;
        }
        let top_z = self.platens.top_z_m();
        let bottom_z = self.platens.bottom_z_m;
        let platen_v = -Vector3::z() * self.platens.velocity_m_s;
        let mut top = 0.0;
        let mut bottom = 0.0;
        // The first particle-platen overlap beyond the Hertz range (platen, particle,
        // overlap, radius), warned about after the loop.
        let mut large: Option<(&str, usize, f64, f64)> = None;
        let limit = if self.overlap_warned {
            f64::INFINITY
        } else {
            HERTZ_OVERLAP_WARNING_FRACTION
        };
        for i in 0..self.particles.len() {
            let pair = self.platen_contact_pair(i);
            let p = &mut self.particles;
            let r = p.radius_m[i];
            let z = p.position_m[i].z;
            // Bottom platen (body 1) under particle (body 2): normal +z.
            let ob = bottom_z - (z - r);
            let ot = (z + r) - top_z;
            if large.is_none() && ob.max(ot) > limit * r {
                large = Some(if ob > ot {
                    ("bottom", i, ob, r)
                } else {
                    ("top", i, ot, r)
                });
            }
            if ob > 0.0 {
                let n = Vector3::z();
                let v_rel = p.velocity_m_s[i] + p.angular_velocity_rad_s[i].cross(&(-n * r));
                let f = pair.evaluate(
                    ob,
                    &n,
                    &v_rel,
                    &p.angular_velocity_rad_s[i],
                    &mut self.platens.bottom_history_m[i],
                    h,
                );
                p.force_n[i] += f.force_on_2_n;
                p.torque_n_m[i] += (-n * r).cross(&f.tangential_on_2_n) + f.rolling_torque_on_2_n_m;
                bottom += f.force_on_2_n.z;
            } else {
                self.platens.bottom_history_m[i] = Vector3::zeros();
            }
            // Top platen (body 1) over particle (body 2): normal -z.
            if ot > 0.0 {
                let n = -Vector3::z();
                let v_rel =
                    p.velocity_m_s[i] + p.angular_velocity_rad_s[i].cross(&(-n * r)) - platen_v;
                let f = pair.evaluate(
                    ot,
                    &n,
                    &v_rel,
                    &p.angular_velocity_rad_s[i],
                    &mut self.platens.top_history_m[i],
                    h,
                );
                p.force_n[i] += f.force_on_2_n;
                p.torque_n_m[i] += (-n * r).cross(&f.tangential_on_2_n) + f.rolling_torque_on_2_n_m;
                top -= f.force_on_2_n.z;
            } else {
                self.platens.top_history_m[i] = Vector3::zeros();
            }
        }
        self.platens.top_reaction_n = top;
        self.platens.bottom_reaction_n = bottom;
        if let Some((platen, i, overlap, r)) = large {
            self.warn_overlap(&format!("particle {i} and the {platen} platen"), overlap, r);
        }
    }

    /// Raises the Hertz range warning, once per run.
    fn warn_overlap(&mut self, what: &str, overlap_m: f64, radius_m: f64) {
        if self.overlap_warned {
            return;
        }
        self.overlap_warned = true;
        self.warnings.push(format!(
            "at t = {:.4e} s the contact of {what} overlaps by {overlap_m:.4e} m, {:.3} times \
             the radius {radius_m:.4e} m (more than {HERTZ_OVERLAP_WARNING_FRACTION}): Hertz \
             contact theory is out of its range, the contact forces are not reliable from here \
             on (warned once per run)",
            self.time_s,
            overlap_m / radius_m,
        ));
    }

    /// The observables of the current state.
    pub fn observables(&self) -> Observables {
        let mut o = Observables {
            time_s: self.time_s,
            reaction_force_n: self.platens.top_reaction_n,
            bottom_reaction_force_n: self.platens.bottom_reaction_n,
            applied_displacement_m: self.platens.displacement_m,
            kinetic_energy_j: self.particles.kinetic_energy_j(),
            ..Observables::default()
        };
        let mut first = true;
        let mut gapped = 0usize;
        for k in 0..self.bonds.len() {
            if !self.bonds.intact[k] {
                o.broken_bonds += 1;
                continue;
            }
            o.intact_bonds += 1;
            let s = self.bonds.loads[k].stresses(self.bonds.section[k].radius_m);
            let strain = bond_strain(
                self.bonds.section[k].length_m,
                self.bonds.current_length_m[k],
            );
            o.total_compressive_bond_stress_pa += s.compressive_pa;
            o.total_tensile_bond_stress_pa += s.tensile_pa;
            o.total_shear_bond_stress_pa += s.shear_pa;
            o.mean_bond_strain += strain;
            o.max_quadratic_mean_bond_stress_pa = o
                .max_quadratic_mean_bond_stress_pa
                .max(s.quadratic_mean_pa());
            if let Some(e) = bond_gap_strain(
                self.bonds.section[k].length_m,
                self.bonds.current_length_m[k],
                self.bond_gap_m(k),
            ) {
                gapped += 1;
                o.mean_bond_gap_strain += e;
                o.max_bond_gap_strain = o.max_bond_gap_strain.max(e);
            }
            if first {
                o.max_compressive_bond_stress_pa = s.compressive_pa;
                o.max_tensile_bond_stress_pa = s.tensile_pa;
                o.max_shear_bond_stress_pa = s.shear_pa;
                o.max_bond_strain = strain;
                first = false;
            } else {
                o.max_compressive_bond_stress_pa =
                    o.max_compressive_bond_stress_pa.max(s.compressive_pa);
                o.max_tensile_bond_stress_pa = o.max_tensile_bond_stress_pa.max(s.tensile_pa);
                o.max_shear_bond_stress_pa = o.max_shear_bond_stress_pa.max(s.shear_pa);
                o.max_bond_strain = o.max_bond_strain.max(strain);
            }
        }
        let (fragments, largest) = self.fragments();
        o.fragments = fragments;
        o.largest_fragment_mass_fraction = largest;
        if o.intact_bonds > 0 {
            o.mean_bond_strain /= o.intact_bonds as f64;
            if gapped > 0 {
                o.mean_bond_gap_strain /= gapped as f64;
            }
            o.peak_bond_stress_pa = o
                .max_compressive_bond_stress_pa
                .max(o.max_tensile_bond_stress_pa)
                .max(o.max_shear_bond_stress_pa);
        }
        o
    }

    /// Per-bond state.
    pub fn bond_reports(&self) -> Vec<BondReport> {
        (0..self.bonds.len())
            .map(|k| {
                let b = &self.bonds;
                let s = b.loads[k].stresses(b.section[k].radius_m);
                let gap_m = self.bond_gap_m(k);
                BondReport {
                    i: b.ends[k].0 as usize,
                    j: b.ends[k].1 as usize,
                    intact: b.intact[k],
                    length_m: b.section[k].length_m,
                    radius_m: b.section[k].radius_m,
                    current_length_m: b.current_length_m[k],
                    strain: bond_strain(b.section[k].length_m, b.current_length_m[k]),
                    compressive_stress_pa: s.compressive_pa,
                    tensile_stress_pa: s.tensile_pa,
                    shear_stress_pa: s.shear_pa,
                    gap_m,
                    gap_strain: bond_gap_strain(
                        b.section[k].length_m,
                        b.current_length_m[k],
                        gap_m,
                    ),
                    quadratic_mean_stress_pa: s.quadratic_mean_pa(),
                    loads: b.loads[k],
                }
            })
            .collect()
    }

    /// Printed gap l = L - r_i - r_j of bond `k` (m).
    fn bond_gap_m(&self, k: usize) -> f64 {
        let (i, j) = self.bonds.ends[k];
        bond_gap_m(
            self.bonds.section[k].length_m,
            self.particles.radius_m[i as usize],
            self.particles.radius_m[j as usize],
        )
    }

    /// The active contacts (particle pairs and particle-platen) with their forces, evaluated
    /// from the current positions and velocities with the contact model of the force loop
    /// (Hertz-Mindlin, SPEC.md section 3) on copies of the tangential histories (nothing
    /// changes). The dashpot term uses the end-of-step velocities, so the forces can differ
    /// from those of the step's own force evaluation by the damping change over the
    /// velocity update (about 1e-6 of the force in the quasi-static cube).
    pub fn contact_reports(&self) -> Vec<ContactReport> {
        let p = &self.particles;
        let mut out = Vec::new();
        for (k, &(i, j)) in self.neighbors.pairs.iter().enumerate() {
            let (i, j) = (i as usize, j as usize);
            let Some(c) = self.particle_contact(i, j) else {
                continue;
            };
            let (n, ri, overlap) = (c.normal, c.radius_i_m, c.overlap_m);
            let mut history = self.neighbors.history_m[k];
            let f = c
                .pair
                .evaluate(overlap, &n, &c.v_rel_m_s, &c.w_rel_rad_s, &mut history, 0.0);
            out.push(ContactReport {
                i: i.min(j),
                partner: ContactPartner::Particle(i.max(j)),
                point_m: p.position_m[i] + n * (ri - 0.5 * overlap),
                normal_force_n: f.normal_n,
                tangential_force_n: f.tangential_on_2_n.norm(),
            });
        }
        if !self.platens.enabled {
            return out;
        }
        let top_z = self.platens.top_z_m();
        let bottom_z = self.platens.bottom_z_m;
        let platen_v = -Vector3::z() * self.platens.velocity_m_s;
        for i in 0..p.len() {
            let r = p.radius_m[i];
            let z = p.position_m[i].z;
            let pair = self.platen_contact_pair(i);
            // As `platen_forces`: bottom normal +z, top normal -z, the top platen moving.
            for (overlap, n, v_platen, history, partner, plane_z) in [
                (
                    bottom_z - (z - r),
                    Vector3::z(),
                    Vector3::zeros(),
                    self.platens.bottom_history_m[i],
                    ContactPartner::BottomPlaten,
                    bottom_z,
                ),
                (
                    (z + r) - top_z,
                    -Vector3::z(),
                    platen_v,
                    self.platens.top_history_m[i],
                    ContactPartner::TopPlaten,
                    top_z,
                ),
            ] {
                if overlap <= 0.0 {
                    continue;
                }
                let v_rel =
                    p.velocity_m_s[i] + p.angular_velocity_rad_s[i].cross(&(-n * r)) - v_platen;
                let mut h = history;
                let f = pair.evaluate(
                    overlap,
                    &n,
                    &v_rel,
                    &p.angular_velocity_rad_s[i],
                    &mut h,
                    0.0,
                );
                let mut point = p.position_m[i];
                point.z = plane_z;
                out.push(ContactReport {
                    i,
                    partner,
                    point_m: point,
                    normal_force_n: f.normal_n,
                    tangential_force_n: f.tangential_on_2_n.norm(),
                });
            }
        }
        out
    }

    /// Per-particle state.
    pub fn particle_reports(&self) -> Vec<ParticleReport> {
        let p = &self.particles;
        (0..p.len())
            .map(|i| ParticleReport {
                position_m: p.position_m[i],
                displacement_m: p.position_m[i] - p.initial_position_m[i],
                velocity_m_s: p.velocity_m_s[i],
                angular_velocity_rad_s: p.angular_velocity_rad_s[i],
                radius_m: p.radius_m[i],
            })
            .collect()
    }

    /// Elastic energy stored in the intact bonds (J).
    pub fn bond_energy_j(&self) -> f64 {
        let p = &self.particles;
        let b = &self.bonds;
        (0..b.len())
            .filter(|&k| b.intact[k])
            .map(|k| {
                let (i, j) = (b.ends[k].0 as usize, b.ends[k].1 as usize);
                let d = bond::deformation(
                    &p.position_m[i],
                    &p.position_m[j],
                    &p.orientation[i],
                    &p.orientation[j],
                    &b.attach_i[k],
                    &b.attach_j[k],
                    b.section[k].length_m,
                );
                b.coefficients[k].strain_energy_j(&d)
            })
            .sum()
    }

    /// Checks the invariants a deserialized world must satisfy before it is stepped: valid
    /// parameters, one entry per particle in every per-particle array, one per bond in every
    /// per-bond array, bond and neighbour indices in range, finite positive time step and
    /// finite time. Returns the first violation.
    pub fn check_consistency(&self) -> Result<(), String> {
        self.params.validate().map_err(|e| e.to_string())?;
        let p = &self.particles;
        let n = p.position_m.len();
        let per_particle = [
            ("initial positions", p.initial_position_m.len()),
            ("velocities", p.velocity_m_s.len()),
            ("orientations", p.orientation.len()),
            ("angular velocities", p.angular_velocity_rad_s.len()),
            ("radii", p.radius_m.len()),
            ("masses", p.mass_kg.len()),
            ("forces", p.force_n.len()),
            ("torques", p.torque_n_m.len()),
            ("external forces", p.external_force_n.len()),
            ("external torques", p.external_torque_n_m.len()),
            ("constraints", p.constraint.len()),
            (
                "bottom platen histories",
                self.platens.bottom_history_m.len(),
            ),
            ("top platen histories", self.platens.top_history_m.len()),
        ];
        for (what, len) in per_particle {
            if len != n {
                return Err(format!("{len} {what} for {n} particles"));
            }
        }
        let b = &self.bonds;
        let m = b.ends.len();
        let per_bond = [
            ("sections", b.section.len()),
            ("coefficients", b.coefficients.len()),
            ("attachments at i", b.attach_i.len()),
            ("attachments at j", b.attach_j.len()),
            ("compressive strengths", b.compressive_strength_pa.len()),
            ("tensile strengths", b.tensile_strength_pa.len()),
            ("shear strengths", b.shear_strength_pa.len()),
            ("intact flags", b.intact.len()),
            ("loads", b.loads.len()),
            ("current lengths", b.current_length_m.len()),
        ];
        for (what, len) in per_bond {
            if len != m {
                return Err(format!("{len} bond {what} for {m} bonds"));
            }
        }
        let in_range = |&(i, j): &(u32, u32)| i != j && (i as usize) < n && (j as usize) < n;
        if let Some((i, j)) = b.ends.iter().find(|e| !in_range(e)) {
            return Err(format!(
                "bond ({i}, {j}) is not a pair of the {n} particles"
            ));
        }
        let nb = &self.neighbors;
        if let Some((i, j)) = nb.pairs.iter().find(|e| !in_range(e)) {
            return Err(format!(
                "neighbour pair ({i}, {j}) is not a pair of the {n} particles"
            ));
        }
        if nb.history_m.len() != nb.pairs.len() {
            return Err(format!(
                "{} contact histories for {} neighbour pairs",
                nb.history_m.len(),
                nb.pairs.len()
            ));
        }
        if !(self.dt_s.is_finite() && self.dt_s > 0.0) {
            return Err(format!("time step {} s is not finite and > 0", self.dt_s));
        }
        if !self.time_s.is_finite() {
            return Err(format!("time {} s is not finite", self.time_s));
        }
        Ok(())
    }

    /// The warnings raised since the last call (structure checks when the world was built,
    /// model-range checks while stepping), oldest first; the caller shows them to the user.
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    /// Number of fragments: connected clusters of particles through intact bonds.
    pub fn fragment_count(&self) -> usize {
        self.fragments().0
    }

    /// Fragments (connected clusters through intact bonds, union-find) and the mass fraction
    /// of the largest one.
    fn fragments(&self) -> (usize, f64) {
        let n = self.particles.len();
        let intact_bonds = self
            .bonds
            .ends
            .iter()
            .zip(&self.bonds.intact)
            .filter(|(_, &ok)| ok)
            .map(|(&(i, j), _)| (i as usize, j as usize));
        let (count, labels) = cluster_labels(n, intact_bonds);
        let mut mass = vec![0.0; n];
        for (label, m) in labels.iter().zip(&self.particles.mass_kg) {
            mass[*label] += m;
        }
        let total: f64 = self.particles.mass_kg.iter().sum();
        let largest = mass.iter().cloned().fold(0.0, f64::max);
        (count, if total > 0.0 { largest / total } else { 0.0 })
    }

    /// Rotates the whole world rigidly (positions about `centre`, orientations and
    /// velocities) by `rotation`; forces are re-evaluated. For objectivity checks.
    pub fn rotate_rigidly(&mut self, rotation: &UnitQuaternion<f64>, centre: &Vector3<f64>) {
        let p = &mut self.particles;
        for i in 0..p.len() {
            p.position_m[i] = centre + rotation * (p.position_m[i] - centre);
            p.orientation[i] = rotation * p.orientation[i];
            p.velocity_m_s[i] = rotation * p.velocity_m_s[i];
            p.angular_velocity_rad_s[i] = rotation * p.angular_velocity_rad_s[i];
        }
        self.compute_forces(0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_consistency_finds_mismatched_arrays_and_indices() {
        let params = Params::default();
        let structure = crate::structure::StructureKind::parse("doublet", None)
            .unwrap()
            .build(&params)
            .unwrap();
        let world = World::new(&params, &structure).unwrap();
        assert_eq!(world.check_consistency(), Ok(()));
        let mut w = world.clone();
        w.particles.radius_m.pop();
        assert!(w.check_consistency().unwrap_err().contains("radii"));
        let mut w = world.clone();
        w.bonds.ends[0] = (0, 7);
        assert!(w.check_consistency().unwrap_err().contains("bond (0, 7)"));
        let mut w = world.clone();
        w.bonds.intact.push(true);
        assert!(w.check_consistency().unwrap_err().contains("intact"));
        let mut w = world.clone();
        w.neighbors.pairs.push((1, 1));
        w.neighbors.history_m.push(Vector3::zeros());
        assert!(w
            .check_consistency()
            .unwrap_err()
            .contains("neighbour pair"));
        let mut w = world;
        w.dt_s = 0.0;
        assert!(w.check_consistency().unwrap_err().contains("time step"));
    }
}
