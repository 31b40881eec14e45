//! The validated parameter set of the model, with the published defaults (SPEC.md section 1).
//!
//! Owns: every material, bond, platen, loading and numerical parameter, and the single
//! validation function. Does not touch particle state or structures.

use serde::{Deserialize, Serialize};

/// A parameter value outside its allowed range; names the parameter, the value and the range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("parameter `{name}` = {value} is invalid: must be {allowed}")]
pub struct ParamError {
    /// Name of the parameter (as in the FMU variable table).
    pub name: &'static str,
    /// The offending value.
    pub value: f64,
    /// Human-readable description of the allowed range.
    pub allowed: &'static str,
}

/// The solver of an FMU instance (the `solver` parameter): how `fmi2DoStep` moves the world
/// to the end of a communication step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Solver {
    /// Explicit time integration (velocity Verlet, SPEC.md section 4) through the whole
    /// communication step: dynamics, waves, rate effects and breakage as they happen.
    #[default]
    Explicit,
    /// The static equilibrium of every free particle for the platen position at the end of
    /// each communication step (Newton-Raphson, the same force laws); at the onset of the
    /// first bond failure the instance continues explicitly for the rest of the run.
    QuasiStatic,
}

/// A `solver` value other than the allowed names.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "parameter `solver` = \"{value}\" is invalid: must be one of {}",
    Solver::ALLOWED
)]
pub struct SolverNameError {
    /// The offending value, as given.
    pub value: String,
}

impl Solver {
    /// The allowed values of the `solver` parameter, for messages.
    pub const ALLOWED: &'static str = "`explicit`, `quasi_static`";

    /// The name used by the `solver` parameter.
    pub fn name(self) -> &'static str {
        match self {
            Solver::Explicit => "explicit",
            Solver::QuasiStatic => "quasi_static",
        }
    }
}

impl std::str::FromStr for Solver {
    type Err = SolverNameError;

    /// Exactly `explicit` or `quasi_static` (case-sensitive, as FMI names are).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "explicit" => Ok(Solver::Explicit),
            "quasi_static" => Ok(Solver::QuasiStatic),
            _ => Err(SolverNameError {
                value: s.to_string(),
            }),
        }
    }
}

/// All parameters of the model in SI units. `Default` gives the published reference values of
/// the 3D-printed agglomerate study (SPEC.md section 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Params {
    /// Primary particle radius r_p (m). Used by the built-in structures; a structure file may
    /// give its own radii.
    pub particle_radius_m: f64,
    /// Particle density (kg/m^3).
    pub particle_density_kg_m3: f64,
    /// Particle Young's modulus E_p (Pa).
    pub particle_youngs_modulus_pa: f64,
    /// Particle Poisson's ratio (1).
    pub particle_poisson_ratio: f64,
    /// Static friction coefficient, particle-particle (1).
    pub particle_friction: f64,
    /// Coefficient of restitution, particle-particle (1).
    pub particle_restitution: f64,
    /// Bond Young's modulus E_b (Pa), calibrated from doublet tests (SPEC.md section 5).
    pub bond_youngs_modulus_pa: f64,
    /// Bond Poisson's ratio (1); G_b = E_b / (2 (1 + nu_b)).
    pub bond_poisson_ratio: f64,
    /// Bond radius multiplier r_b / r_p (1).
    pub bond_radius_multiplier: f64,
    /// Bond compressive strength (Pa).
    pub bond_compressive_strength_pa: f64,
    /// Bond tensile strength (Pa).
    pub bond_tensile_strength_pa: f64,
    /// Bond shear strength (Pa).
    pub bond_shear_strength_pa: f64,
    /// Coefficient of variation of the bond strengths (1); 0 = every bond has the mean.
    pub bond_strength_cov: f64,
    /// Timoshenko shear coefficient kappa of the bond section (1); 0.9 for a circle.
    pub bond_shear_coefficient: f64,
    /// Bonding contact radius (m): pairs with centre distance <= 2 x this are bonded.
    /// 0 = the default of the structure (2.15e-3 m cubic, 2.28e-3 m spherical).
    pub bond_contact_radius_m: f64,
    /// Platen shear modulus (Pa).
    pub platen_shear_modulus_pa: f64,
    /// Platen Poisson's ratio (1).
    pub platen_poisson_ratio: f64,
    /// Static friction coefficient, platen-particle (1).
    pub platen_friction: f64,
    /// Coefficient of restitution, platen-particle (1).
    pub platen_restitution: f64,
    /// Rolling friction coefficient (1), constant directional torque model; 0 = none.
    pub rolling_friction: f64,
    /// Gravitational acceleration along -z (m/s^2); 0 = no gravity.
    pub gravity_m_s2: f64,
    /// Time step (s); 0 = automatic (safety factor x critical step).
    pub time_step_s: f64,
    /// Safety factor applied to the critical time step for the automatic step (1).
    pub time_step_safety_factor: f64,
    /// Surface gap of the `doublet` structure (m).
    pub doublet_gap_m: f64,
    /// Seed of the random generators (structure generation, strength scatter).
    pub seed: u64,
    /// Largest accepted top platen speed (m/s): a commanded motion faster than this within a
    /// step (a sudden jump of the input) is refused with [`crate::model::ModelError::PlatenTooFast`].
    pub max_platen_speed_m_s: f64,
    /// Mass-proportional viscous damping rate (1/s) on particle velocities; 0 = none.
    /// Not part of the published model: for static relaxation (dynamic relaxation tests).
    pub global_damping_per_s: f64,
    /// The solver of an FMU instance (`explicit` or `quasi_static`); the world itself is the
    /// same for both (its `advance` is the explicit solver, its `equilibrate` the static one).
    #[serde(default)]
    pub solver: Solver,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            particle_radius_m: 2.0e-3,
            particle_density_kg_m3: 1200.0,
            particle_youngs_modulus_pa: 1.1e9,
            particle_poisson_ratio: 0.3,
            particle_friction: 0.3,
            particle_restitution: 0.9,
            bond_youngs_modulus_pa: 136e6,
            bond_poisson_ratio: 0.4,
            bond_radius_multiplier: 0.65,
            bond_compressive_strength_pa: 50e6,
            bond_tensile_strength_pa: 10e6,
            bond_shear_strength_pa: 10e6,
            bond_strength_cov: 0.0,
            bond_shear_coefficient: 0.9,
            bond_contact_radius_m: 0.0,
            platen_shear_modulus_pa: 70e9,
            platen_poisson_ratio: 0.3,
            platen_friction: 0.3,
            platen_restitution: 0.9,
            rolling_friction: 0.0,
            gravity_m_s2: 0.0,
            time_step_s: 0.0,
            time_step_safety_factor: 0.2,
            doublet_gap_m: 0.25e-3,
            seed: 1,
            max_platen_speed_m_s: 0.5,
            global_damping_per_s: 0.0,
            solver: Solver::Explicit,
        }
    }
}

fn positive(name: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ParamError {
            name,
            value,
            allowed: "finite and > 0",
        })
    }
}

fn non_negative(name: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ParamError {
            name,
            value,
            allowed: "finite and >= 0",
        })
    }
}

fn poisson(name: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > -1.0 && value < 0.5 {
        Ok(())
    } else {
        Err(ParamError {
            name,
            value,
            allowed: "in (-1, 0.5)",
        })
    }
}

fn restitution(name: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > 0.0 && value <= 1.0 {
        Ok(())
    } else {
        Err(ParamError {
            name,
            value,
            allowed: "in (0, 1]",
        })
    }
}

impl Params {
    /// Checks every parameter against its allowed range; the first violation is returned.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("particle_radius", self.particle_radius_m)?;
        // Physical scale of DEM particles; outside it masses and time steps under- or overflow.
        if !(1e-9..=10.0).contains(&self.particle_radius_m) {
            return Err(ParamError {
                name: "particle_radius",
                value: self.particle_radius_m,
                allowed: "in [1e-9, 10] m",
            });
        }
        positive("particle_density", self.particle_density_kg_m3)?;
        positive("particle_youngs_modulus", self.particle_youngs_modulus_pa)?;
        poisson("particle_poisson_ratio", self.particle_poisson_ratio)?;
        non_negative("particle_friction", self.particle_friction)?;
        restitution("particle_restitution", self.particle_restitution)?;
        positive("bond_youngs_modulus", self.bond_youngs_modulus_pa)?;
        poisson("bond_poisson_ratio", self.bond_poisson_ratio)?;
        positive("bond_radius_multiplier", self.bond_radius_multiplier)?;
        if self.bond_radius_multiplier > 1.0 {
            return Err(ParamError {
                name: "bond_radius_multiplier",
                value: self.bond_radius_multiplier,
                allowed: "in (0, 1]",
            });
        }
        positive(
            "bond_compressive_strength",
            self.bond_compressive_strength_pa,
        )?;
        positive("bond_tensile_strength", self.bond_tensile_strength_pa)?;
        positive("bond_shear_strength", self.bond_shear_strength_pa)?;
        non_negative("bond_strength_cov", self.bond_strength_cov)?;
        positive("bond_shear_coefficient", self.bond_shear_coefficient)?;
        non_negative("bond_contact_radius", self.bond_contact_radius_m)?;
        positive("platen_shear_modulus", self.platen_shear_modulus_pa)?;
        poisson("platen_poisson_ratio", self.platen_poisson_ratio)?;
        non_negative("platen_friction", self.platen_friction)?;
        restitution("platen_restitution", self.platen_restitution)?;
        non_negative("rolling_friction", self.rolling_friction)?;
        if !self.gravity_m_s2.is_finite() {
            return Err(ParamError {
                name: "gravity",
                value: self.gravity_m_s2,
                allowed: "finite",
            });
        }
        non_negative("time_step", self.time_step_s)?;
        positive("time_step_safety_factor", self.time_step_safety_factor)?;
        if self.time_step_safety_factor > 1.0 {
            return Err(ParamError {
                name: "time_step_safety_factor",
                value: self.time_step_safety_factor,
                allowed: "in (0, 1]",
            });
        }
        positive("doublet_gap", self.doublet_gap_m)?;
        positive("max_platen_speed", self.max_platen_speed_m_s)?;
        non_negative("global_damping", self.global_damping_per_s)?;
        Ok(())
    }

    /// Particle shear modulus G_p = E_p / (2 (1 + nu_p)) (Pa).
    pub fn particle_shear_modulus_pa(&self) -> f64 {
        self.particle_youngs_modulus_pa / (2.0 * (1.0 + self.particle_poisson_ratio))
    }

    /// Bond shear modulus G_b = E_b / (2 (1 + nu_b)) (Pa).
    pub fn bond_shear_modulus_pa(&self) -> f64 {
        self.bond_youngs_modulus_pa / (2.0 * (1.0 + self.bond_poisson_ratio))
    }

    /// Platen Young's modulus E = 2 G (1 + nu) (Pa).
    pub fn platen_youngs_modulus_pa(&self) -> f64 {
        2.0 * self.platen_shear_modulus_pa * (1.0 + self.platen_poisson_ratio)
    }
}

/// The structure generators take only the geometric parameters (the model depends on the
/// structures, not the other way round).
impl From<&Params> for crate::structure::StructureParams {
    fn from(p: &Params) -> Self {
        Self {
            particle_radius_m: p.particle_radius_m,
            doublet_gap_m: p.doublet_gap_m,
            seed: p.seed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_published() {
        let p = Params::default();
        p.validate().unwrap();
        assert_eq!(p.bond_youngs_modulus_pa, 136e6);
        assert!((p.platen_youngs_modulus_pa() - 182e9).abs() < 1.0);
        assert!((p.bond_radius_multiplier * p.particle_radius_m - 1.3e-3).abs() < 1e-12);
    }

    #[test]
    fn solver_names_round_trip_and_others_are_refused() {
        use std::str::FromStr;
        for s in [Solver::Explicit, Solver::QuasiStatic] {
            assert_eq!(Solver::from_str(s.name()), Ok(s));
        }
        assert_eq!(Params::default().solver, Solver::Explicit);
        for bad in ["", "Explicit", "quasi-static", "quasistatic", " explicit"] {
            let e = Solver::from_str(bad).unwrap_err();
            let text = e.to_string();
            assert!(
                text.contains("`explicit`") && text.contains("`quasi_static`"),
                "{text}"
            );
            assert!(text.contains(&format!("\"{bad}\"")), "{text}");
        }
    }

    #[test]
    fn bad_values_are_named() {
        let cases: Vec<(Params, &str)> = vec![
            (
                Params {
                    particle_youngs_modulus_pa: -1.0,
                    ..Params::default()
                },
                "particle_youngs_modulus",
            ),
            (
                Params {
                    bond_youngs_modulus_pa: 0.0,
                    ..Params::default()
                },
                "bond_youngs_modulus",
            ),
            (
                Params {
                    particle_radius_m: f64::NAN,
                    ..Params::default()
                },
                "particle_radius",
            ),
            (
                Params {
                    particle_density_kg_m3: f64::INFINITY,
                    ..Params::default()
                },
                "particle_density",
            ),
            (
                Params {
                    particle_poisson_ratio: 0.5,
                    ..Params::default()
                },
                "particle_poisson_ratio",
            ),
            (
                Params {
                    bond_poisson_ratio: -1.0,
                    ..Params::default()
                },
                "bond_poisson_ratio",
            ),
            (
                Params {
                    particle_restitution: 0.0,
                    ..Params::default()
                },
                "particle_restitution",
            ),
            (
                Params {
                    platen_restitution: 1.5,
                    ..Params::default()
                },
                "platen_restitution",
            ),
        ];
        for (p, name) in cases {
            let e = p.validate().unwrap_err();
            assert_eq!(e.name, name);
            assert!(e.to_string().contains(name));
        }
    }
}
