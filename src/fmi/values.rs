//! Value access of an instance: `fmi2Get*` / `fmi2Set*` through the variable table, input
//! derivatives, and the unsupported derivative functions. Every set is atomic: all values
//! are checked before any is applied.

use crate::model::params::Solver;
use crate::model::{Observables, World};
use crate::structure::StructureKind;

use super::export_io::parse_displacements;
use super::instance::{FmiError, FmiFunction, FmiResult, Instance, State};
use super::variables::{self, format_real as real, Binding, Causality, VarType, Variable};

/// Largest accepted value of the `threads` parameter.
pub const MAX_THREADS: i32 = 1024;

pub(super) fn check_finite(name: &str, value: f64, unit: &str) -> FmiResult<()> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(FmiError::refused(format!(
            "{name} = {} {unit} is invalid: must be finite",
            real(value)
        )))
    }
}

impl Instance {
    pub(super) fn lookup(
        &self,
        vr: u32,
        ty: VarType,
        f: FmiFunction,
    ) -> FmiResult<&'static Variable> {
        let v = variables::by_value_reference(vr)
            .ok_or_else(|| FmiError::refused(format!("unknown value reference {vr}")))?;
        if v.var_type != ty {
            return Err(FmiError::refused(format!(
                "value reference {vr} is `{}`, a {} variable: not accessible with {}",
                v.name,
                v.var_type.name(),
                f.name()
            )));
        }
        Ok(v)
    }

    /// Checks that `v` may be set now (FMI 2.0 rules for fixed parameters and inputs).
    pub(super) fn check_settable(&self, v: &Variable) -> FmiResult<()> {
        match v.causality {
            Causality::Output => Err(FmiError::refused(format!(
                "`{}` is an output and cannot be set",
                v.name
            ))),
            Causality::Input => Ok(()),
            Causality::Parameter => {
                if matches!(
                    self.model.state,
                    State::Instantiated | State::InitializationMode
                ) {
                    Ok(())
                } else {
                    Err(FmiError::refused(format!(
                        "`{}` is a fixed parameter: it can only be set before \
                         fmi2ExitInitializationMode",
                        v.name
                    )))
                }
            }
        }
    }

    /// Observables for output getters: from the world (built provisionally in
    /// initialization mode), zeros if there is none (after a failure).
    pub(super) fn observables_for_outputs(&mut self, name: &str) -> FmiResult<Observables> {
        if self.model.state == State::InitializationMode {
            self.ensure_world().map_err(|e| {
                FmiError::refused(format!(
                    "cannot compute `{name}` in initialization mode: {e}"
                ))
            })?;
        }
        if let Some(o) = self.outputs_cache {
            return Ok(o);
        }
        let o = self
            .model
            .world
            .as_ref()
            .map(World::observables)
            .unwrap_or_default();
        self.outputs_cache = Some(o);
        Ok(o)
    }

    /// `fmi2GetReal`.
    pub fn get_real(&mut self, vrs: &[u32], values: &mut [f64]) -> FmiResult<()> {
        self.call(FmiFunction::GetReal, |s| {
            let mut observables: Option<Observables> = None;
            for (k, &vr) in vrs.iter().enumerate() {
                let v = s.lookup(vr, VarType::Real, FmiFunction::GetReal)?;
                values[k] = match v.binding {
                    Binding::PlatenDisplacement => s.model.platen_displacement_m,
                    Binding::RealParam { get, .. } => get(&s.model.params),
                    Binding::VtkInterval => s.model.settings.vtk_interval_s,
                    Binding::RealOutput(get) => {
                        if observables.is_none() {
                            observables = Some(s.observables_for_outputs(v.name)?);
                        }
                        get(observables.as_ref().expect("just computed"))
                    }
                    _ => unreachable!("Real variables have Real bindings"),
                };
            }
            Ok(())
        })
    }

    /// `fmi2GetInteger`.
    pub fn get_integer(&mut self, vrs: &[u32], values: &mut [i32]) -> FmiResult<()> {
        self.call(FmiFunction::GetInteger, |s| {
            let mut observables: Option<Observables> = None;
            for (k, &vr) in vrs.iter().enumerate() {
                let v = s.lookup(vr, VarType::Integer, FmiFunction::GetInteger)?;
                values[k] = match v.binding {
                    Binding::Seed => i32::try_from(s.model.params.seed).unwrap_or(i32::MAX),
                    Binding::Threads => i32::try_from(s.model.settings.threads).unwrap_or(i32::MAX),
                    Binding::IntegerOutput(get) => {
                        if observables.is_none() {
                            observables = Some(s.observables_for_outputs(v.name)?);
                        }
                        i32::try_from(get(observables.as_ref().expect("just computed")))
                            .unwrap_or(i32::MAX)
                    }
                    _ => unreachable!("Integer variables have Integer bindings"),
                };
            }
            Ok(())
        })
    }

    /// `fmi2GetBoolean` (the FMU has no Boolean variables: any value reference is refused).
    pub fn get_boolean(&mut self, vrs: &[u32], _values: &mut [bool]) -> FmiResult<()> {
        self.call(FmiFunction::GetBoolean, |s| {
            for &vr in vrs {
                s.lookup(vr, VarType::Boolean, FmiFunction::GetBoolean)?;
            }
            Ok(())
        })
    }

    /// `fmi2GetString`.
    pub fn get_string(&mut self, vrs: &[u32]) -> FmiResult<Vec<String>> {
        self.call(FmiFunction::GetString, |s| {
            let mut out = Vec::with_capacity(vrs.len());
            for &vr in vrs {
                let v = s.lookup(vr, VarType::String, FmiFunction::GetString)?;
                match v.binding {
                    Binding::Structure => out.push(s.model.structure.clone()),
                    Binding::Solver => out.push(s.model.params.solver.name().to_string()),
                    Binding::VtkOutputDir => out.push(s.model.settings.vtk_output_dir.clone()),
                    Binding::BondCsvDisplacements => {
                        out.push(s.model.settings.bond_csv_displacements.clone())
                    }
                    _ => unreachable!("String variables have String bindings"),
                }
            }
            Ok(out)
        })
    }

    /// Invalidates the provisional world after a parameter change.
    pub(super) fn parameters_changed(&mut self) {
        if self.model.state != State::StepComplete {
            self.model.world = None;
        }
    }

    /// `fmi2SetReal`. All values are checked before any is applied.
    pub fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> FmiResult<()> {
        self.call(FmiFunction::SetReal, |s| {
            let mut params = s.model.params.clone();
            let mut displacement = s.model.platen_displacement_m;
            let mut vtk_interval_s = s.model.settings.vtk_interval_s;
            let mut params_changed = false;
            for (&vr, &value) in vrs.iter().zip(values) {
                let v = s.lookup(vr, VarType::Real, FmiFunction::SetReal)?;
                s.check_settable(v)?;
                match v.binding {
                    Binding::PlatenDisplacement => {
                        if !(value.is_finite() && value >= 0.0) {
                            return Err(FmiError::refused(format!(
                                "{} = {} m is invalid: must be finite and >= 0 \
                                 (the platen cannot rise above its first-touch position)",
                                v.name,
                                real(value)
                            )));
                        }
                        displacement = value;
                    }
                    Binding::RealParam { set, .. } => {
                        check_finite(v.name, value, v.unit.unwrap_or(""))?;
                        let mut candidate = params.clone();
                        set(&mut candidate, value);
                        // Only this parameter's own range is checked here; a violation
                        // naming another parameter is reported when the world is built.
                        if let Err(e) = candidate.validate() {
                            if e.name == v.name {
                                return Err(FmiError::refused(e.to_string()));
                            }
                        }
                        params = candidate;
                        params_changed = true;
                    }
                    Binding::VtkInterval => {
                        if !(value.is_finite() && value >= 0.0) {
                            return Err(FmiError::refused(format!(
                                "{} = {} s is invalid: must be finite and >= 0",
                                v.name,
                                real(value)
                            )));
                        }
                        vtk_interval_s = value;
                    }
                    _ => unreachable!("Real variables have Real bindings"),
                }
            }
            s.model.platen_displacement_m = displacement;
            s.model.settings.vtk_interval_s = vtk_interval_s;
            if params_changed {
                s.model.params = params;
                s.parameters_changed();
            }
            Ok(())
        })
    }

    /// `fmi2SetInteger`.
    pub fn set_integer(&mut self, vrs: &[u32], values: &[i32]) -> FmiResult<()> {
        self.call(FmiFunction::SetInteger, |s| {
            let mut seed = s.model.params.seed;
            let mut threads = s.model.settings.threads;
            for (&vr, &value) in vrs.iter().zip(values) {
                let v = s.lookup(vr, VarType::Integer, FmiFunction::SetInteger)?;
                s.check_settable(v)?;
                match v.binding {
                    Binding::Seed => {
                        seed = u64::try_from(value).map_err(|_| {
                            FmiError::refused(format!("seed = {value} is invalid: must be >= 0"))
                        })?;
                    }
                    Binding::Threads => {
                        threads = u32::try_from(value)
                            .ok()
                            .filter(|_| value <= MAX_THREADS)
                            .ok_or_else(|| {
                                FmiError::refused(format!(
                                    "threads = {value} is invalid: must be in 0..={MAX_THREADS} \
                                     (0 = one thread per core)"
                                ))
                            })?;
                    }
                    _ => unreachable!("settable Integer variables are parameters"),
                }
            }
            s.model.settings.threads = threads;
            if seed != s.model.params.seed {
                s.model.params.seed = seed;
                s.parameters_changed();
            }
            Ok(())
        })
    }

    /// `fmi2SetBoolean` (no Boolean variables: any value reference is refused).
    pub fn set_boolean(&mut self, vrs: &[u32], _values: &[bool]) -> FmiResult<()> {
        self.call(FmiFunction::SetBoolean, |s| {
            for &vr in vrs {
                s.lookup(vr, VarType::Boolean, FmiFunction::SetBoolean)?;
            }
            Ok(())
        })
    }

    /// `fmi2SetString`. A structure name that is neither built-in nor a path is refused at
    /// once; a file is read when the world is built.
    pub fn set_string(&mut self, vrs: &[u32], values: &[String]) -> FmiResult<()> {
        self.call(FmiFunction::SetString, |s| {
            let mut structure = None;
            let mut solver = None;
            let mut settings = s.model.settings.clone();
            for (&vr, value) in vrs.iter().zip(values) {
                let v = s.lookup(vr, VarType::String, FmiFunction::SetString)?;
                s.check_settable(v)?;
                match v.binding {
                    Binding::Structure => {
                        StructureKind::parse(value, s.resource_dir.as_deref()).map_err(|e| {
                            FmiError::refused(format!("structure = \"{value}\" is invalid: {e}"))
                        })?;
                        structure = Some(value.clone());
                    }
                    Binding::Solver => {
                        solver = Some(
                            value
                                .parse::<Solver>()
                                .map_err(|e| FmiError::refused(e.to_string()))?,
                        );
                    }
                    Binding::VtkOutputDir => settings.vtk_output_dir = value.clone(),
                    Binding::BondCsvDisplacements => {
                        parse_displacements(value).map_err(FmiError::refused)?;
                        settings.bond_csv_displacements = value.clone();
                    }
                    _ => unreachable!("String variables have String bindings"),
                }
            }
            s.model.settings = settings;
            if let Some(structure) = structure {
                s.model.structure = structure;
                s.parameters_changed();
            }
            if let Some(solver) = solver {
                s.model.params.solver = solver;
                s.parameters_changed();
            }
            Ok(())
        })
    }

    /// `fmi2SetRealInputDerivatives`: orders 1 and 2 of `platen_displacement`, used by the
    /// next `fmi2DoStep` only.
    pub fn set_real_input_derivatives(
        &mut self,
        vrs: &[u32],
        orders: &[i32],
        values: &[f64],
    ) -> FmiResult<()> {
        self.call(FmiFunction::SetRealInputDerivatives, |s| {
            let mut d = s.model.input_derivatives.unwrap_or_default();
            for ((&vr, &order), &value) in vrs.iter().zip(orders).zip(values) {
                let v = s.lookup(vr, VarType::Real, FmiFunction::SetRealInputDerivatives)?;
                if v.causality != Causality::Input {
                    return Err(FmiError::refused(format!(
                        "`{}` is not an input: input derivatives are only defined for inputs",
                        v.name
                    )));
                }
                check_finite(
                    &format!("derivative of order {order} of {}", v.name),
                    value,
                    "",
                )?;
                match order {
                    1 => d.velocity_m_s = value,
                    2 => d.acceleration_m_s2 = value,
                    _ => {
                        return Err(FmiError::refused(format!(
                            "derivative order {order} of `{}` is not supported (1 or 2)",
                            v.name
                        )))
                    }
                }
            }
            if !vrs.is_empty() {
                s.model.input_derivatives = Some(d);
            }
            Ok(())
        })
    }

    /// `fmi2GetRealOutputDerivatives`: not supported (maxOutputDerivativeOrder = 0).
    pub fn get_real_output_derivatives(&mut self) -> FmiResult<()> {
        self.call(FmiFunction::GetRealOutputDerivatives, |_| {
            Err(FmiError::refused(
                "output derivatives are not provided (maxOutputDerivativeOrder = 0)",
            ))
        })
    }

    /// `fmi2GetDirectionalDerivative`: not supported.
    pub fn get_directional_derivative(&mut self) -> FmiResult<()> {
        self.call(FmiFunction::GetDirectionalDerivative, |_| {
            Err(FmiError::refused(
                "directional derivatives are not provided (providesDirectionalDerivative = false)",
            ))
        })
    }
}
