//! The variable table of the FMU: the single source of truth for names, value references,
//! types, causalities, variabilities, units, start values and descriptions. The committed
//! `modelDescription/modelDescription.xml`, the GUID and `documentation/index.html` are all
//! generated from it (STYLE.md, "One source of truth").
//!
//! Owns: [`VARIABLES`], [`UNITS`], [`model_description_xml`], [`guid`],
//! [`documentation_html`]. Start values of the material parameters come from
//! [`Params::default`]; nothing here holds per-instance state.
//!
//! To add a variable: append a row to [`VARIABLES`] with a new value reference (never reuse
//! or renumber one: scripts and process models depend on them), add its unit to [`UNITS`] if
//! new, run `cargo run --bin write_model_description` and commit the regenerated XML.

use std::fmt::Write as _;

use crate::model::{Observables, Params};

use super::logging::LogCategory;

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
    /// The `vtk_output_dir` String parameter (export settings, not part of [`Params`]).
    VtkOutputDir,
    /// The `vtk_interval` Real parameter (s).
    VtkInterval,
    /// The `bond_csv_displacements` String parameter.
    BondCsvDisplacements,
    /// The `threads` Integer parameter (0 = rayon's global pool).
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
                      doublet (2 particles), or a path to a CSV structure file (relative paths are \
                      resolved against the FMU resources folder)",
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
        "Largest accepted platen speed within a communication step; a faster command (a sudden jump of platen_displacement) is refused with fmi2Discard and nothing moves"
    ),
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
                      and platens_NNNNNN.vtp; created if needed; relative paths are relative to the \
                      current working directory); empty = nothing is written",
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
                      (0 = the process-wide rayon pool); results are bitwise identical for every value",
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

/// Escapes text for an XML / HTML attribute or element.
fn escape_xml(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// The units used by at least one variable, in [`UNITS`] order.
fn used_units() -> Vec<&'static Unit> {
    UNITS
        .iter()
        .filter(|u| VARIABLES.iter().any(|v| v.unit == Some(u.name)))
        .collect()
}

const GUID_PLACEHOLDER: &str = "{00000000-0000-0000-0000-000000000000}";

fn render_model_description(guid: &str) -> String {
    let mut x = String::new();
    let version = env!("CARGO_PKG_VERSION");
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        "<!-- Generated from the variable table in src/fmi/variables.rs by the write_model_description binary: do not edit. -->"
    );
    let _ = writeln!(x, "<fmiModelDescription");
    let _ = writeln!(x, r#"  fmiVersion="2.0""#);
    let _ = writeln!(x, r#"  modelName="{MODEL_IDENTIFIER}""#);
    let _ = writeln!(x, r#"  guid="{guid}""#);
    let _ = writeln!(
        x,
        r#"  description="{}""#,
        escape_xml(
            "DEM of a bonded agglomerate (rigid spheres, Timoshenko beam bonds, Hertz-Mindlin \
             contacts) crushed between two flat platens"
        )
    );
    let _ = writeln!(x, r#"  version="{version}""#);
    let _ = writeln!(x, r#"  generationTool="agglomerate_fmu {version}""#);
    let _ = writeln!(x, r#"  variableNamingConvention="flat""#);
    let _ = writeln!(x, r#"  numberOfEventIndicators="0">"#);
    let _ = writeln!(x, "  <CoSimulation");
    let _ = writeln!(x, r#"    modelIdentifier="{MODEL_IDENTIFIER}""#);
    let _ = writeln!(x, r#"    needsExecutionTool="false""#);
    let _ = writeln!(x, r#"    canHandleVariableCommunicationStepSize="true""#);
    let _ = writeln!(x, r#"    canInterpolateInputs="true""#);
    let _ = writeln!(x, r#"    maxOutputDerivativeOrder="0""#);
    let _ = writeln!(x, r#"    canBeInstantiatedOnlyOncePerProcess="false""#);
    let _ = writeln!(x, r#"    canNotUseMemoryManagementFunctions="true""#);
    let _ = writeln!(x, r#"    canGetAndSetFMUstate="true""#);
    let _ = writeln!(x, r#"    canSerializeFMUstate="true""#);
    let _ = writeln!(x, r#"    providesDirectionalDerivative="false"/>"#);
    let _ = writeln!(x, "  <UnitDefinitions>");
    for u in used_units() {
        let mut base = String::new();
        for (sym, e) in [("kg", u.kg), ("m", u.m), ("s", u.s)] {
            if e != 0 {
                let _ = write!(base, r#" {sym}="{e}""#);
            }
        }
        let _ = writeln!(
            x,
            r#"    <Unit name="{}"><BaseUnit{base}/></Unit>"#,
            escape_xml(u.name)
        );
    }
    let _ = writeln!(x, "  </UnitDefinitions>");
    let _ = writeln!(x, "  <LogCategories>");
    for c in LogCategory::ALL {
        let _ = writeln!(
            x,
            r#"    <Category name="{}" description="{}"/>"#,
            c.name(),
            escape_xml(c.description())
        );
    }
    let _ = writeln!(x, "  </LogCategories>");
    let _ = writeln!(
        x,
        r#"  <DefaultExperiment startTime="{}" stopTime="{}" stepSize="{}"/>"#,
        format_real(DEFAULT_START_TIME_S),
        format_real(DEFAULT_STOP_TIME_S),
        format_real(DEFAULT_STEP_SIZE_S)
    );
    let _ = writeln!(x, "  <ModelVariables>");
    for (k, v) in VARIABLES.iter().enumerate() {
        let _ = writeln!(x, "    <!-- index {} -->", k + 1);
        let _ = write!(
            x,
            r#"    <ScalarVariable name="{}" valueReference="{}" causality="{}" variability="{}""#,
            escape_xml(v.name),
            v.value_reference,
            v.causality.name(),
            v.variability.name()
        );
        if let Some(i) = v.initial {
            let _ = write!(x, r#" initial="{}""#, i.name());
        }
        let _ = writeln!(x, r#" description="{}">"#, escape_xml(v.description));
        let _ = write!(x, "      <{}", v.var_type.name());
        if let Some(u) = v.unit {
            let _ = write!(x, r#" unit="{}""#, escape_xml(u));
        }
        if let Some(s) = v.start() {
            let _ = write!(x, r#" start="{}""#, escape_xml(&s.to_xml_text()));
        }
        let _ = writeln!(x, "/>");
        let _ = writeln!(x, "    </ScalarVariable>");
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let inputs: Vec<String> = VARIABLES
        .iter()
        .filter(|v| v.causality == Causality::Input)
        .map(|v| v.index().to_string())
        .collect();
    let parameters: Vec<String> = VARIABLES
        .iter()
        .filter(|v| v.causality == Causality::Parameter && v.affects_outputs())
        .map(|v| v.index().to_string())
        .collect();
    let outputs: Vec<&Variable> = VARIABLES
        .iter()
        .filter(|v| v.causality == Causality::Output)
        .collect();
    let _ = writeln!(x, "  <ModelStructure>");
    let _ = writeln!(x, "    <Outputs>");
    // During stepping every output depends on the input: the platen reaches the value set
    // for a step at its end, and the forces follow it (nonlinearly: kind "dependent").
    let kinds = vec!["dependent"; inputs.len()].join(" ");
    for v in &outputs {
        let _ = writeln!(
            x,
            r#"      <Unknown index="{}" dependencies="{}" dependenciesKind="{kinds}"/>"#,
            v.index(),
            inputs.join(" ")
        );
    }
    let _ = writeln!(x, "    </Outputs>");
    let _ = writeln!(x, "    <InitialUnknowns>");
    // At initialization the platen is at 0 whatever the input: the initial outputs depend
    // on the model parameters (structure, geometry, bonding rule) only, not on the export
    // settings and the thread count.
    for v in &outputs {
        let _ = writeln!(
            x,
            r#"      <Unknown index="{}" dependencies="{}"/>"#,
            v.index(),
            parameters.join(" ")
        );
    }
    let _ = writeln!(x, "    </InitialUnknowns>");
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    x
}

/// FNV-1a, 64 bit, from `basis`.
fn fnv1a64(bytes: &[u8], basis: u64) -> u64 {
    let mut h = basis;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The GUID: two FNV-1a hashes of the model description (with a placeholder in place of the
/// GUID) formatted as `{8-4-4-4-12}`. Changes whenever the interface changes.
pub fn guid() -> String {
    let text = render_model_description(GUID_PLACEHOLDER);
    let a = fnv1a64(text.as_bytes(), 0xcbf2_9ce4_8422_2325);
    let b = fnv1a64(text.as_bytes(), a ^ 0x9e37_79b9_7f4a_7c15);
    let hex = format!("{a:016x}{b:016x}");
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &hex[0..8],
        &hex[8..12],
        &hex[12..16],
        &hex[16..20],
        &hex[20..32]
    )
}

/// The complete `modelDescription.xml`.
pub fn model_description_xml() -> String {
    render_model_description(&guid())
}

/// `documentation/index.html` of the FMU: the model, the units and every variable.
pub fn documentation_html() -> String {
    let mut h = String::new();
    let version = env!("CARGO_PKG_VERSION");
    let _ = writeln!(h, "<!DOCTYPE html>");
    let _ = writeln!(h, r#"<html lang="en">"#);
    let _ = writeln!(h, "<head>");
    let _ = writeln!(h, r#"<meta charset="utf-8">"#);
    let _ = writeln!(h, "<title>{MODEL_IDENTIFIER}</title>");
    let _ = writeln!(
        h,
        "<style>body{{font-family:sans-serif;max-width:70em;margin:2em auto;padding:0 1em}}\
         table{{border-collapse:collapse}}td,th{{border:1px solid #bbb;padding:0.2em 0.5em;\
         text-align:left;vertical-align:top}}code{{background:#f4f4f4}}</style>"
    );
    let _ = writeln!(h, "</head>");
    let _ = writeln!(h, "<body>");
    let _ = writeln!(h, "<h1>{MODEL_IDENTIFIER} (FMI 2.0 Co-Simulation)</h1>");
    let _ = writeln!(
        h,
        "<p>Generated by agglomerate_fmu {version}; GUID <code>{}</code>.</p>",
        guid()
    );
    let _ = writeln!(h, "<h2>The model</h2>");
    let _ = writeln!(
        h,
        "<p>A Discrete Element Method (DEM) model of an agglomerate of rigid spherical primary \
         particles joined by elastic Timoshenko beam bonds (TBBM), touching each other and the \
         platens through Hertz-Mindlin contacts, and crushed between two flat rigid platens. \
         The bottom platen is fixed; the top platen starts touching the highest particle and \
         moves down by the input <code>platen_displacement</code>. A bond breaks when its \
         compressive, tensile or shear stress exceeds its strength. The FMU integrates the \
         particle motion with velocity Verlet at a fixed DEM time step (automatic by default) \
         exactly to the end of every communication step, and reports the platen reaction \
         forces, bond stresses and bond counts.</p>"
    );
    let _ = writeln!(h, "<h2>Driving the input</h2>");
    let _ = writeln!(
        h,
        "<p>Within a communication step the top platen moves linearly from where it is to the \
         value of <code>platen_displacement</code> set before <code>fmi2DoStep</code>, reaching \
         it at the end of the step (with <code>fmi2SetRealInputDerivatives</code> it follows the \
         Taylor polynomial of the derivatives instead). The value must be finite and &gt;= 0. \
         The default experiment ({} s to {} s, step {} s) is sized for the reference \
         compression at {} m/s to 1 mm: drive <code>platen_displacement</code> with the ramp \
         u(t) = {} m/s &times; t. A master that sets inputs at the start of each step (as \
         fmpy does) makes the platen lag its input signal by one communication step.</p>",
        format_real(DEFAULT_START_TIME_S),
        format_real(DEFAULT_STOP_TIME_S),
        format_real(DEFAULT_STEP_SIZE_S),
        format_real(REFERENCE_LOADING_RATE_M_S),
        format_real(REFERENCE_LOADING_RATE_M_S),
    );
    let _ = writeln!(h, "<h2>Structures</h2>");
    let _ = writeln!(
        h,
        "<p>The <code>structure</code> parameter selects a built-in agglomerate \
         (<code>cubic_tetrahedral</code>, <code>spherical_random</code>, <code>doublet</code>) or \
         a CSV structure file; relative paths are resolved against the FMU's \
         <code>resources/</code> folder, which holds the built-in structures as CSV files to copy \
         and a <code>README.txt</code> describing the format.</p>"
    );
    let _ = writeln!(h, "<h2>Outputs</h2>");
    let _ = writeln!(
        h,
        "<p>Besides the platen forces and displacement, the FMU reports bond statistics over \
         the intact bonds: the largest compressive, tensile and shear stress (sigma_Cmax, \
         sigma_Tmax, tau_max of the Timoshenko beam bond) and their sums \
         (<code>total_compressive_bond_stress</code>, <code>total_tensile_bond_stress</code>, \
         <code>total_shear_bond_stress</code>), the largest and mean bond strain, the number \
         of intact and broken bonds, the number of <code>fragments</code> (connected clusters \
         of particles through intact bonds; a lone particle counts as one) and the mass \
         fraction of the largest fragment. All are available in initialization mode too (from \
         the world built with the current parameters).</p>"
    );
    let _ = writeln!(h, "<h2>Export for ParaView and per-bond tables</h2>");
    let _ = writeln!(
        h,
        "<p>Nothing is written by default. With <code>vtk_output_dir</code> set (a folder, \
         created if needed; a relative path is taken relative to the working directory of the \
         process at <code>fmi2ExitInitializationMode</code>) the FMU writes a VTK XML time \
         series: <code>agglomerate_NNNNNN.vtp</code> (particles as points with radius, \
         displacement, velocity and angular velocity; bonds as line cells with \
         sigma_Cmax, sigma_Tmax, tau_max, bond strain and an intact flag), \
         <code>platens_NNNNNN.vtp</code> (the two platens with their reaction forces) and the \
         index <code>agglomerate.pvd</code> to open in ParaView (its time stamps are the \
         simulated time since initialization, i.e. the FMU time minus the start time). Frame \
         0 is written at the end \
         of <code>fmi2ExitInitializationMode</code>; then, with <code>vtk_interval</code> = 0, \
         a frame at the end of every <code>fmi2DoStep</code>, else at the end of every step \
         after which at least <code>vtk_interval</code> of simulated time has passed since the \
         last frame. <code>bond_csv_displacements</code> lists platen displacements in m \
         (comma-separated, e.g. <code>2e-4,5e-4,1e-3</code>); at the end of the first \
         <code>fmi2DoStep</code> after which <code>applied_displacement</code> has reached a \
         value (within a relative 1e-9), the per-bond table <code>bonds_u&lt;value as \
         written&gt;.csv</code> (e.g. <code>bonds_u2e-4.csv</code>) is written into \
         <code>vtk_output_dir</code>, or into the working directory if that is empty. The \
         frames and tables written are part of the FMU state: after \
         <code>fmi2SetFMUstate</code> the series continues from the restored frame number, \
         overwriting later frames. A file that cannot be written is an <code>fmi2Error</code> \
         naming the path: refused at <code>fmi2ExitInitializationMode</code> (the instance \
         stays in initialization mode), or after a computed <code>fmi2DoStep</code> (the \
         instance goes to the error state).</p>"
    );
    let _ = writeln!(h, "<h2>Errors, refused calls and fmi2Discard</h2>");
    let _ = writeln!(
        h,
        "<p>Every <code>fmi2Error</code>, <code>fmi2Discard</code> and <code>fmi2Warning</code> \
         comes with a log message (categories <code>logStatusError</code> and \
         <code>logStatusWarning</code>, on even with <code>loggingOn = false</code>) naming \
         the function, the variable or argument and the value. A refused call changes \
         nothing: the instance stays in its state and the call can be repeated with valid \
         arguments. Refused with <code>fmi2Error</code>: a call not allowed in the current \
         state (\"illegal call sequence\", following the Co-Simulation state machine of FMI \
         2.0), an unknown value reference or one of another type, NULL arrays with a non-zero \
         length (zero lengths with NULL arrays are fine), a non-finite or negative \
         <code>platen_displacement</code>, a parameter value outside its range (refused by \
         <code>fmi2SetReal</code> / <code>fmi2SetInteger</code> / <code>fmi2SetString</code> \
         already), a <code>communicationStepSize</code> &lt;= 0 or non-finite, a \
         <code>currentCommunicationPoint</code> that does not match the FMU's time, a step \
         past <code>stopTime</code>, a step needing more than {max_steps:e} DEM time steps, \
         and at <code>fmi2ExitInitializationMode</code> a model that cannot be built (a \
         structure file that is missing, unreadable or malformed, with file and line; \
         overlapping particles; no bonds; a <code>time_step</code> above the critical time \
         step; parameters inconsistent with each other). <code>fmi2DoStep</code> returns \
         <code>fmi2Discard</code>, also changing nothing, for a platen command faster than \
         <code>max_platen_speed</code> (a sudden jump of <code>platen_displacement</code>, or \
         input derivatives that fast): repeat the step with a smaller change or a longer \
         step. A failure after the model has changed (the integration became unstable, an \
         export file could not be written after the step, an internal error) returns \
         <code>fmi2Error</code> and moves the instance to the error state, from which \
         <code>fmi2Reset</code> or <code>fmi2SetFMUstate</code> recover. \
         <code>fmi2GetRealStatus</code> answers <code>fmi2LastSuccessfulTime</code> and \
         <code>fmi2GetBooleanStatus</code> <code>fmi2Terminated</code> (always false); the \
         other status kinds, and <code>fmi2GetStatus</code>, <code>fmi2GetIntegerStatus</code> \
         and <code>fmi2GetStringStatus</code>, return <code>fmi2Discard</code> (steps are \
         synchronous, so there is no status to report); \
         <code>fmi2GetDirectionalDerivative</code>, \
         <code>fmi2GetRealOutputDerivatives</code> and <code>fmi2CancelStep</code> are not \
         supported and return <code>fmi2Error</code>.</p>",
        max_steps = super::instance::MAX_DEM_STEPS_PER_DO_STEP
    );
    let _ = writeln!(h, "<h2>FMU state</h2>");
    let _ = writeln!(
        h,
        "<p><code>fmi2GetFMUstate</code> snapshots everything: the state machine, all \
         parameters and inputs, the time, every particle and bond and the export progress; \
         restoring it and repeating the same calls gives bitwise identical outputs. The \
         serialized form is versioned and pointer-free (it can be restored in another \
         process on the same FMU version); buffers from another FMU version or interface, \
         truncated or corrupt ones are refused with <code>fmi2Error</code>. \
         <code>fmi2SetFMUstate</code> refuses a state saved with another \
         <code>structure</code> than the instance's current <code>structure</code> parameter: \
         to restore a state in a new instance, set <code>structure</code> to the same value \
         first (it may be done right after <code>fmi2Instantiate</code>).</p>"
    );
    let _ = writeln!(h, "<h2>Threads</h2>");
    let _ = writeln!(
        h,
        "<p>Several instances can be used at once from different threads (there is no \
         global mutable state). Structures with at least 2048 bonds compute the bond forces \
         in parallel: with <code>threads</code> = 0 on the process-wide rayon pool \
         (<code>RAYON_NUM_THREADS</code> sets its size), with <code>threads</code> &gt; 0 on a \
         pool of that many threads owned by the instance. The results are bitwise identical \
         for every thread count.</p>"
    );
    let _ = writeln!(h, "<h2>Units</h2>");
    let _ = writeln!(
        h,
        "<p>All quantities are SI. Units and their base-unit exponents:</p>"
    );
    let _ = writeln!(h, "<table>");
    let _ = writeln!(h, "<tr><th>Unit</th><th>kg</th><th>m</th><th>s</th></tr>");
    for u in used_units() {
        let _ = writeln!(
            h,
            "<tr><td><code>{}</code></td><td>{}</td><td>{}</td><td>{}</td></tr>",
            escape_xml(u.name),
            u.kg,
            u.m,
            u.s
        );
    }
    let _ = writeln!(h, "</table>");
    let _ = writeln!(h, "<h2>Variables</h2>");
    let _ = writeln!(h, "<table>");
    let _ = writeln!(
        h,
        "<tr><th>Name</th><th>Value reference</th><th>Type</th><th>Causality</th>\
         <th>Variability</th><th>Unit</th><th>Start</th><th>Description</th></tr>"
    );
    for v in VARIABLES {
        let _ =
            writeln!(
            h,
            "<tr><td><code>{}</code></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td>{}</td><td>{}</td></tr>",
            escape_xml(v.name),
            v.value_reference,
            v.var_type.name(),
            v.causality.name(),
            v.variability.name(),
            v.unit.map(escape_xml).unwrap_or_else(|| "&ndash;".to_string()),
            v.start()
                .map(|s| escape_xml(&s.to_xml_text()))
                .unwrap_or_else(|| "&ndash;".to_string()),
            escape_xml(v.description)
        );
    }
    let _ = writeln!(h, "</table>");
    let _ = writeln!(h, "<h2>Log categories</h2>");
    let _ = writeln!(h, "<ul>");
    for c in LogCategory::ALL {
        let _ = writeln!(
            h,
            "<li><code>{}</code>: {}</li>",
            c.name(),
            escape_xml(c.description())
        );
    }
    let _ = writeln!(h, "</ul>");
    let _ = writeln!(h, "</body>");
    let _ = writeln!(h, "</html>");
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn committed_model_description_is_current() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("modelDescription/modelDescription.xml");
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            committed == model_description_xml(),
            "{} is out of date: run `cargo run --bin write_model_description`",
            path.display()
        );
    }

    #[test]
    fn xml_comments_are_well_formed() {
        let xml = model_description_xml();
        for part in xml.split("<!--").skip(1) {
            let inner = part.split("-->").next().unwrap();
            assert!(!inner.contains("--"), "`--` inside an XML comment: {inner}");
        }
    }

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

    #[test]
    fn guid_is_stable_and_formatted() {
        let g = guid();
        assert_eq!(g, guid());
        assert_eq!(g.len(), 38);
        let parts: Vec<usize> = g
            .trim_matches(|c| c == '{' || c == '}')
            .split('-')
            .map(str::len)
            .collect();
        assert_eq!(parts, vec![8, 4, 4, 4, 12]);
        assert!(model_description_xml().contains(&format!("guid=\"{g}\"")));
    }

    #[test]
    fn model_structure_lists_every_output() {
        let xml = model_description_xml();
        for v in VARIABLES
            .iter()
            .filter(|v| v.causality == Causality::Output)
        {
            let tag = format!(
                r#"<Unknown index="{}" dependencies="1" dependenciesKind="dependent"/>"#,
                v.index()
            );
            assert!(xml.contains(&tag), "{}", v.name);
        }
        for u in used_units() {
            assert!(xml.contains(&format!(r#"<Unit name="{}">"#, u.name)));
        }
    }

    #[test]
    fn documentation_lists_every_variable() {
        let html = documentation_html();
        for v in VARIABLES {
            assert!(
                html.contains(&format!("<code>{}</code>", v.name)),
                "{}",
                v.name
            );
        }
    }
}
