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
use super::neighbor::{Moves, NeighborList, PairAdjacency};
use super::particles::{
    for_each_chunk, verlet_pass, Constraint, MotionChunk, ParticleConstants, Particles, Split,
    VerletStep,
};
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
    /// The force reset (external loads, gravity), TBBM bond forces and their accumulation
    /// (one pass of the bond kernel).
    Bonds,
    /// The neighbour list and the particle-particle contacts' evaluation.
    Contacts,
    /// The per-particle pass: the pair contacts' sums, the platen contacts, global damping,
    /// the velocity Verlet kicks and drift (and a run's first kick and drift).
    Particles,
    /// The platen-held particles' motion, the platen reactions, warnings.
    Other,
}

/// Wall time per phase of the time step (s), summed over the steps of
/// [`World::profile_steps`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PhaseTimes {
    /// The force reset, TBBM bond forces and their accumulation (s).
    pub bonds_s: f64,
    /// Neighbour-list updates and the particle-particle contacts' evaluation (s).
    pub contacts_s: f64,
    /// The per-particle pass: pair-contact sums, platen contacts, global damping, velocity
    /// Verlet kicks and drift (s).
    pub particles_s: f64,
    /// The platen-held particles' motion, the platen reactions, warnings (s).
    pub other_s: f64,
}

impl PhaseTimes {
    /// The sum of all phases (s).
    pub fn total_s(&self) -> f64 {
        self.bonds_s + self.contacts_s + self.particles_s + self.other_s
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
    /// Number of touching pairs in `pair_touching` (not state).
    #[serde(skip)]
    pairs_touching: usize,
    /// The neighbour pairs of each particle, for the per-particle sums of the pair
    /// contacts; refreshed from the neighbour list when a pair touches (not state).
    #[serde(skip)]
    pair_adjacency: PairAdjacency,
    /// Scratch buffer of what each platen candidate adds to the reactions (not state).
    #[serde(skip)]
    platen_sums: Vec<PlatenSum>,
    /// Within a run of steps: whether the last drift moved a particle by more than half the
    /// neighbour skin (the neighbour list's staleness test, made in the drift pass); `None`
    /// outside a run or after a pass without drift (then the list tests the positions
    /// itself). Not state.
    #[serde(skip)]
    neighbors_moved: Option<bool>,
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

/// The bond sums and extremes of [`World::observables`] over the intact bonds, in bond
/// order: kept in a local (not in the `Observables` being built) so that the per-bond work
/// stays in registers.
#[derive(Default)]
struct BondTotals {
    count: usize,
    gapped: usize,
    total_compressive_pa: f64,
    total_tensile_pa: f64,
    total_shear_pa: f64,
    strain_sum: f64,
    max_quadratic_mean_pa: f64,
    gap_strain_sum: f64,
    max_gap_strain: f64,
    max_compressive_pa: f64,
    max_tensile_pa: f64,
    max_shear_pa: f64,
    max_strain: f64,
}

impl BondTotals {
    /// Adds intact bond `k` of `w` with its local end loads `loads`.
    #[inline(always)]
    fn add(&mut self, w: &World, k: usize, loads: LocalLoads) {
        let section = &w.bonds.section[k];
        let s = loads.stresses(section.radius_m);
        let current_length_m = w.bond_current_length_m(k);
        let strain = bond_strain(section.length_m, current_length_m);
        self.total_compressive_pa += s.compressive_pa;
        self.total_tensile_pa += s.tensile_pa;
        self.total_shear_pa += s.shear_pa;
        self.strain_sum += strain;
        self.max_quadratic_mean_pa = self.max_quadratic_mean_pa.max(s.quadratic_mean_pa());
        if let Some(e) = bond_gap_strain(section.length_m, current_length_m, w.bond_gap_m(k)) {
            self.gapped += 1;
            self.gap_strain_sum += e;
            self.max_gap_strain = self.max_gap_strain.max(e);
        }
        if self.count == 0 {
            self.max_compressive_pa = s.compressive_pa;
            self.max_tensile_pa = s.tensile_pa;
            self.max_shear_pa = s.shear_pa;
            self.max_strain = strain;
        } else {
            self.max_compressive_pa = self.max_compressive_pa.max(s.compressive_pa);
            self.max_tensile_pa = self.max_tensile_pa.max(s.tensile_pa);
            self.max_shear_pa = self.max_shear_pa.max(s.shear_pa);
            self.max_strain = self.max_strain.max(strain);
        }
        self.count += 1;
    }

    /// Writes the sums and extremes into `o` (whose bond fields are still their defaults).
    fn write_into(&self, o: &mut Observables) {
        o.intact_bonds = self.count;
        o.total_compressive_bond_stress_pa = self.total_compressive_pa;
        o.total_tensile_bond_stress_pa = self.total_tensile_pa;
        o.total_shear_bond_stress_pa = self.total_shear_pa;
        o.mean_bond_strain = self.strain_sum;
        o.max_quadratic_mean_bond_stress_pa = self.max_quadratic_mean_pa;
        o.mean_bond_gap_strain = self.gap_strain_sum;
        o.max_bond_gap_strain = self.max_gap_strain;
        o.max_compressive_bond_stress_pa = self.max_compressive_pa;
        o.max_tensile_bond_stress_pa = self.max_tensile_pa;
        o.max_shear_bond_stress_pa = self.max_shear_pa;
        o.max_bond_strain = self.max_strain;
    }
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
            pairs_touching: 0,
            pair_adjacency: PairAdjacency::default(),
            platen_sums: Vec::new(),
            neighbors_moved: None,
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
    /// clock read at each phase boundary (about 20 ns each, 5 per step).
    pub fn profile_steps(&mut self, steps: u64, platen_speed_m_s: f64) -> PhaseTimes {
        let mut times = PhaseTimes::default();
        let h = self.dt_s;
        let mut last = Instant::now();
        let mut mark = |phase: Phase| {
            let now = Instant::now();
            let s = (now - last).as_secs_f64();
            last = now;
            match phase {
                Phase::Bonds => times.bonds_s += s,
                Phase::Contacts => times.contacts_s += s,
                Phase::Particles => times.particles_s += s,
                Phase::Other => times.other_s += s,
            }
        };
        self.particles.refresh_motion_factors();
        self.neighbors_moved = None;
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
            self.neighbors_moved = None;
            mark(Phase::Particles);
        }
        self.platens.displacement_m = u_m;
        self.platens.velocity_m_s = v_m_s;
        let p = &mut self.particles;
        let moves = self.neighbors.moves();
        for k in 0..p.held.len() {
            let i = p.held[k] as usize;
            if p.constraint[i] == Constraint::TopPlaten {
                p.position_m[i] = p.initial_position_m[i] - Vector3::z() * u_m;
                p.velocity_m_s[i] = -Vector3::z() * v_m_s;
                // The drift's staleness test covers these particles' old positions only.
                if let Some(moved) = &mut self.neighbors_moved {
                    *moved |= moves.moved(i, &p.position_m[i]);
                }
            }
        }
        mark(Phase::Other);
        self.forces_and_motion(h, Some(VerletStep::new(h, true, !last)), mark);
        self.steps += 1;
    }

    /// Forces and torques at the current positions; `h` advances the tangential histories.
    /// Outside a step: the constraints may have changed, so the list of held particles is
    /// refreshed first.
    fn compute_forces(&mut self, h: f64) {
        self.particles.refresh_motion_factors();
        self.neighbors_moved = None;
        self.forces_and_motion(h, None, &mut |_| {});
    }

    /// The forces and torques at the current state, then the velocity Verlet passes
    /// `verlet` (none outside a step), calling `mark` at the end of each phase. Three
    /// passes, each in parallel for large worlds: the bond kernel (with the force reset),
    /// the pair contacts into a per-pair buffer, and one pass over the particles that adds
    /// the pair contacts (gathered per particle in pair order), the platen contacts and
    /// the damping and integrates. Every particle sees the additions of a loop over the
    /// bonds, then the pairs, then both platens (bottom first), then the damping: the same
    /// bits for any thread count.
    #[inline(always)]
    fn forces_and_motion(
        &mut self,
        h: f64,
        verlet: Option<VerletStep>,
        mark: &mut impl FnMut(Phase),
    ) {
        // The force reset and the bond forces in one pass of the kernel.
        self.bond_forces();
        mark(Phase::Bonds);
        let rebuilt = self.contact_forces(h);
        mark(Phase::Contacts);
        self.particle_pass(h, rebuilt, verlet);
        mark(Phase::Particles);
        self.reactions();
        mark(Phase::Other);
    }

    /// The force reset (external loads and gravity) and the TBBM bond forces of the intact
    /// bonds in the particles' accumulators, failing bonds broken (the bond kernel; the
    /// same bits for any thread count).
    fn bond_forces(&mut self) {
        let p = &mut self.particles;
        // Without external loads (the flag is refreshed with the motion factors before
        // every run of steps) the reset reads the masses only.
        let none: &[Vector3<f64>] = &[];
        let loaded = !p.no_external_loads;
        let base = ForceBase {
            external_force_n: if loaded { &p.external_force_n } else { none },
            external_torque_n_m: if loaded { &p.external_torque_n_m } else { none },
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

    /// Chooses the compiled bond kernel and particle pass (`None`: the fastest one the CPU
    /// has, the default), for benchmarks and tests; every path gives the same bits. Not
    /// state.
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
        let p = &self.particles;
        platen_contact_pair(&self.materials, &self.params, p.radius_m[i], p.mass_kg[i])
    }

    /// Hertz-Mindlin particle-particle contacts over the neighbour list: each pair's
    /// contribution in parallel (above [`PAIR_CHUNK`] pairs) into a per-pair buffer, added
    /// to the particles by [`Self::particle_pass`]. The neighbour list tests its staleness
    /// itself unless the drift has done so (`neighbors_moved`). Returns whether the
    /// neighbour list was rebuilt.
    fn contact_forces(&mut self, h: f64) -> bool {
        let (x, r) = (&self.particles.position_m, &self.particles.radius_m);
        let rebuilt = match self.neighbors_moved.take() {
            Some(moved) => self.neighbors.update_known(x, r, moved),
            None => self.neighbors.update(x, r),
        };
        let n_pairs = self.neighbors.pairs.len();
        self.pair_forces.resize(n_pairs, PairForce::default());
        self.pair_touching.resize(n_pairs, false);
        self.neighbors
            .ensure_touch_reach2_m2(&self.particles.radius_m);
        let (p, mat, params) = (&self.particles, &self.materials, &self.params);
        let reach2 = &self.neighbors.touch_reach2_m2;
        let pairs = &self.neighbors.pairs;
        let warn = !self.overlap_warned;
        let x = &p.position_m[..];
        // A chunk's touching pairs and the first of them (pair index) beyond the Hertz range.
        let work = |start: usize,
                    history: &mut [Vector3<f64>],
                    touching: &mut [bool],
                    out: &mut [PairForce]|
         -> (usize, Option<usize>) {
            let (mut count, mut large) = (0, None);
            // The chunk's slices cut to one length: indexed by k without bounds checks
            // (the common case, a neighbour that does not touch, is the squared-distance
            // test and the history test alone).
            let len = history.len();
            let (pairs, reach2) = (&pairs[start..start + len], &reach2[start..start + len]);
            let (touching, out) = (&mut touching[..len], &mut out[..len]);
            for k in 0..len {
                let (i, j) = pairs[k];
                let (hist, out) = (&mut history[k], &mut out[k]);
                let (i, j) = (i as usize, j as usize);
                // The squared-distance rejection of `particle_contact` (the same square, kept
                // per pair), inlined here for the common case of a neighbour that does not
                // touch.
                let apart = (x[j] - x[i]).norm_squared() > reach2[k];
                let contact = if apart {
                    None
                } else {
                    particle_contact(p, mat, params, i, j)
                };
                let Some(c) = contact else {
                    // The history is reset when a contact ends (written only if non-zero).
                    // `*hist != 0` in one test: the components' bits or-ed without the sign
                    // bit are zero exactly when each is +0 or -0 (NaN counts as non-zero).
                    let bits = hist.x.to_bits() | hist.y.to_bits() | hist.z.to_bits();
                    if bits << 1 != 0 {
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
                count += 1;
                if warn
                    && large.is_none()
                    && c.overlap_m > HERTZ_OVERLAP_WARNING_FRACTION * ri.min(rj)
                {
                    large = Some(start + k);
                }
                *out = PairForce {
                    force_on_j_n: f.force_on_2_n,
                    torque_on_j_n_m: (-n * rj).cross(&f.tangential_on_2_n)
                        + f.rolling_torque_on_2_n_m,
                    torque_on_i_n_m: (n * ri).cross(&(-f.tangential_on_2_n))
                        - f.rolling_torque_on_2_n_m,
                    overlap_m: c.overlap_m,
                };
            }
            (count, large)
        };
        let history = &mut self.neighbors.history_m;
        let touching = &mut self.pair_touching;
        let out = &mut self.pair_forces;
        // The chunks' counts added and the first large overlap over all of them: the same
        // for any thread count.
        let (count, large) = if n_pairs >= 2 * PAIR_CHUNK {
            history
                .par_chunks_mut(PAIR_CHUNK)
                .zip(touching.par_chunks_mut(PAIR_CHUNK))
                .zip(out.par_chunks_mut(PAIR_CHUNK))
                .enumerate()
                .map(|(c, ((hi, to), ou))| work(c * PAIR_CHUNK, hi, to, ou))
                .reduce(
                    || (0, None),
                    |(ca, la), (cb, lb)| (ca + cb, la.into_iter().chain(lb).min()),
                )
        } else {
            work(0, history, touching, out)
        };
        self.pairs_touching = count;
        if let Some(k) = large {
            let (i, j) = self.neighbors.pairs[k];
            let (i, j) = (i as usize, j as usize);
            let r_min = self.particles.radius_m[i].min(self.particles.radius_m[j]);
            let overlap = self.pair_forces[k].overlap_m;
            self.warn_overlap(&format!("particles {i} and {j}"), overlap, r_min);
        }
        rebuilt
    }

    /// The pass over the particles that completes their forces and moves them (in parallel
    /// above [`super::particles::PARTICLE_CHUNK`] particles, each on its own): adds the
    /// touching pairs of [`Self::contact_forces`] in pair order (over the pair adjacency),
    /// the Hertz-Mindlin contacts with the two platens of the particles that can reach one
    /// ([`Platens::refresh_candidates`], refreshed with the neighbour list; their reaction
    /// terms into a per-candidate buffer for [`Self::reactions`]) and global damping, then
    /// makes the velocity Verlet passes `verlet` with the completed force and, if they
    /// drift, the neighbour list's staleness test for the next step.
    fn particle_pass(&mut self, h: f64, neighbours_rebuilt: bool, verlet: Option<VerletStep>) {
        let pl = &mut self.platens;
        if pl.enabled {
            // Reach of the candidate lists beyond a platen: every particle stays within half
            // the skin of the neighbour list's reference positions, so within a full skin of
            // where it was at any refresh in between.
            let skin = self.neighbors.skin_m;
            let p = &self.particles;
            pl.refresh_candidates(&p.position_m, &p.radius_m, skin, neighbours_rebuilt);
        }
        let n = self.particles.len();
        let pairs_touch = self.pairs_touching > 0;
        if pairs_touch {
            self.pair_adjacency.refresh(&mut self.neighbors, n);
        }
        let planes = pl.planes();
        let candidates: &[u32] = if pl.enabled { &pl.candidates } else { &[] };
        self.platen_sums
            .resize(candidates.len(), PlatenSum::default());
        let (motion, consts) = self.particles.motion_mut();
        let chunk = PassChunk {
            motion,
            bottom_history_m: &mut pl.bottom_history_m,
            top_history_m: &mut pl.top_history_m,
            candidates,
            platen_sums: &mut self.platen_sums,
        };
        let pass = ParticlePass {
            consts,
            mat: &self.materials,
            params: &self.params,
            planes,
            h,
            pairs: pairs_touch.then_some((
                &self.pair_adjacency,
                &self.pair_touching[..],
                &self.pair_forces[..],
            )),
            moves: self.neighbors.moves(),
            verlet,
            h_verlet: verlet.map_or(0.0, |v| v.dt_s()),
            path: self.bond_kernel.path(),
        };
        let moved = for_each_chunk(chunk, &|c: PassChunk| pass.run(c));
        self.neighbors_moved = verlet.filter(|v| v.drifts()).map(|_| moved);
    }

    /// The platen reactions (positive in compression) of the last force evaluation: the
    /// platen contacts' forces along each platen's normal, summed in candidate order, then
    /// the forces on the particles held by a platen, in increasing order; the Hertz range
    /// warning for the first candidate beyond it.
    fn reactions(&mut self) {
        let mut reaction = [0.0; 2];
        let pl = &self.platens;
        if pl.enabled {
            // The first particle-platen overlap beyond the Hertz range (platen, particle,
            // overlap, radius), warned about after the loop.
            let mut large: Option<(&str, usize, f64, f64)> = None;
            let limit = if self.overlap_warned {
                f64::INFINITY
            } else {
                HERTZ_OVERLAP_WARNING_FRACTION
            };
            for (c, &i) in self.platen_sums.iter().zip(&pl.candidates) {
                let i = i as usize;
                let [ob, ot] = c.overlap_m;
                if large.is_none() && ob.max(ot) > limit * self.particles.radius_m[i] {
                    let r = self.particles.radius_m[i];
                    large = Some(if ob > ot {
                        ("bottom", i, ob, r)
                    } else {
                        ("top", i, ot, r)
                    });
                }
                let sides = reaction.iter_mut().zip(c.overlap_m).zip(c.reaction_n);
                for ((total, overlap), term) in sides {
                    if overlap > 0.0 {
                        *total += term;
                    }
                }
            }
            if let Some((platen, i, overlap, r)) = large {
                self.warn_overlap(&format!("particle {i} and the {platen} platen"), overlap, r);
            }
        }
        let [mut bottom, mut top] = reaction;
        // Reactions of particles held by the platens, in increasing order.
        let p = &self.particles;
        for &i in &p.held {
            let i = i as usize;
            match p.constraint[i] {
                Constraint::TopPlaten => top += p.force_n[i].z,
                Constraint::BottomPlaten => bottom -= p.force_n[i].z,
                _ => {}
            }
        }
        self.platens.top_reaction_n = top;
        self.platens.bottom_reaction_n = bottom;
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
    /// (`use_kernel`: those the last quasi-static call kept while the world holds its
    /// equilibrium, `World::observed_bond_loads`, else a kernel pass), else by the scalar
    /// law; the fragments by the quasi-static layout while it fits (the same values).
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
        // Every intact bond in bond order, with its local loads, summed in a local
        // `BondTotals` (the same operations in the same order as into `o` directly).
        let mut t = BondTotals::default();
        // The loads by the bond kernel (in lanes) where it is built for these bonds, else
        // by the scalar law (the same bits: test `observables_by_the_kernel_are_the_scalar_law_s`).
        let p = &self.particles;
        if let Some(loads) = self.observed_bond_loads().filter(|_| use_kernel) {
            // The loads of the quasi-static equilibrium the world holds (the kernel's bits).
            t = self.bond_totals_of(loads);
        } else if !use_kernel
            || !self.bond_kernel.each_local_loads(
                &self.bonds,
                &p.position_m,
                &p.orientation,
                |k, l| t.add(self, k, l),
            )
        {
            for k in 0..self.bonds.len() {
                if self.bonds.intact[k] {
                    t.add(self, k, self.bond_loads(k));
                }
            }
        }
        let gapped = t.gapped;
        t.write_into(&mut o);
        let (fragments, largest) = self
            .fragments_by_layout()
            .unwrap_or_else(|| self.fragments());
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

    /// [`BondTotals`] over the intact bonds with their local end loads `loads` (one per
    /// bond, in bond order), in a local of its own (not borrowed by a closure, so it can
    /// stay in registers).
    #[inline(never)]
    fn bond_totals_of(&self, loads: &[LocalLoads]) -> BondTotals {
        let mut t = BondTotals::default();
        for (k, &l) in loads.iter().enumerate() {
            if self.bonds.intact[k] {
                t.add(self, k, l);
            }
        }
        t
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
    #[inline]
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
                let (v, w) = (&p.velocity_m_s[i], &p.angular_velocity_rad_s[i]);
                let (f, _) =
                    platen_contact_load(&pair, &planes, side, r, v, w, overlap, &mut history, 0.0);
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
        let largest = largest_fragment_mass_fraction(labels, &self.particles.mass_kg);
        (count, largest)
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

/// The mass of the heaviest fragment over the total mass (0 without mass), the fragments
/// given by one label per particle (each label < the particle count); each fragment's mass
/// is summed in particle order. Shared by [`World::fragments`] and the quasi-static
/// solver's `fragments_by_layout`, so both give the same bits.
pub(super) fn largest_fragment_mass_fraction(
    labels: impl IntoIterator<Item = usize>,
    mass_kg: &[f64],
) -> f64 {
    let mut mass = vec![0.0; mass_kg.len()];
    for (label, m) in labels.into_iter().zip(mass_kg) {
        mass[label] += m;
    }
    let total: f64 = mass_kg.iter().sum();
    let largest = mass.iter().cloned().fold(0.0, f64::max);
    if total > 0.0 {
        largest / total
    } else {
        0.0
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
    mat: &ContactMaterials,
    params: &Params,
    radius_m: f64,
    mass_kg: f64,
) -> ContactPair {
    ContactPair {
        e_star_pa: mat.pl_e_star_pa,
        g_star_pa: mat.pl_g_star_pa,
        r_star_m: radius_m,
        m_star_kg: mass_kg,
        beta: mat.pl_beta,
        friction: params.platen_friction,
        rolling_friction: params.rolling_friction,
    }
}

/// What one touching particle pair adds to its two particles, computed in parallel
/// ([`World::contact_forces`]) and added per particle in pair order
/// ([`World::particle_pass`]).
#[derive(Debug, Clone, Copy, Default)]
struct PairForce {
    /// Force on j, the opposite on i (N).
    force_on_j_n: Vector3<f64>,
    /// Torque on j (N m).
    torque_on_j_n_m: Vector3<f64>,
    /// Torque on i (N m).
    torque_on_i_n_m: Vector3<f64>,
    /// Overlap (m), for the Hertz range warning.
    overlap_m: f64,
}

/// What the two platen contacts of a candidate particle add to the platen reactions
/// ([`World::reactions`]), indexed by [`PlatenSide`].
#[derive(Debug, Clone, Copy, Default)]
struct PlatenSum {
    /// Overlap with each platen (m), > 0 when touching.
    overlap_m: [f64; 2],
    /// The contact force along the platen's normal (N), positive in compression; set where
    /// touching.
    reaction_n: [f64; 2],
}

/// The Hertz-Mindlin contact of a particle (body 2) of radius `radius_m`, velocity `v` and
/// angular velocity `w` with the platen on `side` (body 1, flat and kinematic: R* = r_i,
/// m* = m_i, SPEC.md section 3) at an overlap `overlap_m` > 0: the contact force on the
/// particle and its torque about the particle centre (N m); `history` (m) is advanced over
/// `h` (s). One evaluation for the force loop and the reports.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn platen_contact_load(
    pair: &ContactPair,
    planes: &PlatenPlanes,
    side: PlatenSide,
    radius_m: f64,
    v: &Vector3<f64>,
    w: &Vector3<f64>,
    overlap_m: f64,
    history: &mut Vector3<f64>,
    h: f64,
) -> (ContactForce, Vector3<f64>) {
    let n = side.normal();
    let r = radius_m;
    // Velocity of the particle's contact point relative to the platen's.
    let v_rel = v + w.cross(&(-n * r)) - planes.velocity_m_s(side);
    let f = pair.evaluate(overlap_m, &n, &v_rel, w, history, h);
    let torque = (-n * r).cross(&f.tangential_on_2_n) + f.rolling_torque_on_2_n_m;
    (f, torque)
}

/// The arrays [`World::particle_pass`] writes for the particles `start..start + len` of
/// its [`MotionChunk`], and the platen candidates among them.
struct PassChunk<'a> {
    motion: MotionChunk<'a>,
    /// Tangential histories with the bottom platen (m).
    bottom_history_m: &'a mut [Vector3<f64>],
    /// Tangential histories with the top platen (m).
    top_history_m: &'a mut [Vector3<f64>],
    /// The platen candidates among the particles, ascending.
    candidates: &'a [u32],
    /// Their reaction terms.
    platen_sums: &'a mut [PlatenSum],
}

impl Split for PassChunk<'_> {
    fn len(&self) -> usize {
        self.motion.len()
    }

    fn split_at(self, mid: usize) -> (Self, Self) {
        let end = self.motion.start + mid;
        let c = self.candidates.partition_point(|&i| (i as usize) < end);
        let (m0, m1) = self.motion.split_at(mid);
        let (b0, b1) = self.bottom_history_m.split_at_mut(mid);
        let (t0, t1) = self.top_history_m.split_at_mut(mid);
        let (c0, c1) = self.candidates.split_at(c);
        let (s0, s1) = self.platen_sums.split_at_mut(c);
        (
            PassChunk {
                motion: m0,
                bottom_history_m: b0,
                top_history_m: t0,
                candidates: c0,
                platen_sums: s0,
            },
            PassChunk {
                motion: m1,
                bottom_history_m: b1,
                top_history_m: t1,
                candidates: c1,
                platen_sums: s1,
            },
        )
    }
}

/// What [`World::particle_pass`] reads, shared by its chunks.
struct ParticlePass<'a> {
    consts: ParticleConstants<'a>,
    mat: &'a ContactMaterials,
    params: &'a Params,
    planes: PlatenPlanes,
    /// Step over which the tangential histories advance (s).
    h: f64,
    /// The pair adjacency, touching flags and pair forces; `None` when no pair touches.
    pairs: Option<(&'a PairAdjacency, &'a [bool], &'a [PairForce])>,
    moves: Moves<'a>,
    verlet: Option<VerletStep>,
    /// The Verlet step (s) of `verlet`.
    h_verlet: f64,
    /// The compiled lane width and instruction set of the Verlet passes (the bond
    /// kernel's).
    path: KernelPath,
}

/// [`ParticlePass::run_with`] completes the forces only.
const NO_VERLET: u8 = 0;
/// [`ParticlePass::run_with`] closes the step with the half kick.
const KICK: u8 = 1;
/// [`ParticlePass::run_with`] makes the full kick and the next drift.
const KICK_DRIFT: u8 = 2;

impl ParticlePass<'_> {
    /// The pass over the particles of `c`; returns whether the drift moved one of them by
    /// more than half the neighbour skin. Dispatches to [`Self::run_with`] compiled for the
    /// case at hand (the per-particle tests of what the pass does fold away).
    fn run(&self, c: PassChunk) -> bool {
        let pairs = self.pairs.is_some();
        let damped = self.params.global_damping_per_s > 0.0;
        match (self.verlet.map(|v| v.drifts()), pairs, damped) {
            (None, p, d) => self.dispatch::<NO_VERLET>(c, p, d),
            (Some(false), p, d) => self.dispatch::<KICK>(c, p, d),
            (Some(true), p, d) => self.dispatch::<KICK_DRIFT>(c, p, d),
        }
    }

    /// [`Self::run`] for the Verlet mode `MODE`.
    #[inline(always)]
    fn dispatch<const MODE: u8>(&self, c: PassChunk, pairs: bool, damped: bool) -> bool {
        match (pairs, damped) {
            (false, false) => self.run_with::<MODE, false, false>(c),
            (false, true) => self.run_with::<MODE, false, true>(c),
            (true, false) => self.run_with::<MODE, true, false>(c),
            (true, true) => self.run_with::<MODE, true, true>(c),
        }
    }

    /// The pass with the Verlet mode `MODE` ([`NO_VERLET`], [`KICK`], [`KICK_DRIFT`]), with
    /// or without touching pairs (`PAIRS`) and global damping (`DAMPED`): the forces
    /// completed particle by particle (only the platen candidates without pairs and
    /// damping), then the Verlet passes in lanes of particles ([`verlet_pass`]).
    #[inline(always)]
    fn run_with<const MODE: u8, const PAIRS: bool, const DAMPED: bool>(
        &self,
        c: PassChunk,
    ) -> bool {
        let damping = self.params.global_damping_per_s;
        let consts = &self.consts;
        let PassChunk {
            mut motion,
            bottom_history_m,
            top_history_m,
            candidates,
            platen_sums,
        } = c;
        let start = motion.start;
        if PAIRS || DAMPED {
            let mut next = 0;
            for (k, m) in motion.iter_mut().enumerate() {
                let i = start + k;
                let (mut force, mut torque) = (*m.force_n, *m.torque_n_m);
                // Whether anything was added (else the accumulators keep their values).
                let mut added = false;
                if let (true, Some((adjacency, touching, pair_forces))) = (PAIRS, self.pairs) {
                    for &e in adjacency.of(i) {
                        let pk = (e >> 1) as usize;
                        if !touching[pk] {
                            continue;
                        }
                        let f = &pair_forces[pk];
                        if e & 1 == 1 {
                            force += f.force_on_j_n;
                            torque += f.torque_on_j_n_m;
                        } else {
                            force -= f.force_on_j_n;
                            torque += f.torque_on_i_n_m;
                        }
                        added = true;
                    }
                }
                let (v, w) = (&*m.velocity_m_s, &*m.angular_velocity_rad_s);
                if candidates.get(next).is_some_and(|&c| c as usize == i) {
                    let histories = [&mut bottom_history_m[k], &mut top_history_m[k]];
                    let kinematics = (m.position_m.z, v, w);
                    let sum = &mut platen_sums[next];
                    added |=
                        self.platen_loads(i, kinematics, histories, sum, &mut force, &mut torque);
                    next += 1;
                }
                if DAMPED && consts.constraint[i] == Constraint::Free {
                    // Only free particles: held ones move with the platens, and their
                    // reaction must not include an artificial drag.
                    force -= v * (damping * consts.mass_kg[i]);
                    torque -= w * (damping * consts.inertia_kg_m2[i]);
                    added = true;
                }
                if added {
                    *m.force_n = force;
                    *m.torque_n_m = torque;
                }
            }
        } else {
            for (&ci, sum) in candidates.iter().zip(platen_sums.iter_mut()) {
                let i = ci as usize;
                let k = i - start;
                let (mut force, mut torque) = (motion.force_n[k], motion.torque_n_m[k]);
                let v = &motion.velocity_m_s[k];
                let w = &motion.angular_velocity_rad_s[k];
                let kinematics = (motion.position_m[k].z, v, w);
                let histories = [&mut bottom_history_m[k], &mut top_history_m[k]];
                if self.platen_loads(i, kinematics, histories, sum, &mut force, &mut torque) {
                    motion.force_n[k] = force;
                    motion.torque_n_m[k] = torque;
                }
            }
        }
        if MODE == NO_VERLET {
            return false;
        }
        let step = VerletStep::new(self.h_verlet, true, MODE == KICK_DRIFT);
        let moves = (MODE == KICK_DRIFT).then_some(&self.moves);
        verlet_pass(self.path, &step, motion, moves)
    }

    /// The contacts of particle `i` (at height `z` (m), velocity `v`, angular velocity `w`)
    /// with both platens, bottom first, added to `force` and `torque`; `histories` are its
    /// tangential histories with each (reset where a contact has ended), `sum` its reaction
    /// terms. Returns whether a contact added anything.
    #[inline(always)]
    fn platen_loads(
        &self,
        i: usize,
        (z, v, w): (f64, &Vector3<f64>, &Vector3<f64>),
        histories: [&mut Vector3<f64>; 2],
        sum: &mut PlatenSum,
        force: &mut Vector3<f64>,
        torque: &mut Vector3<f64>,
    ) -> bool {
        let consts = &self.consts;
        let (r, mass) = (consts.radius_m[i], consts.mass_kg[i]);
        let pair = platen_contact_pair(self.mat, self.params, r, mass);
        let [bottom, top] = histories;
        let mut added = false;
        // Each side a constant at its call (the matches on it fold away).
        for (side, history) in [(PlatenSide::Bottom, bottom), (PlatenSide::Top, top)] {
            let overlap = self.planes.overlap_m(side, z, r);
            sum.overlap_m[side as usize] = overlap;
            if overlap > 0.0 {
                let (f, tq) = platen_contact_load(
                    &pair,
                    &self.planes,
                    side,
                    r,
                    v,
                    w,
                    overlap,
                    history,
                    self.h,
                );
                *force += f.force_on_2_n;
                *torque += tq;
                added = true;
                sum.reaction_n[side as usize] = side.normal().z * f.force_on_2_n.z;
            } else if *history != Vector3::zeros() {
                // The history is reset when a contact ends (written only if non-zero).
                *history = Vector3::zeros();
            }
        }
        added
    }
}

/// Neighbour pairs per parallel work item of the contact loop; below twice this it runs on
/// one thread.
const PAIR_CHUNK: usize = 4096;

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
