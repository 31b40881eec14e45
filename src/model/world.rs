//! The [`World`]: owns particles, bonds, contacts and platens, and advances them with
//! velocity Verlet (SPEC.md section 4). One entry point, [`World::advance`], moves the top
//! platen along a [`PlatenPath`] and integrates exactly to the end of the span.

use std::time::Instant;

use nalgebra::{SymmetricEigen, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::bond::{
    self, bond_gap_m, bond_gap_strain, bond_strain, reference_frame, BeamSection, Bonds, LocalLoads,
};
pub use super::bond_kernel::KernelPath;
use super::bond_kernel::{BondKernel, ForceBase};
use super::contact::{
    damping_ratio, effective_shear, effective_youngs, harmonic, ContactForce, ContactPair,
};
use super::neighbor::NeighborList;
use super::particles::{Constraint, Particles};
use super::platen::{PlatenPath, PlatenPlanes, PlatenSide, Platens};
use super::{ModelError, Params};
use crate::structure::{cluster_labels, Structure};

/// Contact overlap, as a fraction of the smaller radius of the pair (a platen counts as
/// infinite), beyond which the run warns once that Hertz theory is out of its range: at
/// delta = 0.1 R the contact radius sqrt(R delta) is already 0.32 R, far from the small-strain
/// contact Hertz assumes.
pub const HERTZ_OVERLAP_WARNING_FRACTION: f64 = 0.1;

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

/// A phase of the time step, as [`World::profile_steps`] times them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Velocity Verlet kicks and drift, the platen-held particles' motion.
    Integration,
    /// The force reset (external loads, gravity), TBBM bond forces and their accumulation
    /// (one pass of the bond kernel).
    Bonds,
    /// Particle-particle contacts, including the neighbour list.
    Contacts,
    /// Particle-platen contacts.
    Platens,
    /// Global damping, held particles' reactions.
    Other,
}

/// Wall time per phase of the time step (s), summed over the steps of
/// [`World::profile_steps`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PhaseTimes {
    /// Velocity Verlet kicks and drift, the platen-held particles' motion (s).
    pub integration_s: f64,
    /// The force reset, TBBM bond forces and their accumulation (s).
    pub bonds_s: f64,
    /// Particle-particle contacts, including neighbour-list updates (s).
    pub contacts_s: f64,
    /// Particle-platen contacts (s).
    pub platens_s: f64,
    /// Global damping, held particles' reactions (s).
    pub other_s: f64,
}

impl PhaseTimes {
    /// The sum of all phases (s).
    pub fn total_s(&self) -> f64 {
        self.integration_s + self.bonds_s + self.contacts_s + self.platens_s + self.other_s
    }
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
    /// The bond kernel's derived cache of the bonds (not state: rebuilt when needed).
    #[serde(skip)]
    pub(super) bond_kernel: BondKernel,
    /// Scratch buffer of per-pair contact contributions, meaningful where
    /// `pair_touching` is set (not state).
    #[serde(skip)]
    pair_forces: Vec<PairForce>,
    /// Scratch flags: the pair of the neighbour list touches this step (not state).
    #[serde(skip)]
    pair_touching: Vec<bool>,
    /// Scratch buffer of per-candidate platen contributions (not state).
    #[serde(skip)]
    platen_contacts: Vec<PlatenForce>,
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
            bond_kernel: BondKernel::default(),
            pair_forces: Vec::new(),
            pair_touching: Vec::new(),
            platen_contacts: Vec::new(),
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
        // Masses, inertias and constraints may have changed since the last call.
        self.particles.refresh_motion_factors();
        for k in 1..=n {
            let tau = if k == n { duration_s } else { k as f64 * h };
            let (u, v) = path.at(u0, tau, duration_s);
            self.step(h, u, v, k == 1, k == n);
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

    /// Runs `steps` time steps of the time step in use with the top platen moving down at
    /// `platen_speed_m_s` from where it is, and returns the wall time spent in each phase.
    /// For benchmarks (`benches/step.rs`): the same code path as [`Self::advance`], with a
    /// clock read at each phase boundary (about 20 ns each, 6 per step).
    pub fn profile_steps(&mut self, steps: u64, platen_speed_m_s: f64) -> PhaseTimes {
        let mut times = PhaseTimes::default();
        let h = self.dt_s;
        let mut last = Instant::now();
        let mut mark = |phase: Phase| {
            let now = Instant::now();
            let s = (now - last).as_secs_f64();
            last = now;
            match phase {
                Phase::Integration => times.integration_s += s,
                Phase::Bonds => times.bonds_s += s,
                Phase::Contacts => times.contacts_s += s,
                Phase::Platens => times.platens_s += s,
                Phase::Other => times.other_s += s,
            }
        };
        self.particles.refresh_motion_factors();
        for k in 0..steps {
            let u = self.platens.displacement_m + platen_speed_m_s * h;
            self.step_marked(h, u, platen_speed_m_s, k == 0, k + 1 == steps, &mut mark);
            self.time_s += h;
        }
        times
    }

    /// One velocity Verlet step of `h` seconds, ending with the platen at `u_m` moving at
    /// `v_m_s`: kick-drift, forces, kick. In a run of steps of the same `h`, the closing half
    /// kick of one step and the opening half kick and drift of the next are one pass: the
    /// `first` step of a run opens with the half kick and drift, the `last` one closes with
    /// the half kick, every other step ends with the full kick and the next drift.
    fn step(&mut self, h: f64, u_m: f64, v_m_s: f64, first: bool, last: bool) {
        self.step_marked(h, u_m, v_m_s, first, last, &mut |_| {});
    }

    /// [`Self::step`], calling `mark` at the end of each phase (a no-op outside
    /// [`Self::profile_steps`], inlined away).
    #[inline(always)]
    fn step_marked(
        &mut self,
        h: f64,
        u_m: f64,
        v_m_s: f64,
        first: bool,
        last: bool,
        mark: &mut impl FnMut(Phase),
    ) {
        if first {
            self.particles.kick_drift(h);
        }
        self.platens.displacement_m = u_m;
        self.platens.velocity_m_s = v_m_s;
        let p = &mut self.particles;
        for k in 0..p.held.len() {
            let i = p.held[k] as usize;
            if p.constraint[i] == Constraint::TopPlaten {
                p.position_m[i] = p.initial_position_m[i] - Vector3::z() * u_m;
                p.velocity_m_s[i] = -Vector3::z() * v_m_s;
            }
        }
        mark(Phase::Integration);
        self.compute_forces_marked(h, mark);
        if last {
            self.particles.kick(h);
        } else {
            self.particles.full_kick_drift(h);
        }
        self.steps += 1;
        mark(Phase::Integration);
    }

    /// Forces and torques at the current positions; `h` advances the tangential histories.
    /// Outside a step: the constraints may have changed, so the list of held particles is
    /// refreshed first.
    fn compute_forces(&mut self, h: f64) {
        self.particles.refresh_motion_factors();
        self.compute_forces_marked(h, &mut |_| {});
    }

    /// [`Self::compute_forces`], calling `mark` at the end of each phase.
    #[inline(always)]
    fn compute_forces_marked(&mut self, h: f64, mark: &mut impl FnMut(Phase)) {
        // The force reset and the bond forces in one pass of the kernel.
        self.bond_forces();
        mark(Phase::Bonds);
        let rebuilt = self.contact_forces(h);
        mark(Phase::Contacts);
        self.platen_forces(h, rebuilt);
        mark(Phase::Platens);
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
        // Reactions of particles held by the platens, in increasing order.
        for &i in &p.held {
            let i = i as usize;
            match p.constraint[i] {
                Constraint::TopPlaten => self.platens.top_reaction_n += p.force_n[i].z,
                Constraint::BottomPlaten => self.platens.bottom_reaction_n -= p.force_n[i].z,
                _ => {}
            }
        }
        mark(Phase::Other);
    }

    /// The force reset (external loads and gravity) and the TBBM bond forces of the intact
    /// bonds in the particles' accumulators, failing bonds broken (the bond kernel; the
    /// same bits for any thread count).
    fn bond_forces(&mut self) {
        let p = &mut self.particles;
        let base = ForceBase {
            external_force_n: &p.external_force_n,
            external_torque_n_m: &p.external_torque_n_m,
            mass_kg: &p.mass_kg,
            gravity_m_s2: self.params.gravity_m_s2,
        };
        self.bond_kernel.reset_and_accumulate(
            &mut self.bonds,
            &p.position_m,
            &p.orientation,
            &base,
            &mut p.force_n,
            &mut p.torque_n_m,
        );
    }

    /// Chooses the compiled bond kernel (`None`: the fastest one the CPU has, the default),
    /// for benchmarks and tests; every path gives the same bits. Not state.
    pub fn set_bond_kernel_path(&mut self, path: Option<KernelPath>) {
        self.bond_kernel.set_path(path);
    }

    /// The bond kernel path in use.
    pub fn bond_kernel_path(&self) -> KernelPath {
        self.bond_kernel.path()
    }

    /// Current centre distance of bond `k` (m).
    pub fn bond_current_length_m(&self, k: usize) -> f64 {
        let (i, j) = self.bonds.ends[k];
        let x = &self.particles.position_m;
        (x[j as usize] - x[i as usize]).norm()
    }

    /// Local end loads of bond `k` at the current particle state (zero for a broken bond),
    /// recomputed with the force law of the time step (total formulation: the same numbers
    /// as the step's own evaluation at these positions).
    pub fn bond_loads(&self, k: usize) -> LocalLoads {
        let b = &self.bonds;
        if !b.intact[k] {
            return LocalLoads::default();
        }
        b.coefficients[k].local_loads(&self.bond_deformation(k))
    }

    /// Co-rotated deformation of bond `k` at the current particle state (the force law's
    /// kinematics, `bond::deformation`), whether intact or not.
    pub fn bond_deformation(&self, k: usize) -> bond::BondDeformation {
        bond::deformation(&self.bond_geometry(k))
    }

    /// The geometry of bond `k` at the current particle state (what its deformation
    /// depends on).
    pub fn bond_geometry(&self, k: usize) -> bond::BondGeometry {
        let p = &self.particles;
        self.bonds.geometry(k, &p.position_m, &p.orientation)
    }

    /// The Hertz-Mindlin contact of particles i and j (SPEC.md section 3) at the current
    /// positions and velocities, or `None` when their spheres do not overlap: the contact
    /// constants, the overlap, the normal from i to j and the relative velocities of j
    /// against i at the contact point. One definition for the force loop and the reports.
    pub(super) fn particle_contact(&self, i: usize, j: usize) -> Option<ParticleContact> {
        particle_contact(&self.particles, &self.materials, &self.params, i, j)
    }

    /// The Hertz-Mindlin constants of particle i against a platen (R* = r_i, m* = m_i: the
    /// platen is flat and kinematic).
    pub(super) fn platen_contact_pair(&self, i: usize) -> ContactPair {
        platen_contact_pair(&self.particles, &self.materials, &self.params, i)
    }

    /// Hertz-Mindlin particle-particle contacts over the neighbour list: each pair's
    /// contribution in parallel (above [`PAIR_CHUNK`] pairs) into a per-pair buffer, then
    /// accumulated in pair order (the same bits for any thread count). Returns whether the
    /// neighbour list was rebuilt.
    fn contact_forces(&mut self, h: f64) -> bool {
        let rebuilt = self
            .neighbors
            .update(&self.particles.position_m, &self.particles.radius_m);
        let n_pairs = self.neighbors.pairs.len();
        self.pair_forces.resize(n_pairs, PairForce::default());
        self.pair_touching.resize(n_pairs, false);
        let (p, mat, params) = (&self.particles, &self.materials, &self.params);
        let pairs = &self.neighbors.pairs;
        let work = |start: usize,
                    history: &mut [Vector3<f64>],
                    touching: &mut [bool],
                    out: &mut [PairForce]| {
            for k in 0..history.len() {
                let (hist, out) = (&mut history[k], &mut out[k]);
                let (i, j) = pairs[start + k];
                let (i, j) = (i as usize, j as usize);
                // The squared-distance rejection of `particle_contact`, inlined here for
                // the common case of a neighbour that does not touch.
                let reach = (p.radius_m[i] + p.radius_m[j]) * (1.0 + 1e-12);
                let apart = (p.position_m[j] - p.position_m[i]).norm_squared() > reach * reach;
                let contact = if apart {
                    None
                } else {
                    particle_contact(p, mat, params, i, j)
                };
                let Some(c) = contact else {
                    // The history is reset when a contact ends (written only if non-zero).
                    if *hist != Vector3::zeros() {
                        *hist = Vector3::zeros();
                    }
                    touching[k] = false;
                    continue;
                };
                let (n, ri, rj) = (c.normal, c.radius_i_m, c.radius_j_m);
                let f = c
                    .pair
                    .evaluate(c.overlap_m, &n, &c.v_rel_m_s, &c.w_rel_rad_s, hist, h);
                touching[k] = true;
                *out = PairForce {
                    overlap_m: c.overlap_m,
                    force_on_j_n: f.force_on_2_n,
                    torque_on_j_n_m: (-n * rj).cross(&f.tangential_on_2_n)
                        + f.rolling_torque_on_2_n_m,
                    torque_on_i_n_m: (n * ri).cross(&(-f.tangential_on_2_n))
                        - f.rolling_torque_on_2_n_m,
                };
            }
        };
        let history = &mut self.neighbors.history_m;
        let touching = &mut self.pair_touching;
        let out = &mut self.pair_forces;
        if n_pairs >= 2 * PAIR_CHUNK {
            history
                .par_chunks_mut(PAIR_CHUNK)
                .zip(touching.par_chunks_mut(PAIR_CHUNK))
                .zip(out.par_chunks_mut(PAIR_CHUNK))
                .enumerate()
                .for_each(|(c, ((hi, to), ou))| work(c * PAIR_CHUNK, hi, to, ou));
        } else {
            work(0, history, touching, out);
        }
        for k in 0..n_pairs {
            // Only touching pairs' entries are read (and were written this step).
            if !self.pair_touching[k] {
                continue;
            }
            let c = self.pair_forces[k];
            let (i, j) = self.neighbors.pairs[k];
            let (i, j) = (i as usize, j as usize);
            let p = &mut self.particles;
            p.force_n[j] += c.force_on_j_n;
            p.force_n[i] -= c.force_on_j_n;
            p.torque_n_m[j] += c.torque_on_j_n_m;
            p.torque_n_m[i] += c.torque_on_i_n_m;
            let r_min = p.radius_m[i].min(p.radius_m[j]);
            if c.overlap_m > HERTZ_OVERLAP_WARNING_FRACTION * r_min && !self.overlap_warned {
                let what = format!("particles {i} and {j}");
                self.warn_overlap(&what, c.overlap_m, r_min);
            }
        }
        rebuilt
    }

    /// Hertz-Mindlin contacts with the two platens and their reaction forces, over the
    /// particles that can reach a platen ([`Platens::refresh_candidates`], refreshed with
    /// the neighbour list): each candidate's contacts in parallel (above [`PLATEN_CHUNK`]
    /// candidates) into a buffer, then accumulated in particle order (the same bits for any
    /// thread count, and as a loop over every particle).
    fn platen_forces(&mut self, h: f64, neighbours_rebuilt: bool) {
        if !self.platens.enabled {
            self.platens.top_reaction_n = 0.0;
            self.platens.bottom_reaction_n = 0.0;
            return;
        }
        // Reach of the candidate lists beyond a platen: every particle stays within half
        // the skin of the neighbour list's reference positions, so within a full skin of
        // where it was at any refresh in between.
        let skin = self.neighbors.skin_m;
        self.platens.refresh_candidates(
            &self.particles.position_m,
            &self.particles.radius_m,
            skin,
            neighbours_rebuilt,
        );
        let planes = self.platens.planes();
        let (p, mat, params) = (&self.particles, &self.materials, &self.params);
        let pl = &self.platens;
        let n_c = pl.candidates.len();
        self.platen_contacts.resize(n_c, PlatenForce::default());
        let work = |start: usize, out: &mut [PlatenForce]| {
            for (k, out) in out.iter_mut().enumerate() {
                let i = pl.candidates[start + k] as usize;
                let pair = platen_contact_pair(p, mat, params, i);
                // Each side a constant at its call (the matches on it fold away).
                let (b, t) = (PlatenSide::Bottom, PlatenSide::Top);
                let [ob, ot] = &mut out.sides;
                platen_side_force(ob, p, &pair, &planes, b, i, pl.history_m(b), h);
                platen_side_force(ot, p, &pair, &planes, t, i, pl.history_m(t), h);
            }
        };
        let out = &mut self.platen_contacts;
        if n_c >= 2 * PLATEN_CHUNK {
            out.par_chunks_mut(PLATEN_CHUNK)
                .enumerate()
                .for_each(|(c, ou)| work(c * PLATEN_CHUNK, ou));
        } else {
            work(0, out);
        }
        // Reactions positive in compression: the particles' forces along each platen's
        // normal, summed in candidate order.
        let mut reaction = [0.0; 2];
        // The first particle-platen overlap beyond the Hertz range (platen, particle,
        // overlap, radius), warned about after the loop.
        let mut large: Option<(&str, usize, f64, f64)> = None;
        let limit = if self.overlap_warned {
            f64::INFINITY
        } else {
            HERTZ_OVERLAP_WARNING_FRACTION
        };
        let p = &mut self.particles;
        let pl = &mut self.platens;
        for (k, c) in self.platen_contacts.iter().enumerate() {
            let i = pl.candidates[k] as usize;
            let r = p.radius_m[i];
            let (ob, ot) = (c.sides[0].overlap_m, c.sides[1].overlap_m);
            if large.is_none() && ob.max(ot) > limit * r {
                large = Some(if ob > ot {
                    ("bottom", i, ob, r)
                } else {
                    ("top", i, ot, r)
                });
            }
            let [rb, rt] = &mut reaction;
            let (b, t) = (PlatenSide::Bottom, PlatenSide::Top);
            add_platen_side(p, &mut pl.history_m_mut(b)[i], rb, &c.sides[0], b, i);
            add_platen_side(p, &mut pl.history_m_mut(t)[i], rt, &c.sides[1], t, i);
        }
        let [bottom, top] = reaction;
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
        self.observables_by(true)
    }

    /// [`Self::observables`] with the bond loads by the bond kernel where it is built
    /// (`use_kernel`), else by the scalar law.
    pub(super) fn observables_by(&self, use_kernel: bool) -> Observables {
        let mut o = Observables {
            time_s: self.time_s,
            reaction_force_n: self.platens.top_reaction_n,
            bottom_reaction_force_n: self.platens.bottom_reaction_n,
            applied_displacement_m: self.platens.displacement_m,
            kinetic_energy_j: self.particles.kinetic_energy_j(),
            ..Observables::default()
        };
        o.broken_bonds = self.bonds.intact.iter().filter(|&&ok| !ok).count();
        let mut first = true;
        let mut gapped = 0usize;
        // Every intact bond in bond order, with its local loads.
        let mut add = |k: usize, loads: LocalLoads| {
            o.intact_bonds += 1;
            let s = loads.stresses(self.bonds.section[k].radius_m);
            let current_length_m = self.bond_current_length_m(k);
            let strain = bond_strain(self.bonds.section[k].length_m, current_length_m);
            o.total_compressive_bond_stress_pa += s.compressive_pa;
            o.total_tensile_bond_stress_pa += s.tensile_pa;
            o.total_shear_bond_stress_pa += s.shear_pa;
            o.mean_bond_strain += strain;
            o.max_quadratic_mean_bond_stress_pa = o
                .max_quadratic_mean_bond_stress_pa
                .max(s.quadratic_mean_pa());
            if let Some(e) = bond_gap_strain(
                self.bonds.section[k].length_m,
                current_length_m,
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
        };
        // The loads by the bond kernel (in lanes) where it is built for these bonds, else
        // by the scalar law (the same bits: test `observables_by_the_kernel_are_the_scalar_law_s`).
        let p = &self.particles;
        if !use_kernel
            || !self.bond_kernel.each_local_loads(
                &self.bonds,
                &p.position_m,
                &p.orientation,
                &mut add,
            )
        {
            for k in 0..self.bonds.len() {
                if self.bonds.intact[k] {
                    add(k, self.bond_loads(k));
                }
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
                let loads = self.bond_loads(k);
                let current_length_m = self.bond_current_length_m(k);
                let s = loads.stresses(b.section[k].radius_m);
                let gap_m = self.bond_gap_m(k);
                BondReport {
                    i: b.ends[k].0 as usize,
                    j: b.ends[k].1 as usize,
                    intact: b.intact[k],
                    length_m: b.section[k].length_m,
                    radius_m: b.section[k].radius_m,
                    current_length_m,
                    strain: bond_strain(b.section[k].length_m, current_length_m),
                    compressive_stress_pa: s.compressive_pa,
                    tensile_stress_pa: s.tensile_pa,
                    shear_stress_pa: s.shear_pa,
                    gap_m,
                    gap_strain: bond_gap_strain(b.section[k].length_m, current_length_m, gap_m),
                    quadratic_mean_stress_pa: s.quadratic_mean_pa(),
                    loads,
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
        let planes = self.platens.planes();
        for i in 0..p.len() {
            let (r, z) = (p.radius_m[i], p.position_m[i].z);
            let pair = self.platen_contact_pair(i);
            for side in PlatenSide::BOTH {
                let overlap = planes.overlap_m(side, z, r);
                if overlap <= 0.0 {
                    continue;
                }
                let mut history = self.platens.history_m(side)[i];
                let (f, _) =
                    platen_contact_load(p, &pair, &planes, side, i, overlap, &mut history, 0.0);
                let mut point = p.position_m[i];
                point.z = planes.surface_z_m(side);
                out.push(ContactReport {
                    i,
                    partner: match side {
                        PlatenSide::Bottom => ContactPartner::BottomPlaten,
                        PlatenSide::Top => ContactPartner::TopPlaten,
                    },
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
        let b = &self.bonds;
        (0..b.len())
            .filter(|&k| b.intact[k])
            .map(|k| b.coefficients[k].strain_energy_j(&self.bond_deformation(k)))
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

/// Effective mass of a pair: constrained particles count as infinitely heavy.
fn effective_mass(p: &Particles, i: usize, j: usize) -> f64 {
    let m = |k: usize| {
        if p.constraint[k] == Constraint::Free {
            p.mass_kg[k]
        } else {
            f64::INFINITY
        }
    };
    let (mi, mj) = (m(i), m(j));
    if mi.is_infinite() && mj.is_infinite() {
        harmonic(p.mass_kg[i], p.mass_kg[j])
    } else {
        harmonic(mi, mj)
    }
}

/// [`World::particle_contact`] on the parts of the world it reads (for the parallel loop).
/// A squared-distance test first: a pair farther apart than (r_i + r_j)(1 + 1e-12) is
/// rejected without a sqrt (the margin leaves the exact test below to decide every pair
/// within round-off of touching, so the result is the same as without the test).
fn particle_contact(
    p: &Particles,
    mat: &ContactMaterials,
    params: &Params,
    i: usize,
    j: usize,
) -> Option<ParticleContact> {
    let d = p.position_m[j] - p.position_m[i];
    let (ri, rj) = (p.radius_m[i], p.radius_m[j]);
    let reach = (ri + rj) * (1.0 + 1e-12);
    if d.norm_squared() > reach * reach {
        return None;
    }
    let dist = d.norm();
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
        m_star_kg: effective_mass(p, i, j),
        beta: mat.pp_beta,
        friction: params.particle_friction,
        rolling_friction: params.rolling_friction,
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
fn platen_contact_pair(
    p: &Particles,
    mat: &ContactMaterials,
    params: &Params,
    i: usize,
) -> ContactPair {
    ContactPair {
        e_star_pa: mat.pl_e_star_pa,
        g_star_pa: mat.pl_g_star_pa,
        r_star_m: p.radius_m[i],
        m_star_kg: p.mass_kg[i],
        beta: mat.pl_beta,
        friction: params.platen_friction,
        rolling_friction: params.rolling_friction,
    }
}

/// What one touching particle pair adds to its two particles, computed in parallel and
/// accumulated in pair order ([`World::contact_forces`]).
#[derive(Debug, Clone, Copy, Default)]
struct PairForce {
    /// Overlap (m), for the Hertz range warning.
    overlap_m: f64,
    /// Force on j, the opposite on i (N).
    force_on_j_n: Vector3<f64>,
    /// Torque on j (N m).
    torque_on_j_n_m: Vector3<f64>,
    /// Torque on i (N m).
    torque_on_i_n_m: Vector3<f64>,
}

/// What the two platen contacts of a candidate particle add to it, computed in parallel and
/// accumulated in candidate order ([`World::platen_forces`]); indexed by [`PlatenSide`].
#[derive(Debug, Clone, Copy, Default)]
struct PlatenForce {
    sides: [PlatenSideForce; 2],
}

/// One platen contact of [`PlatenForce`].
#[derive(Debug, Clone, Copy, Default)]
struct PlatenSideForce {
    /// Overlap with the platen (m), > 0 when touching.
    overlap_m: f64,
    /// Force of the platen on the particle (N).
    force_n: Vector3<f64>,
    /// Torque of the platen on the particle (N m).
    torque_n_m: Vector3<f64>,
    /// The contact's tangential history after this step (m).
    history_m: Vector3<f64>,
}

/// The Hertz-Mindlin contact of particle i (body 2) with the platen on `side` (body 1,
/// flat and kinematic: R* = r_i, m* = m_i, SPEC.md section 3) at an overlap `overlap_m` > 0:
/// the contact force on the particle and its torque about the particle centre (N m);
/// `history` (m) is advanced over `h` (s). One evaluation for the force loop and the
/// reports.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn platen_contact_load(
    p: &Particles,
    pair: &ContactPair,
    planes: &PlatenPlanes,
    side: PlatenSide,
    i: usize,
    overlap_m: f64,
    history: &mut Vector3<f64>,
    h: f64,
) -> (ContactForce, Vector3<f64>) {
    let n = side.normal();
    let r = p.radius_m[i];
    // Velocity of the particle's contact point relative to the platen's.
    let v_rel = p.velocity_m_s[i] + p.angular_velocity_rad_s[i].cross(&(-n * r))
        - planes.velocity_m_s(side);
    let f = pair.evaluate(
        overlap_m,
        &n,
        &v_rel,
        &p.angular_velocity_rad_s[i],
        history,
        h,
    );
    let torque = (-n * r).cross(&f.tangential_on_2_n) + f.rolling_torque_on_2_n_m;
    (f, torque)
}

/// Sets `o` to the contact of candidate particle i with the platen on `side`
/// ([`platen_contact_load`] where they overlap), starting from its tangential history
/// `history_m[i]` (m).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn platen_side_force(
    o: &mut PlatenSideForce,
    p: &Particles,
    pair: &ContactPair,
    planes: &PlatenPlanes,
    side: PlatenSide,
    i: usize,
    history_m: &[Vector3<f64>],
    h: f64,
) {
    *o = PlatenSideForce {
        overlap_m: planes.overlap_m(side, p.position_m[i].z, p.radius_m[i]),
        ..PlatenSideForce::default()
    };
    if o.overlap_m > 0.0 {
        o.history_m = history_m[i];
        let (f, torque) =
            platen_contact_load(p, pair, planes, side, i, o.overlap_m, &mut o.history_m, h);
        o.force_n = f.force_on_2_n;
        o.torque_n_m = torque;
    }
}

/// Adds the platen contact `s` on `side` to particle i and its platen's `reaction` (N,
/// positive in compression: the force along the platen's normal), and keeps its tangential
/// `history` (reset when the contact has ended, written only if non-zero).
#[inline(always)]
fn add_platen_side(
    p: &mut Particles,
    history: &mut Vector3<f64>,
    reaction: &mut f64,
    s: &PlatenSideForce,
    side: PlatenSide,
    i: usize,
) {
    if s.overlap_m > 0.0 {
        p.force_n[i] += s.force_n;
        p.torque_n_m[i] += s.torque_n_m;
        *reaction += side.normal().z * s.force_n.z;
        *history = s.history_m;
    } else if *history != Vector3::zeros() {
        *history = Vector3::zeros();
    }
}

/// Neighbour pairs per parallel work item of the contact loop; below twice this it runs on
/// one thread.
const PAIR_CHUNK: usize = 4096;

/// Platen candidates per parallel work item; below twice this the platen loop runs on one
/// thread.
const PLATEN_CHUNK: usize = 256;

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
