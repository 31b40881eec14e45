//! The variable table of the FMU: the single source of truth for names, value references,
//! types, causalities, variabilities, units, start values and descriptions. The committed
//! `modelDescription/modelDescription.xml`, the GUID ([`super::model_description`]) and
//! `documentation/index.html` ([`super::documentation`]) are all generated from it
//! (STYLE.md, "One source of truth").
//!
//! Owns: [`VARIABLES`], [`UNITS`], the lookups and [`format_real`]. Start values of the
//! material parameters come from [`Params::default`]; nothing here holds per-instance state.
//!
//! To add a variable: append a row to [`VARIABLES`] with a new value reference (never reuse
//! or renumber one: scripts and process models depend on them), add its unit to [`UNITS`] if
//! new, run `cargo run --bin write_model_description` and commit the regenerated XML.

use crate::model::{Observables, Params};

pub use super::documentation::documentation_html;
pub use super::model_description::{guid, model_description_xml};

/// `modelIdentifier` and `modelName`.
pub const MODEL_IDENTIFIER: &str = "AgglomerateCompression";

/// The default of the `structure` parameter.
pub const DEFAULT_STRUCTURE: &str = "cubic_tetrahedral";

/// Start value of the input `platen_displacement` (m).
pub const PLATEN_DISPLACEMENT_START_M: f64 = 0.0;

/// DefaultExperiment: start time (s).
pub const DEFAULT_START_TIME_S: f64 = 0.0;
/// DefaultExperiment: stop time (s); a compression to 1 mm at 2 mm/s.
pub const DEFAULT_STOP_TIME_S: f64 = 0.5;
/// DefaultExperiment: communication step (s).
pub const DEFAULT_STEP_SIZE_S: f64 = 1e-3;
/// The loading rate of the reference experiment (m/s), for the documentation.
pub const REFERENCE_LOADING_RATE_M_S: f64 = 2e-3;

/// FMI base type of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    /// `fmi2Real` (f64).
    Real,
    /// `fmi2Integer` (i32).
    Integer,
    /// `fmi2Boolean`.
    Boolean,
    /// `fmi2String`.
    String,
}

impl VarType {
    /// The XML element name.
    pub fn name(self) -> &'static str {
        match self {
            VarType::Real => "Real",
            VarType::Integer => "Integer",
            VarType::Boolean => "Boolean",
            VarType::String => "String",
        }
    }
}

/// FMI 2.0 causality.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// Fixed or tunable parameter set by the environment.
    Parameter,
    /// Input set by the environment.
    Input,
    /// Output computed by the FMU.
    Output,
}

impl Causality {
    /// The XML attribute value.
    pub fn name(self) -> &'static str {
        match self {
            Causality::Parameter => "parameter",
            Causality::Input => "input",
            Causality::Output => "output",
        }
    }
}

/// FMI 2.0 variability.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    /// Set before initialization, constant afterwards.
    Fixed,
    /// Changes only at communication points (required for Integer, Boolean, String).
    Discrete,
    /// Real, may change continuously.
    Continuous,
}

impl Variability {
    /// The XML attribute value.
    pub fn name(self) -> &'static str {
        match self {
            Variability::Fixed => "fixed",
            Variability::Discrete => "discrete",
            Variability::Continuous => "continuous",
        }
    }
}

/// FMI 2.0 `initial` attribute (omitted for inputs, where the standard forbids it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Initial {
    /// The start value is the value (parameters).
    Exact,
    /// Computed by the FMU during initialization (outputs; no start value).
    Calculated,
}

impl Initial {
    /// The XML attribute value.
    pub fn name(self) -> &'static str {
        match self {
            Initial::Exact => "exact",
            Initial::Calculated => "calculated",
        }
    }
}

/// Where a variable's value lives in the model; the instance reads and writes values through
/// this, so the table also decides the behaviour of `fmi2Get*` / `fmi2Set*`.
#[derive(Debug, Clone, Copy)]
pub enum Binding {
    /// The input `platen_displacement` (m).
    PlatenDisplacement,
    /// A Real output taken from [`Observables`].
    RealOutput(fn(&Observables) -> f64),
    /// An Integer output taken from [`Observables`].
    IntegerOutput(fn(&Observables) -> usize),
    /// A Real field of [`Params`].
    RealParam {
        /// Reads the field.
        get: fn(&Params) -> f64,
        /// Writes the field.
        set: fn(&mut Params, f64),
    },
    /// [`Params::seed`], exposed as a non-negative Integer.
    Seed,
    /// The `structure` String parameter.
    Structure,
    /// The `solver` String parameter ([`Params::solver`]).
    Solver,
    /// The `vtk_output_dir` String parameter (export settings, not part of [`Params`]).
    VtkOutputDir,
    /// The `vtk_interval` Real parameter (s).
    VtkInterval,
    /// The `bond_csv_displacements` String parameter.
    BondCsvDisplacements,
    /// The `threads` Integer parameter (0 = one thread per core, in the instance's pool).
    Threads,
}

/// One row of the variable table.
#[derive(Debug, Clone, Copy)]
pub struct Variable {
    /// Variable name (the interface contract: never rename).
    pub name: &'static str,
    /// Value reference (unique over all types; never renumber).
    pub value_reference: u32,
    /// Base type.
    pub var_type: VarType,
    /// Causality.
    pub causality: Causality,
    /// Variability.
    pub variability: Variability,
    /// `initial` attribute; `None` for the input.
    pub initial: Option<Initial>,
    /// Unit name (must be in [`UNITS`]); `None` for unitless Integer / String variables.
    pub unit: Option<&'static str>,
    /// One-line description.
    pub description: &'static str,
    /// Where the value lives.
    pub binding: Binding,
}

/// A start value, typed.
#[derive(Debug, Clone, PartialEq)]
pub enum StartValue {
    /// Real start.
    Real(f64),
    /// Integer start.
    Integer(i64),
    /// String start.
    String(String),
}

impl StartValue {
    /// The XML attribute text (Reals round-trip exactly, see [`format_real`]).
    pub fn to_xml_text(&self) -> String {
        match self {
            StartValue::Real(x) => format_real(*x),
            StartValue::Integer(i) => i.to_string(),
            StartValue::String(s) => s.clone(),
        }
    }
}

impl Variable {
    /// The start value, derived from [`Params::default`] for parameters; `None` for outputs.
    pub fn start(&self) -> Option<StartValue> {
        match self.binding {
            Binding::PlatenDisplacement => Some(StartValue::Real(PLATEN_DISPLACEMENT_START_M)),
            Binding::RealOutput(_) | Binding::IntegerOutput(_) => None,
            Binding::RealParam { get, .. } => Some(StartValue::Real(get(&Params::default()))),
            Binding::Seed => Some(StartValue::Integer(Params::default().seed as i64)),
            Binding::Structure => Some(StartValue::String(DEFAULT_STRUCTURE.to_string())),
            Binding::Solver => Some(StartValue::String(
                Params::default().solver.name().to_string(),
            )),
            Binding::VtkOutputDir | Binding::BondCsvDisplacements => {
                Some(StartValue::String(String::new()))
            }
            Binding::VtkInterval => Some(StartValue::Real(0.0)),
            Binding::Threads => Some(StartValue::Integer(0)),
        }
    }

    /// Whether the variable can change the outputs: false for the export settings and the
    /// thread count (results are bitwise identical for every thread count), which are
    /// therefore not dependencies of the initial unknowns in `<ModelStructure>`.
    pub fn affects_outputs(&self) -> bool {
        !matches!(
            self.binding,
            Binding::VtkOutputDir
                | Binding::VtkInterval
                | Binding::BondCsvDisplacements
                | Binding::Threads
        )
    }

    /// 1-based index in `<ModelVariables>` (the numbering of `<ModelStructure>`).
    pub fn index(&self) -> usize {
        VARIABLES
            .iter()
            .position(|v| v.value_reference == self.value_reference)
            .expect("a variable of the table")
            + 1
    }
}

/// A unit of `<UnitDefinitions>` with its SI base-unit exponents.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Unit {
    /// Unit name as used in `unit="..."`.
    pub name: &'static str,
    /// Exponent of kg.
    pub kg: i32,
    /// Exponent of m.
    pub m: i32,
    /// Exponent of s.
    pub s: i32,
}

/// Every unit a variable may use; only the used ones are written to the XML.
pub const UNITS: &[Unit] = &[
    Unit {
        name: "m",
        kg: 0,
        m: 1,
        s: 0,
    },
    Unit {
        name: "s",
        kg: 0,
        m: 0,
        s: 1,
    },
    Unit {
        name: "N",
        kg: 1,
        m: 1,
        s: -2,
    },
    Unit {
        name: "Pa",
        kg: 1,
        m: -1,
        s: -2,
    },
    Unit {
        name: "J",
        kg: 1,
        m: 2,
        s: -2,
    },
    Unit {
        name: "kg/m3",
        kg: 1,
        m: -3,
        s: 0,
    },
    Unit {
        name: "m/s",
        kg: 0,
        m: 1,
        s: -1,
    },
    Unit {
        name: "m/s2",
        kg: 0,
        m: 1,
        s: -2,
    },
    Unit {
        name: "1/s",
        kg: 0,
        m: 0,
        s: -1,
    },
    Unit {
        name: "1",
        kg: 0,
        m: 0,
        s: 0,
    },
];

macro_rules! real_output {
    ($vr:expr, $name:literal, $field:ident, $unit:literal, $desc:literal) => {
        Variable {
            name: $name,
            value_reference: $vr,
            var_type: VarType::Real,
            causality: Causality::Output,
            variability: Variability::Continuous,
            initial: Some(Initial::Calculated),
            unit: Some($unit),
            description: $desc,
            binding: Binding::RealOutput(|o| o.$field),
        }
    };
}

macro_rules! integer_output {
    ($vr:expr, $name:literal, $field:ident, $desc:literal) => {
        Variable {
            name: $name,
            value_reference: $vr,
            var_type: VarType::Integer,
            causality: Causality::Output,
            variability: Variability::Discrete,
            initial: Some(Initial::Calculated),
            unit: None,
            description: $desc,
            binding: Binding::IntegerOutput(|o| o.$field),
        }
    };
}

macro_rules! real_param {
    ($vr:expr, $name:literal, $field:ident, $unit:literal, $desc:literal) => {
        Variable {
            name: $name,
            value_reference: $vr,
            var_type: VarType::Real,
            causality: Causality::Parameter,
            variability: Variability::Fixed,
            initial: Some(Initial::Exact),
            unit: Some($unit),
            description: $desc,
            binding: Binding::RealParam {
                get: |p| p.$field,
                set: |p, v| p.$field = v,
            },
        }
    };
}

/// The variable table, in `<ModelVariables>` order.
pub static VARIABLES: &[Variable] = &[
    // --- input ---
    Variable {
        name: "platen_displacement",
        value_reference: 1,
        var_type: VarType::Real,
        causality: Causality::Input,
        variability: Variability::Continuous,
        initial: None,
        unit: Some("m"),
        description: "Top platen travel from first contact with the highest particle, positive down \
                      (>= 0). Within a step the platen moves linearly from where it is to this value, \
                      reaching it at the end of the step; with input derivatives set it follows \
                      u + du/dt tau + d2u/dt2 tau^2/2 instead",
        binding: Binding::PlatenDisplacement,
    },
    // --- outputs ---
    real_output!(
        101,
        "reaction_force",
        reaction_force_n,
        "N",
        "Force of the particles on the top platen, positive in compression"
    ),
    real_output!(
        102,
        "peak_bond_stress",
        peak_bond_stress_pa,
        "Pa",
        "Largest of max_compressive_bond_stress, max_tensile_bond_stress and max_shear_bond_stress over intact bonds (0 without intact bonds)"
    ),
    real_output!(
        103,
        "applied_displacement",
        applied_displacement_m,
        "m",
        "Where the top platen actually is (displacement from first contact, positive down)"
    ),
    real_output!(
        104,
        "bottom_reaction_force",
        bottom_reaction_force_n,
        "N",
        "Force of the particles on the bottom platen, positive in compression"
    ),
    real_output!(
        105,
        "max_compressive_bond_stress",
        max_compressive_bond_stress_pa,
        "Pa",
        "Largest compressive bond stress sigma_C (axial plus bending) over intact bonds"
    ),
    real_output!(
        106,
        "max_tensile_bond_stress",
        max_tensile_bond_stress_pa,
        "Pa",
        "Largest tensile bond stress sigma_T (axial plus bending) over intact bonds"
    ),
    real_output!(
        107,
        "max_shear_bond_stress",
        max_shear_bond_stress_pa,
        "Pa",
        "Largest bond shear stress tau (shear force plus torsion) over intact bonds"
    ),
    real_output!(
        108,
        "max_bond_strain",
        max_bond_strain,
        "1",
        "Largest bond strain |L - L_now| / L (initial length L, current length L_now) over intact bonds"
    ),
    integer_output!(
        109,
        "intact_bonds",
        intact_bonds,
        "Number of intact bonds"
    ),
    integer_output!(
        110,
        "broken_bonds",
        broken_bonds,
        "Number of broken bonds"
    ),
    real_output!(
        111,
        "kinetic_energy",
        kinetic_energy_j,
        "J",
        "Translational plus rotational kinetic energy of all particles"
    ),
    real_output!(
        112,
        "total_compressive_bond_stress",
        total_compressive_bond_stress_pa,
        "Pa",
        "Sum over intact bonds of each bond's compressive stress sigma_Cmax (0 without intact bonds)"
    ),
    real_output!(
        113,
        "total_tensile_bond_stress",
        total_tensile_bond_stress_pa,
        "Pa",
        "Sum over intact bonds of each bond's tensile stress sigma_Tmax (0 without intact bonds)"
    ),
    real_output!(
        114,
        "total_shear_bond_stress",
        total_shear_bond_stress_pa,
        "Pa",
        "Sum over intact bonds of each bond's shear stress tau_max (0 without intact bonds)"
    ),
    real_output!(
        115,
        "mean_bond_strain",
        mean_bond_strain,
        "1",
        "Mean bond strain |L - L_now| / L over intact bonds (0 without intact bonds)"
    ),
    integer_output!(
        116,
        "fragments",
        fragments,
        "Number of fragments: connected clusters of particles through intact bonds (a lone particle is a fragment)"
    ),
    real_output!(
        117,
        "largest_fragment_mass_fraction",
        largest_fragment_mass_fraction,
        "1",
        "Mass of the largest fragment over the total particle mass"
    ),
    real_output!(
        118,
        "max_bond_gap_strain",
        max_bond_gap_strain,
        "1",
        "Largest bond gap strain |L - L_now| / l over intact bonds, l = L - r_i - r_j the printed gap between the particle surfaces"
    ),
    real_output!(
        119,
        "mean_bond_gap_strain",
        mean_bond_gap_strain,
        "1",
        "Mean bond gap strain |L - L_now| / l over intact bonds (0 without intact bonds)"
    ),
    real_output!(
        120,
        "max_quadratic_mean_bond_stress",
        max_quadratic_mean_bond_stress_pa,
        "Pa",
        "Largest quadratic-mean bond stress sqrt((sigma_Cmax^2 + sigma_Tmax^2 + tau_max^2) / 3) over intact bonds"
    ),
    // --- parameters ---
    Variable {
        name: "structure",
        value_reference: 201,
        var_type: VarType::String,
        causality: Causality::Parameter,
        variability: Variability::Fixed,
        initial: Some(Initial::Exact),
        unit: None,
        description: "Agglomerate: cubic_tetrahedral (91 particles), spherical_random (120 particles), \
                      doublet (2 particles), diamond_block_N (the cube's diamond lattice with N = 1 \
                      ... 50 cells per edge, ((2N+1)^3+1)/2 + 4N^3 - 4 particles and 16N^3 bonds: \
                      diamond_block_2 is cubic_tetrahedral, diamond_block_16 has 34,349 \
                      particles), or a path to a CSV structure file (a relative path is \
                      looked up in the working directory first, then in the FMU resources folder)",
        binding: Binding::Structure,
    },
    Variable {
        name: "seed",
        value_reference: 202,
        var_type: VarType::Integer,
        causality: Causality::Parameter,
        variability: Variability::Fixed,
        initial: Some(Initial::Exact),
        unit: None,
        description: "Seed of the random generators (spherical_random packing, bond strength scatter), >= 0",
        binding: Binding::Seed,
    },
    real_param!(
        203,
        "time_step",
        time_step_s,
        "s",
        "DEM time step; 0 = automatic (time_step_safety_factor x critical step); a value above the critical step is refused"
    ),
    real_param!(
        210,
        "particle_radius",
        particle_radius_m,
        "m",
        "Primary particle radius r_p (built-in structures; a structure file may give its own radii)"
    ),
    real_param!(
        211,
        "particle_density",
        particle_density_kg_m3,
        "kg/m3",
        "Particle density"
    ),
    real_param!(
        212,
        "particle_youngs_modulus",
        particle_youngs_modulus_pa,
        "Pa",
        "Particle Young's modulus E_p"
    ),
    real_param!(
        213,
        "particle_poisson_ratio",
        particle_poisson_ratio,
        "1",
        "Particle Poisson's ratio, in (-1, 0.5)"
    ),
    real_param!(
        214,
        "particle_friction",
        particle_friction,
        "1",
        "Static friction coefficient, particle-particle"
    ),
    real_param!(
        215,
        "particle_restitution",
        particle_restitution,
        "1",
        "Coefficient of restitution, particle-particle, in (0, 1]"
    ),
    real_param!(
        216,
        "bond_youngs_modulus",
        bond_youngs_modulus_pa,
        "Pa",
        "Bond Young's modulus E_b (calibrated from doublet tests)"
    ),
    real_param!(
        217,
        "bond_poisson_ratio",
        bond_poisson_ratio,
        "1",
        "Bond Poisson's ratio; G_b = E_b / (2 (1 + nu_b))"
    ),
    real_param!(
        218,
        "bond_radius_multiplier",
        bond_radius_multiplier,
        "1",
        "Bond radius r_b / r_p, in (0, 1]"
    ),
    real_param!(
        219,
        "bond_compressive_strength",
        bond_compressive_strength_pa,
        "Pa",
        "Bond compressive strength (mean)"
    ),
    real_param!(
        220,
        "bond_tensile_strength",
        bond_tensile_strength_pa,
        "Pa",
        "Bond tensile strength (mean)"
    ),
    real_param!(
        221,
        "bond_shear_strength",
        bond_shear_strength_pa,
        "Pa",
        "Bond shear strength (mean)"
    ),
    real_param!(
        222,
        "bond_strength_cov",
        bond_strength_cov,
        "1",
        "Coefficient of variation of the bond strengths (normal, truncated at 0); 0 = every bond has the mean"
    ),
    real_param!(
        223,
        "bond_shear_coefficient",
        bond_shear_coefficient,
        "1",
        "Timoshenko shear coefficient kappa of the bond section (0.9 for a circle)"
    ),
    real_param!(
        224,
        "bond_contact_radius",
        bond_contact_radius_m,
        "m",
        "Bonding contact radius: pairs with centre distance <= 2 x this are bonded; 0 = the structure's default (2.15e-3 m cubic, 2.28e-3 m spherical)"
    ),
    real_param!(
        225,
        "platen_shear_modulus",
        platen_shear_modulus_pa,
        "Pa",
        "Platen shear modulus"
    ),
    real_param!(
        226,
        "platen_poisson_ratio",
        platen_poisson_ratio,
        "1",
        "Platen Poisson's ratio, in (-1, 0.5)"
    ),
    real_param!(
        227,
        "platen_friction",
        platen_friction,
        "1",
        "Static friction coefficient, platen-particle"
    ),
    real_param!(
        228,
        "platen_restitution",
        platen_restitution,
        "1",
        "Coefficient of restitution, platen-particle, in (0, 1]"
    ),
    real_param!(
        229,
        "rolling_friction",
        rolling_friction,
        "1",
        "Rolling friction coefficient (constant directional torque model); 0 = none"
    ),
    real_param!(
        230,
        "gravity",
        gravity_m_s2,
        "m/s2",
        "Gravitational acceleration along -z; 0 = no gravity"
    ),
    real_param!(
        231,
        "time_step_safety_factor",
        time_step_safety_factor,
        "1",
        "Safety factor applied to the critical time step for the automatic time step, in (0, 1]"
    ),
    real_param!(
        232,
        "doublet_gap",
        doublet_gap_m,
        "m",
        "Surface gap between the two particles of the doublet structure"
    ),
    real_param!(
        233,
        "global_damping",
        global_damping_per_s,
        "1/s",
        "Mass-proportional viscous damping rate on particle velocities; 0 = none (not part of the published model)"
    ),
    real_param!(
        234,
        "max_platen_speed",
        max_platen_speed_m_s,
        "m/s",
        "Largest accepted platen speed within a communication step; a faster command (a sudden jump of platen_displacement) is refused with fmi2Error (not fmi2Discard: no shorter step can meet a speed limit) and nothing moves"
    ),
    Variable {
        name: "solver",
        value_reference: 235,
        var_type: VarType::String,
        causality: Causality::Parameter,
        variability: Variability::Fixed,
        initial: Some(Initial::Exact),
        unit: None,
        description: "explicit: explicit time integration through every communication step \
                      (dynamics, breakage, rate effects); quasi_static: the static equilibrium \
                      for the platen position at the end of every step (kinetic_energy 0, no \
                      speed limit), switching to explicit for the rest of the run at the onset \
                      of the first bond failure; any other value is refused",
        binding: Binding::Solver,
    },
    // --- export and execution settings (not model parameters: they do not change results) ---
    Variable {
        name: "vtk_output_dir",
        value_reference: 301,
        var_type: VarType::String,
        causality: Causality::Parameter,
        variability: Variability::Fixed,
        initial: Some(Initial::Exact),
        unit: None,
        description: "Folder for the ParaView time series (agglomerate.pvd indexing agglomerate_NNNNNN.vtp \
                      and platens_NNNNNN.vtp; created if needed; a relative path is looked up in the \
                      working directory first, then in the FMU resources folder, else created in \
                      the working directory); empty = nothing is written",
        binding: Binding::VtkOutputDir,
    },
    Variable {
        name: "vtk_interval",
        value_reference: 302,
        var_type: VarType::Real,
        causality: Causality::Parameter,
        variability: Variability::Fixed,
        initial: Some(Initial::Exact),
        unit: Some("s"),
        description: "Simulated time between VTK frames (>= 0): a frame is written at the end of \
                      initialization and at the end of every fmi2DoStep after which at least this \
                      much time has passed since the last frame; 0 = a frame every communication step",
        binding: Binding::VtkInterval,
    },
    Variable {
        name: "bond_csv_displacements",
        value_reference: 303,
        var_type: VarType::String,
        causality: Causality::Parameter,
        variability: Variability::Fixed,
        initial: Some(Initial::Exact),
        unit: None,
        description: "Comma-separated platen displacements in m (e.g. 2e-4,5e-4,1e-3): when \
                      applied_displacement first reaches one at the end of an fmi2DoStep, the \
                      per-bond table bonds_u<value as written>.csv is written into vtk_output_dir \
                      (or the current working directory if that is empty); empty = none",
        binding: Binding::BondCsvDisplacements,
    },
    Variable {
        name: "threads",
        value_reference: 304,
        var_type: VarType::Integer,
        causality: Causality::Parameter,
        variability: Variability::Fixed,
        initial: Some(Initial::Exact),
        unit: None,
        description: "Worker threads of this instance's own thread pool for the bond force loop \
                      (0 = one per core); every call of the instance runs in this pool, which fmi2FreeInstance joins; results are bitwise identical for every value",
        binding: Binding::Threads,
    },
];

/// The variable with value reference `vr`.
pub fn by_value_reference(vr: u32) -> Option<&'static Variable> {
    VARIABLES.iter().find(|v| v.value_reference == vr)
}

/// The variable named `name`.
pub fn by_name(name: &str) -> Option<&'static Variable> {
    VARIABLES.iter().find(|v| v.name == name)
}

/// The unit named `name`.
pub fn unit(name: &str) -> Option<&'static Unit> {
    UNITS.iter().find(|u| u.name == name)
}

/// Formats a Real so that parsing the text gives back the same bits: Rust's shortest
/// round-trip formatting, positional between 1e-3 and 1e7, scientific otherwise.
pub fn format_real(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || (1e-3..1e7).contains(&a) || !x.is_finite() {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;
    #[test]
    fn names_and_value_references_are_unique() {
        let mut names = HashSet::new();
        let mut vrs = HashSet::new();
        for v in VARIABLES {
            assert!(names.insert(v.name), "duplicate name {}", v.name);
            assert!(
                vrs.insert(v.value_reference),
                "duplicate vr {}",
                v.value_reference
            );
            assert!(
                v.name
                    .chars()
                    .all(|c| c.is_ascii_lowercase() || c == '_' || c.is_ascii_digit()),
                "{}",
                v.name
            );
        }
    }

    #[test]
    fn interface_contract_of_fmi_md() {
        let check = |name: &str, ty: VarType, c: Causality, unit: Option<&str>| {
            let v = by_name(name).unwrap_or_else(|| panic!("{name} missing"));
            assert_eq!((v.var_type, v.causality, v.unit), (ty, c, unit), "{name}");
        };
        use Causality::*;
        use VarType::*;
        check("platen_displacement", Real, Input, Some("m"));
        check("reaction_force", Real, Output, Some("N"));
        check("peak_bond_stress", Real, Output, Some("Pa"));
        check("applied_displacement", Real, Output, Some("m"));
        check("bottom_reaction_force", Real, Output, Some("N"));
        check("max_compressive_bond_stress", Real, Output, Some("Pa"));
        check("max_tensile_bond_stress", Real, Output, Some("Pa"));
        check("max_shear_bond_stress", Real, Output, Some("Pa"));
        check("max_bond_strain", Real, Output, Some("1"));
        check("intact_bonds", Integer, Output, None);
        check("broken_bonds", Integer, Output, None);
        check("kinetic_energy", Real, Output, Some("J"));
        check("structure", String, Parameter, None);
        check("seed", Integer, Parameter, None);
        check("time_step", Real, Parameter, Some("s"));
        assert_eq!(
            by_name("time_step").unwrap().start(),
            Some(StartValue::Real(0.0))
        );
        assert_eq!(
            by_name("structure").unwrap().start(),
            Some(StartValue::String("cubic_tetrahedral".into()))
        );
        assert_eq!(
            by_name("seed").unwrap().start(),
            Some(StartValue::Integer(1))
        );
        // Issue 11: the solver switch, a fixed String parameter starting at `explicit`.
        check("solver", String, Parameter, None);
        let solver = by_name("solver").unwrap();
        assert_eq!(solver.variability, Variability::Fixed);
        assert_eq!(solver.start(), Some(StartValue::String("explicit".into())));
    }

    #[test]
    fn non_real_variables_are_not_continuous_and_units_are_defined() {
        for v in VARIABLES {
            if v.var_type != VarType::Real {
                assert_ne!(v.variability, Variability::Continuous, "{}", v.name);
            }
            if let Some(u) = v.unit {
                assert!(unit(u).is_some(), "unit {u} of {} undefined", v.name);
            }
            match v.causality {
                Causality::Output => assert!(v.start().is_none()),
                _ => assert!(v.start().is_some()),
            }
        }
    }

    /// Exhaustive destructuring: adding a field to `Params` breaks this test until the field
    /// has its row in the table.

    #[test]
    fn every_params_field_has_a_variable() {
        let Params {
            particle_radius_m,
            particle_density_kg_m3,
            particle_youngs_modulus_pa,
            particle_poisson_ratio,
            particle_friction,
            particle_restitution,
            bond_youngs_modulus_pa,
            bond_poisson_ratio,
            bond_radius_multiplier,
            bond_compressive_strength_pa,
            bond_tensile_strength_pa,
            bond_shear_strength_pa,
            bond_strength_cov,
            bond_shear_coefficient,
            bond_contact_radius_m,
            platen_shear_modulus_pa,
            platen_poisson_ratio,
            platen_friction,
            platen_restitution,
            rolling_friction,
            gravity_m_s2,
            time_step_s,
            time_step_safety_factor,
            doublet_gap_m,
            seed: _,
            max_platen_speed_m_s,
            global_damping_per_s,
            solver: _,
        } = Params::default();
        let fields = [
            ("particle_radius", particle_radius_m),
            ("particle_density", particle_density_kg_m3),
            ("particle_youngs_modulus", particle_youngs_modulus_pa),
            ("particle_poisson_ratio", particle_poisson_ratio),
            ("particle_friction", particle_friction),
            ("particle_restitution", particle_restitution),
            ("bond_youngs_modulus", bond_youngs_modulus_pa),
            ("bond_poisson_ratio", bond_poisson_ratio),
            ("bond_radius_multiplier", bond_radius_multiplier),
            ("bond_compressive_strength", bond_compressive_strength_pa),
            ("bond_tensile_strength", bond_tensile_strength_pa),
            ("bond_shear_strength", bond_shear_strength_pa),
            ("bond_strength_cov", bond_strength_cov),
            ("bond_shear_coefficient", bond_shear_coefficient),
            ("bond_contact_radius", bond_contact_radius_m),
            ("platen_shear_modulus", platen_shear_modulus_pa),
            ("platen_poisson_ratio", platen_poisson_ratio),
            ("platen_friction", platen_friction),
            ("platen_restitution", platen_restitution),
            ("rolling_friction", rolling_friction),
            ("gravity", gravity_m_s2),
            ("time_step", time_step_s),
            ("time_step_safety_factor", time_step_safety_factor),
            ("doublet_gap", doublet_gap_m),
            ("global_damping", global_damping_per_s),
            ("max_platen_speed", max_platen_speed_m_s),
        ];
        let n_real_params = VARIABLES
            .iter()
            .filter(|v| matches!(v.binding, Binding::RealParam { .. }))
            .count();
        assert_eq!(n_real_params, fields.len());
        for (name, value) in fields {
            let v = by_name(name).unwrap_or_else(|| panic!("no variable {name}"));
            assert_eq!(v.start(), Some(StartValue::Real(value)), "{name}");
        }
    }

    /// Each setter writes its own field and only that one (guards copy-paste slips).

    #[test]
    fn param_bindings_are_consistent() {
        let reals: Vec<&Variable> = VARIABLES
            .iter()
            .filter(|v| matches!(v.binding, Binding::RealParam { .. }))
            .collect();
        for (k, v) in reals.iter().enumerate() {
            let Binding::RealParam { set, .. } = v.binding else {
                unreachable!()
            };
            let mut p = Params::default();
            let marker = 12345.678 + k as f64;
            set(&mut p, marker);
            for (m, w) in reals.iter().enumerate() {
                let Binding::RealParam { get, .. } = w.binding else {
                    unreachable!()
                };
                if m == k {
                    assert_eq!(get(&p), marker, "{}", v.name);
                } else {
                    assert_eq!(
                        get(&p),
                        get(&Params::default()),
                        "{} wrote {}",
                        v.name,
                        w.name
                    );
                }
            }
            // Setter names match ParamError names of validation.
            set(&mut p, f64::NAN);
            if let Err(e) = p.validate() {
                assert_eq!(e.name, v.name);
            }
        }
    }

    #[test]
    fn reals_round_trip() {
        for x in [
            0.0,
            0.3,
            1200.0,
            1.1e9,
            136e6,
            2e-3,
            0.25e-3,
            7e10,
            1e-3,
            9_999_999.0,
            1e7,
            -9.81,
            0.1 + 0.2,
            1e-300,
            f64::MAX,
        ] {
            let s = format_real(x);
            assert_eq!(
                s.parse::<f64>().unwrap().to_bits(),
                x.to_bits(),
                "{x} -> {s}"
            );
        }
        assert_eq!(format_real(136e6), "1.36e8");
        assert_eq!(format_real(0.3), "0.3");
        assert_eq!(format_real(0.0), "0");
    }
}
