//! One FMU instance without any FFI: its lifecycle (instantiate, initialize, step,
//! terminate, reset), parameter and input storage, the [`World`] it drives, the status
//! queries. Value access is in [`super::values`], FMU states in [`super::snapshot`], the
//! export files in [`super::export_io`], the call table in [`super::state_machine`].
//!
//! Owns: everything an `fmi2Component` holds except the host's callbacks. Every public method
//! corresponds to one `fmi2*` function, checks the state machine first (an "illegal call
//! sequence" is refused with `fmi2Error`), converts and validates values through the
//! variable table ([`super::variables`]) and forwards to the engine. Messages for the host's
//! logger are queued here ([`Instance::take_log_records`]); `exports.rs` passes them on.
//!
//! Error policy: a refused call (illegal call sequence, unknown value reference, invalid
//! value, mismatched communication point, a step past stopTime or needing more than
//! [`MAX_DEM_STEPS_PER_DO_STEP`] DEM steps) changes nothing and leaves the state as it was,
//! so the reason can be logged and the call repeated with valid arguments. `fmi2DoStep`
//! returns `fmi2Error` (also changing nothing) for a platen command faster than
//! `max_platen_speed`: not `fmi2Discard`, which FMI 2.0 defines as "retry with a shorter
//! step" and which hosts retry forever, since no shorter step can meet a speed limit. A
//! failure after the model was modified (an unstable integration, an export file that cannot
//! be written after the step was computed, a panic) moves the instance to [`State::Error`],
//! from which `fmi2Reset` or `fmi2SetFMUstate` recover. A panic inside the recovery functions
//! themselves moves it to [`State::Fatal`].
//!
//! Exports (`vtk_output_dir`, `bond_csv_displacements`): the files are written at the end of
//! `fmi2ExitInitializationMode` (VTK frame 0) and of `fmi2DoStep`; what has been written (the
//! VTK frame list, the bond tables done) is part of the FMU state, so a restored state
//! continues the series from where it was saved.
//!
//! Threads: every call that can reach the model's parallel code runs inside the instance's
//! own thread pool ([`InstancePool`], `threads` workers, 0 = one per core), so that nothing
//! runs in rayon's process-wide pool; the pool is not state, and dropping the instance
//! (`fmi2FreeInstance`) joins its threads. The variable getters and setters run on the
//! caller's thread instead ([`runs_on_caller`]): they only copy values and read the world's
//! observables (sequential code), and the hand-off to a pool thread and back (about 15 us
//! per call, measured on the cube's quasi-static run) would cost more than they do. So
//! does a quasi-static `fmi2DoStep` on a world small enough that the equilibrium solve is
//! sequential code ([`World::equilibrate_is_sequential`]); the explicit rest of such a step
//! after a bond failure onset runs in the pool.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::model::params::Solver;
use crate::model::{ModelError, Params, PlatenPath, QuasiStaticOutcome, QuasiStaticReport, World};
use crate::structure::StructureKind;

use super::logging::{LogCategory, LogFilter, LogRecord, Status};
use super::paths;
use super::pool::InstancePool;
use super::variables::{format_real as real, DEFAULT_STRUCTURE, PLATEN_DISPLACEMENT_START_M};

pub use super::export_io::{parse_displacements, CsvTarget, ExportProgress};
use super::snapshot::Snapshot;
pub use super::state_machine::{FmiError, FmiFunction, FmiResult, State, StatusKind};
use super::values::check_finite;
pub use super::values::MAX_THREADS;

/// Input derivatives set for the next step (`fmi2SetRealInputDerivatives`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct InputDerivatives {
    /// d(platen_displacement)/dt (m/s).
    pub velocity_m_s: f64,
    /// d2(platen_displacement)/dt2 (m/s^2).
    pub acceleration_m_s2: f64,
}

/// The parameters that are not model parameters: export and execution settings.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Settings {
    /// `vtk_output_dir` as set ("" = no VTK output).
    pub vtk_output_dir: String,
    /// `vtk_interval` (s).
    pub vtk_interval_s: f64,
    /// `bond_csv_displacements` as set.
    pub bond_csv_displacements: String,
    /// `threads` (0 = one thread per core, in the instance's own pool).
    pub threads: u32,
}

/// Everything an FMU state snapshot holds: the state machine, parameters, inputs, time,
/// the world and the export progress. Pointer-free and serde-serializable.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModelState {
    pub(super) state: State,
    pub(super) params: Params,
    pub(super) structure: String,
    pub(super) settings: Settings,
    pub(super) platen_displacement_m: f64,
    pub(super) input_derivatives: Option<InputDerivatives>,
    pub(super) time_s: f64,
    pub(super) stop_time_s: Option<f64>,
    /// The world: provisional (built on demand from the current parameters) in
    /// initialization mode, the simulated one afterwards.
    pub(super) world: Option<World>,
    pub(super) export: ExportProgress,
    /// The solver `fmi2DoStep` uses now: the `solver` parameter from
    /// `fmi2ExitInitializationMode` on, until a quasi-static step reaches the onset of a bond
    /// failure, after which it is [`Solver::Explicit`] for the rest of the run.
    pub(super) active_solver: Solver,
}

impl ModelState {
    pub(super) fn new() -> Self {
        ModelState {
            state: State::Instantiated,
            params: Params::default(),
            structure: DEFAULT_STRUCTURE.to_string(),
            settings: Settings::default(),
            platen_displacement_m: PLATEN_DISPLACEMENT_START_M,
            input_derivatives: None,
            time_s: 0.0,
            stop_time_s: None,
            world: None,
            export: ExportProgress::default(),
            active_solver: Solver::default(),
        }
    }
}

/// Totals of the quasi-static solver's counters over the run of an instance (since
/// instantiation or `fmi2Reset`), logged at `fmi2Terminate`. Diagnostics, not FMU state: a
/// restored FMU state does not roll them back.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct QuasiStaticStats {
    /// Communication steps solved by `equilibrate` (including the one that found a failure
    /// onset).
    pub steps: u64,
    /// Newton iterations over all steps.
    pub newton_iterations: u64,
    /// Sub-increments over all steps.
    pub sub_increments: u64,
    /// Factorisations of the tangent over all steps.
    pub factorizations: u64,
    /// Wall time spent in the factorisations (s).
    pub factorization_time_s: f64,
    /// GMRES solves of the large-block method that stopped short of their tolerance.
    pub krylov_failures: u64,
    /// LU factorisations of K the large-block method fell back to: the LDL^T of the
    /// symmetric part failed, or GMRES did not converge with a fresh one.
    pub lu_fallbacks_ldlt: u64,
    /// See `lu_fallbacks_ldlt`.
    pub lu_fallbacks_krylov: u64,
}

impl QuasiStaticStats {
    fn add(&mut self, r: &QuasiStaticReport) {
        self.steps += 1;
        self.newton_iterations += u64::from(r.newton_iterations);
        self.sub_increments += u64::from(r.sub_increments);
        self.factorizations += u64::from(r.factorizations);
        self.factorization_time_s += r.factorization_time_s;
        self.krylov_failures += u64::from(r.krylov_failures);
        self.lu_fallbacks_ldlt += u64::from(r.lu_fallbacks_ldlt);
        self.lu_fallbacks_krylov += u64::from(r.lu_fallbacks_krylov);
    }

    /// The line logged at `fmi2Terminate` (the benchmark reads it).
    pub fn summary(&self) -> String {
        let per = |n: u64| n as f64 / self.steps.max(1) as f64;
        let per_factorization_s = self.factorization_time_s / self.factorizations.max(1) as f64;
        format!(
            "quasi_static solver: {} steps, {} Newton iterations ({:.2} per step), {} \
             sub-increments ({:.2} per step), {} factorisations ({:.2} per step), {:.3e} s per \
             factorisation ({:.3e} s in all), {} GMRES solves short of tolerance, {} LU \
             fallbacks ({} LDL^T failed, {} GMRES not converged)",
            self.steps,
            self.newton_iterations,
            per(self.newton_iterations),
            self.sub_increments,
            per(self.sub_increments),
            self.factorizations,
            per(self.factorizations),
            per_factorization_s,
            self.factorization_time_s,
            self.krylov_failures,
            self.lu_fallbacks_ldlt + self.lu_fallbacks_krylov,
            self.lu_fallbacks_ldlt,
            self.lu_fallbacks_krylov,
        )
    }
}

/// The start of the message logged when a quasi-static run switches to explicit at a bond
/// failure onset (status fmi2OK, category `logStatusWarning`); the harness prints messages
/// with it like warnings.
pub const SOLVER_SWITCH_PREFIX: &str = "solver: ";

/// Largest number of DEM time steps one `fmi2DoStep` may take; a longer communication step
/// is refused (it would block the caller for hours, or forever for an absurd step size).
pub const MAX_DEM_STEPS_PER_DO_STEP: f64 = 1e8;

/// One FMU instance.
#[derive(Debug)]
pub struct Instance {
    pub(super) name: String,
    pub(super) resource_dir: Option<PathBuf>,
    pub(super) model: ModelState,
    pub(super) log_filter: LogFilter,
    pub(super) pending_logs: Vec<LogRecord>,
    /// Live FMU states, keyed by the address of their heap allocation (the opaque
    /// `fmi2FMUstate` handle): handles are checked here, never dereferenced.
    pub(super) fmu_states: BTreeMap<usize, Box<Snapshot>>,
    /// This instance's thread pool, in which every call runs (not state: built by the first
    /// call, rebuilt between calls when `threads` changed, joined when the instance is
    /// dropped).
    pub(super) pool: Option<Arc<InstancePool>>,
    /// Counters of the quasi-static solver (not state, see [`QuasiStaticStats`]).
    pub(super) quasi_static_stats: QuasiStaticStats,
    /// The world's observables as the output getters last computed them (not state): kept
    /// while only variable getters are called, dropped by every other call (any call that
    /// can change the world), so a host that reads the Real and the Integer outputs after
    /// each step computes them once (a pass over every bond).
    pub(super) outputs_cache: Option<crate::model::Observables>,
}

/// Whether a call of `f` in `state` runs on the caller's thread rather than in the pool
/// (module docs, "Threads"): the variable getters and setters, which never reach the model's
/// parallel code (rayon), except the getters in initialization mode, which may build the
/// world (`Instance::ensure_world`).
fn runs_on_caller(f: FmiFunction, state: State) -> bool {
    use FmiFunction::*;
    match f {
        SetReal | SetInteger | SetBoolean | SetString => true,
        GetReal | GetInteger | GetBoolean | GetString => state != State::InitializationMode,
        _ => false,
    }
}

impl Instance {
    /// The instance right after `fmi2Instantiate`. `resource_dir` is the decoded
    /// `fmuResourceLocation` (relative structure file paths are resolved against it).
    pub fn new(name: &str, resource_dir: Option<PathBuf>, logging_on: bool) -> Self {
        Instance {
            name: name.to_string(),
            resource_dir,
            model: ModelState::new(),
            log_filter: LogFilter::new(logging_on),
            pending_logs: Vec::new(),
            fmu_states: BTreeMap::new(),
            pool: None,
            quasi_static_stats: QuasiStaticStats::default(),
            outputs_cache: None,
        }
    }

    /// The instance name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.model.state
    }

    /// The current communication point (s).
    pub fn time_s(&self) -> f64 {
        self.model.time_s
    }

    /// The world, once built.
    pub fn world(&self) -> Option<&World> {
        self.model.world.as_ref()
    }

    /// Sets the resources folder (decoded `fmuResourceLocation`).
    pub fn set_resource_dir(&mut self, dir: Option<PathBuf>) {
        self.resource_dir = dir;
    }

    /// The resources folder in use.
    pub fn resource_dir(&self) -> Option<&std::path::Path> {
        self.resource_dir.as_deref()
    }

    /// Number of live FMU states.
    pub fn fmu_state_count(&self) -> usize {
        self.fmu_states.len()
    }

    /// The solver `fmi2DoStep` uses now (the `solver` parameter until a quasi-static run
    /// switched to explicit at a bond failure onset).
    pub fn active_solver(&self) -> Solver {
        self.model.active_solver
    }

    /// The quasi-static solver's counters since instantiation or reset.
    pub fn quasi_static_stats(&self) -> QuasiStaticStats {
        self.quasi_static_stats
    }

    /// Queues a message if its category is on. `All` is never used as a message category.
    pub fn log(&mut self, status: Status, message: impl Into<String>) {
        self.log_in(status, LogCategory::for_status(status), message);
    }

    /// Queues a message of `status` in `category` if that category is on (an `fmi2OK`
    /// message the host should see like a warning goes to `logStatusWarning`).
    pub fn log_in(&mut self, status: Status, category: LogCategory, message: impl Into<String>) {
        if self.log_filter.is_on(category) {
            self.pending_logs.push(LogRecord {
                status,
                category,
                message: message.into(),
            });
        }
    }

    /// The queued messages, oldest first; the queue is emptied.
    pub fn take_log_records(&mut self) -> Vec<LogRecord> {
        std::mem::take(&mut self.pending_logs)
    }

    /// Checks the state machine for `f`: `Err` ("illegal call sequence") if not allowed.
    pub fn check_call(&self, f: FmiFunction) -> FmiResult<()> {
        if f.is_allowed_in(self.model.state) {
            Ok(())
        } else {
            Err(FmiError::refused(format!(
                "illegal call sequence: {} is not allowed in state {:?}",
                f.name(),
                self.model.state
            )))
        }
    }

    /// The instance's pool for the current `threads` setting, (re)built if needed. Called
    /// between calls only (never inside the pool: dropping an old pool joins its threads).
    fn pool_for_call(&mut self) -> FmiResult<Arc<InstancePool>> {
        let setting = self.model.settings.threads;
        match &self.pool {
            Some(pool) if pool.setting() == setting => Ok(Arc::clone(pool)),
            _ => {
                // Join the old pool's threads before starting the new one.
                self.pool = None;
                let pool =
                    Arc::new(InstancePool::new(setting, &self.name).map_err(FmiError::refused)?);
                self.pool = Some(Arc::clone(&pool));
                Ok(pool)
            }
        }
    }

    /// The number of worker threads of the instance's pool (0 before the first call).
    pub fn pool_threads(&self) -> usize {
        self.pool.as_ref().map_or(0, |p| p.num_threads())
    }

    /// Runs one FMI call in the instance's pool: state check, body, error logging and the
    /// Error state transition.
    pub(super) fn call<T: Send>(
        &mut self,
        f: FmiFunction,
        body: impl FnOnce(&mut Self) -> FmiResult<T> + Send,
    ) -> FmiResult<T> {
        let on_caller = runs_on_caller(f, self.model.state);
        self.call_where(f, on_caller, body)
    }

    /// [`Self::call`] on the caller's thread if `on_caller`, else in the pool.
    fn call_where<T: Send>(
        &mut self,
        f: FmiFunction,
        on_caller: bool,
        body: impl FnOnce(&mut Self) -> FmiResult<T> + Send,
    ) -> FmiResult<T> {
        if !matches!(
            f,
            FmiFunction::GetReal
                | FmiFunction::GetInteger
                | FmiFunction::GetBoolean
                | FmiFunction::GetString
        ) {
            self.outputs_cache = None;
        }
        let mut result = if on_caller {
            self.check_call(f).and_then(|()| body(self))
        } else {
            match self.pool_for_call() {
                Ok(pool) => pool.install(|| self.check_call(f).and_then(|()| body(self))),
                Err(e) => Err(e),
            }
        };
        if let Err(e) = &mut result {
            e.logged = true;
            if e.poisoned {
                self.model.state = State::Error;
            }
            let suffix = if e.poisoned {
                "; the instance is now in the Error state (fmi2Reset or fmi2SetFMUstate recover)"
            } else {
                ""
            };
            let message = format!("{}: {}{suffix}", f.name(), e.message);
            self.log(e.status, message);
        }
        result
    }

    /// Records a panic caught by the exports in function `f`: the instance goes to the Error
    /// state (Fatal if the panic happened while recovering).
    pub fn record_panic(&mut self, f: FmiFunction, message: &str) {
        let recovering = matches!(
            f,
            FmiFunction::Reset | FmiFunction::SetFMUstate | FmiFunction::FreeInstance
        );
        self.model.state = if recovering {
            State::Fatal
        } else {
            State::Error
        };
        let status = if recovering {
            Status::Fatal
        } else {
            Status::Error
        };
        self.log(
            status,
            format!(
                "{}: internal error (panic): {message}; the instance is now in the {:?} state",
                f.name(),
                self.model.state
            ),
        );
    }

    /// `fmi2SetDebugLogging`.
    pub fn set_debug_logging(&mut self, on: bool, categories: &[&str]) -> FmiResult<()> {
        self.call(FmiFunction::SetDebugLogging, |s| {
            s.log_filter.set(on, categories).map_err(FmiError::refused)
        })
    }

    /// `fmi2SetupExperiment`. The tolerance is not used (fixed-step explicit integration).
    pub fn setup_experiment(
        &mut self,
        tolerance: Option<f64>,
        start_time_s: f64,
        stop_time_s: Option<f64>,
    ) -> FmiResult<()> {
        self.call(FmiFunction::SetupExperiment, |s| {
            check_finite("startTime", start_time_s, "s")?;
            if let Some(stop) = stop_time_s {
                if !(stop.is_finite() && stop >= start_time_s) {
                    return Err(FmiError::refused(format!(
                        "stopTime = {} s is invalid: must be finite and >= startTime = {} s",
                        real(stop),
                        real(start_time_s)
                    )));
                }
            }
            if let Some(tol) = tolerance {
                s.log(
                    Status::Ok,
                    format!("tolerance {tol} ignored: fixed-step explicit DEM integration"),
                );
            }
            s.model.time_s = start_time_s;
            s.model.stop_time_s = stop_time_s;
            Ok(())
        })
    }

    /// `fmi2EnterInitializationMode`.
    pub fn enter_initialization_mode(&mut self) -> FmiResult<()> {
        self.call(FmiFunction::EnterInitializationMode, |s| {
            s.model.state = State::InitializationMode;
            Ok(())
        })
    }

    /// Builds the world from the current parameters; messages name the offending parameter,
    /// or the file and line of a structure file.
    pub(super) fn build_world(&mut self) -> Result<World, String> {
        let kind = StructureKind::parse(&self.model.structure, None).map_err(|e| e.to_string())?;
        let kind = match kind {
            StructureKind::File(path) => {
                let r = paths::resolve(
                    "structure",
                    &path.to_string_lossy(),
                    &paths::current_dir("structure")?,
                    self.resource_dir.as_deref(),
                );
                if let Some(w) = r.warning {
                    self.log(Status::Warning, w);
                }
                self.log(Status::Ok, format!("structure file: {}", r.path.display()));
                StructureKind::File(r.path)
            }
            built_in => built_in,
        };
        let structure = kind.build(&self.model.params).map_err(|e| e.to_string())?;
        World::new(&self.model.params, &structure).map_err(|e| e.to_string())
    }

    /// Logs, at warning level, the warnings the world raised since the last call.
    pub(super) fn log_world_warnings(&mut self) {
        let warnings = match self.model.world.as_mut() {
            Some(world) => world.take_warnings(),
            None => return,
        };
        for w in warnings {
            self.log(Status::Warning, w);
        }
    }

    /// Builds the (provisional) world if there is none.
    pub(super) fn ensure_world(&mut self) -> Result<&World, String> {
        if self.model.world.is_none() {
            let world = self.build_world()?;
            let o = world.observables();
            self.log(
                Status::Ok,
                format!(
                    "world built: structure `{}`, {} particles, {} bonds, time step {:e} s",
                    world.structure_name(),
                    world.particles().len(),
                    o.intact_bonds + o.broken_bonds,
                    world.time_step_s()
                ),
            );
            self.model.world = Some(world);
            self.log_world_warnings();
        }
        Ok(self.model.world.as_ref().expect("just built"))
    }

    /// `fmi2ExitInitializationMode`: builds the world and starts the exports (VTK frame 0).
    /// A failure (invalid parameter, unreadable structure file, time step too large, an
    /// output folder that cannot be created) is refused with the engine's message and the
    /// instance stays in initialization mode.
    pub fn exit_initialization_mode(&mut self) -> FmiResult<()> {
        self.call(FmiFunction::ExitInitializationMode, |s| {
            s.ensure_world()
                .map_err(|e| FmiError::refused(format!("cannot build the model: {e}")))?;
            s.model.export = s.start_export().map_err(FmiError::refused)?;
            s.model.active_solver = s.model.params.solver;
            s.model.state = State::StepComplete;
            Ok(())
        })
    }

    /// `fmi2Terminate`: writes the final VTK frame if the state has moved on since the last
    /// one, and logs the bond tables whose displacement was never reached and (logEvents)
    /// the quasi-static solver's counters if it ran.
    pub fn terminate(&mut self) -> FmiResult<()> {
        self.call(FmiFunction::Terminate, |s| {
            if s.quasi_static_stats.steps > 0 {
                let summary = s.quasi_static_stats.summary();
                s.log(Status::Ok, summary);
            }
            s.finish_exports()
                .map_err(|e| FmiError::failed(format!("the final export failed: {e}")))?;
            s.model.state = State::Terminated;
            Ok(())
        })
    }

    /// `fmi2Reset`: back to the state right after instantiation (default parameters, time 0,
    /// no world, no exports). Log settings and live FMU states are kept; files already
    /// written stay (a new run overwrites them).
    pub fn reset(&mut self) -> FmiResult<()> {
        self.call(FmiFunction::Reset, |s| {
            s.model = ModelState::new();
            s.quasi_static_stats = QuasiStaticStats::default();
            s.log(Status::Ok, "reset to the state after instantiation");
            Ok(())
        })
    }

    /// `fmi2DoStep`: integrates exactly from `current_communication_point_s` to
    /// `current_communication_point_s + step_s` with the platen on a linear ramp to the set
    /// `platen_displacement` (or on the Taylor path of the input derivatives).
    pub fn do_step(&mut self, current_communication_point_s: f64, step_s: f64) -> FmiResult<()> {
        // A quasi-static step that reaches no parallel code runs on the caller's thread
        // (module docs, "Threads"); its explicit rest after a bond failure onset goes to the
        // pool (`quasi_static_step`).
        let on_caller = self.model.state == State::StepComplete
            && self.model.active_solver == Solver::QuasiStatic
            && self
                .model
                .world
                .as_ref()
                .is_some_and(World::equilibrate_is_sequential);
        self.call_where(FmiFunction::DoStep, on_caller, |s| {
            let (tc, h) = (current_communication_point_s, step_s);
            let (tc_text, h_text) = (real(tc), real(h));
            if !(h.is_finite() && h > 0.0) {
                return Err(FmiError::refused(format!(
                    "communicationStepSize = {h_text} s is invalid: must be finite and > 0"
                )));
            }
            check_finite("currentCommunicationPoint", tc, "s")?;
            let t = s.model.time_s;
            let tol = 1e-9 * t.abs().max(h);
            if (tc - t).abs() > tol {
                return Err(FmiError::refused(format!(
                    "currentCommunicationPoint = {tc_text} s does not match the time of the \
                     FMU, {} s (difference {:e} s)",
                    real(t),
                    tc - t
                )));
            }
            if let Some(stop) = s.model.stop_time_s {
                if tc + h > stop + 1e-9 * stop.abs().max(h) {
                    return Err(FmiError::refused(format!(
                        "a step from {tc_text} s by {h_text} s ends after stopTime = {} s",
                        real(stop)
                    )));
                }
            }
            let dt = s
                .model
                .world
                .as_ref()
                .ok_or_else(|| FmiError::failed("no world (internal error)"))?
                .time_step_s();
            if h / dt > MAX_DEM_STEPS_PER_DO_STEP {
                return Err(FmiError::refused(format!(
                    "communicationStepSize = {h_text} s is invalid: it needs {:.3e} DEM time steps of \
                     {dt:e} s, more than the limit of {MAX_DEM_STEPS_PER_DO_STEP:e} per \
                     fmi2DoStep; use shorter communication steps",
                    h / dt
                )));
            }
            let path = match s.model.input_derivatives {
                Some(d) => PlatenPath::Taylor {
                    displacement_m: s.model.platen_displacement_m,
                    velocity_m_s: d.velocity_m_s,
                    acceleration_m_s2: d.acceleration_m_s2,
                },
                None => PlatenPath::LinearTo {
                    displacement_m: s.model.platen_displacement_m,
                },
            };
            // Runs on the instance's pool already (see `call`).
            let result = match s.model.active_solver {
                Solver::Explicit => s
                    .model
                    .world
                    .as_mut()
                    .ok_or_else(|| FmiError::failed("no world (internal error)"))?
                    .advance(h, &path),
                Solver::QuasiStatic => s.quasi_static_step(tc, h, &path)?,
            };
            match result {
                Ok(()) => {}
                // Refused before any integration step: nothing changed.
                Err(e @ ModelError::InvalidInput { .. }) => {
                    return Err(FmiError::refused(e.to_string()))
                }
                // A sudden jump of the input, refused before any integration step: nothing
                // changed. fmi2Error, not fmi2Discard: FMI 2.0 defines Discard as "repeat
                // with a shorter step", which can never meet a speed limit (hosts retried
                // forever), while every host stops at an Error.
                Err(e @ ModelError::PlatenTooFast { .. }) => {
                    return Err(FmiError::refused(format!(
                        "{e}: the input moves the platen faster than max_platen_speed (a \
                         sudden jump of platen_displacement?); a shorter step cannot help. \
                         Give the input as a ramp, or raise max_platen_speed"
                    )))
                }
                Err(e) => {
                    return Err(FmiError::failed(format!(
                        "the step from {tc_text} s by {h_text} s failed: {e}"
                    )))
                }
            }
            s.log_world_warnings();
            s.model.time_s = tc + h;
            s.model.input_derivatives = None;
            s.write_exports().map_err(|e| {
                FmiError::failed(format!(
                    "the step from {tc_text} s by {h_text} s was computed, but the export failed: \
                     {e}"
                ))
            })
        })
    }

    /// One communication step of the quasi-static solver: the equilibrium at the end of the
    /// step's platen path (the same end as the explicit path: the set value, or the Taylor
    /// polynomial's end). The speed guard does not apply to it (an equilibrium has no
    /// dynamics: a jump of the input is a larger increment, nothing else). At a bond failure
    /// onset the instance switches to explicit and integrates the rest of the step, from the
    /// onset (equilibrium, velocities zero) on a linear ramp to the step's end position; that
    /// ramp is under the speed guard again, and a step whose explicit rest would be too fast
    /// is refused as a whole (the outer `Err`, a refusal: the world and the mode as before
    /// it). The inner result is classified like the explicit `advance`'s.
    fn quasi_static_step(
        &mut self,
        tc: f64,
        h: f64,
        path: &PlatenPath,
    ) -> FmiResult<Result<(), ModelError>> {
        let world = self
            .model
            .world
            .as_mut()
            .ok_or_else(|| FmiError::failed("no world (internal error)"))?;
        let u0 = world.platen_displacement_m();
        let u_end = path.end(u0, h);
        // The checks of `World::advance`, which `equilibrate` does not see (it gets the end).
        if !(u_end.is_finite() && u_end >= 0.0) {
            return Ok(Err(ModelError::InvalidInput {
                name: "platen_displacement",
                value: u_end,
                reason: "must be finite and >= 0 (the platen cannot rise above its first-touch \
                         position)",
            }));
        }
        // The explicit rest after an onset moves at about the step's mean speed: keep a copy
        // to refuse the whole step with if that is near the limit.
        let limit = world.params().max_platen_speed_m_s;
        let backup = ((u_end - u0).abs() / h > 0.5 * limit).then(|| world.clone());
        let outcome = match world.equilibrate(u_end, h) {
            Ok(outcome) => outcome,
            Err(e) => return Ok(Err(e)),
        };
        let (fraction, report) = match outcome {
            QuasiStaticOutcome::Converged(report) => {
                self.quasi_static_stats.add(&report);
                return Ok(Ok(()));
            }
            QuasiStaticOutcome::BondFailureOnset { fraction, report } => (fraction, report),
        };
        self.quasi_static_stats.add(&report);
        let u_onset = world.platen_displacement_m();
        let t_onset = tc + fraction * h;
        let rest_s = (1.0 - fraction) * h;
        let rest = PlatenPath::LinearTo {
            displacement_m: u_end,
        };
        if rest_s > 0.0 && rest.max_speed_m_s(u_onset, rest_s) > limit {
            let speed = rest.max_speed_m_s(u_onset, rest_s);
            return match backup {
                Some(before) => {
                    *world = before;
                    Err(FmiError::refused(format!(
                        "a bond reaches its strength within this quasi_static step, at \
                         platen_displacement = {} m; the explicit solver that continues from \
                         there would move the platen to {} m at {speed:e} m/s, above \
                         max_platen_speed = {limit:e} m/s: the step is refused and nothing \
                         changed. Give the input as a ramp from here, or raise max_platen_speed",
                        real(u_onset),
                        real(u_end)
                    )))
                }
                None => Err(FmiError::failed(format!(
                    "a bond failure onset at u = {} m needs the explicit rest of the step at \
                     {speed:e} m/s, above max_platen_speed (internal error: no copy of the \
                     world to refuse the step with)",
                    real(u_onset)
                ))),
            };
        }
        self.model.active_solver = Solver::Explicit;
        self.log_in(
            Status::Ok,
            LogCategory::StatusWarning,
            format!(
                "{SOLVER_SWITCH_PREFIX}a bond reaches its strength at platen displacement {} m, t = {} s \
                 (fraction {} of the step from {} s): switching from quasi_static to explicit \
                 for the rest of the run",
                real(u_onset),
                real(t_onset),
                real(fraction),
                real(tc)
            ),
        );
        if rest_s > 0.0 {
            // In the pool: this step may have run on the caller's thread (`do_step`); on
            // one of the pool's threads `install` runs it in place.
            let pool = self.pool_for_call()?;
            let world = self
                .model
                .world
                .as_mut()
                .ok_or_else(|| FmiError::failed("no world (internal error)"))?;
            return Ok(pool.install(|| world.advance(rest_s, &rest)));
        }
        Ok(Ok(()))
    }

    /// `fmi2CancelStep`: never allowed (steps are synchronous).
    pub fn cancel_step(&mut self) -> FmiResult<()> {
        self.call(FmiFunction::CancelStep, |_| Ok(()))
    }

    fn status_unavailable(kind: StatusKind, f: FmiFunction) -> FmiError {
        FmiError::discard(format!(
            "status kind {kind:?} is not available through {} (steps are synchronous)",
            f.name()
        ))
    }

    /// `fmi2GetStatus`: no kind is available (fmi2DoStepStatus only after fmi2Pending).
    pub fn get_status(&mut self, kind: StatusKind) -> FmiResult<Status> {
        self.call(FmiFunction::GetStatus, |_| {
            Err(Self::status_unavailable(kind, FmiFunction::GetStatus))
        })
    }

    /// `fmi2GetRealStatus`: `fmi2LastSuccessfulTime` gives the current time.
    pub fn get_real_status(&mut self, kind: StatusKind) -> FmiResult<f64> {
        self.call(FmiFunction::GetRealStatus, |s| match kind {
            StatusKind::LastSuccessfulTime => Ok(s.model.time_s),
            _ => Err(Self::status_unavailable(kind, FmiFunction::GetRealStatus)),
        })
    }

    /// `fmi2GetIntegerStatus`: no kind is available.
    pub fn get_integer_status(&mut self, kind: StatusKind) -> FmiResult<i32> {
        self.call(FmiFunction::GetIntegerStatus, |_| {
            Err(Self::status_unavailable(
                kind,
                FmiFunction::GetIntegerStatus,
            ))
        })
    }

    /// `fmi2GetBooleanStatus`: `fmi2Terminated` is false (the FMU never asks to stop).
    pub fn get_boolean_status(&mut self, kind: StatusKind) -> FmiResult<bool> {
        self.call(FmiFunction::GetBooleanStatus, |_| match kind {
            StatusKind::Terminated => Ok(false),
            _ => Err(Self::status_unavailable(
                kind,
                FmiFunction::GetBooleanStatus,
            )),
        })
    }

    /// `fmi2GetStringStatus`: no kind is available (no pending step).
    pub fn get_string_status(&mut self, kind: StatusKind) -> FmiResult<String> {
        self.call(FmiFunction::GetStringStatus, |_| {
            Err(Self::status_unavailable(kind, FmiFunction::GetStringStatus))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fmi::logging::LogCategory;
    use crate::fmi::variables::{self, Causality, VarType};

    fn vr(name: &str) -> u32 {
        variables::by_name(name).unwrap().value_reference
    }

    fn initialized(structure: &str) -> Instance {
        let mut i = Instance::new("test", None, true);
        i.setup_experiment(None, 0.0, None).unwrap();
        i.enter_initialization_mode().unwrap();
        i.set_string(&[vr("structure")], &[structure.to_string()])
            .unwrap();
        i.exit_initialization_mode().unwrap();
        i
    }

    fn outputs(i: &mut Instance) -> Vec<f64> {
        let vrs: Vec<u32> = variables::VARIABLES
            .iter()
            .filter(|v| v.causality == Causality::Output && v.var_type == VarType::Real)
            .map(|v| v.value_reference)
            .collect();
        let mut out = vec![0.0; vrs.len()];
        i.get_real(&vrs, &mut out).unwrap();
        out
    }

    fn ramp(i: &mut Instance, steps: usize, h: f64, speed: f64) {
        for _ in 0..steps {
            let t = i.time_s();
            i.set_real(&[vr("platen_displacement")], &[speed * (t + h)])
                .unwrap();
            i.do_step(t, h).unwrap();
        }
    }

    /// The outputs the getters keep between calls are those of the current world: a step,
    /// a restored FMU state and a reset each give the new values, and a getter of the
    /// Integer outputs after one of the Real ones sees the same world.
    #[test]
    fn kept_outputs_follow_every_change_of_the_world() {
        let mut i = initialized("doublet");
        let force = |i: &mut Instance| {
            let mut f = [0.0];
            i.get_real(&[vr("reaction_force")], &mut f).unwrap();
            f[0]
        };
        ramp(&mut i, 20, 1e-4, 2e-3);
        let saved = i.get_fmu_state(None).unwrap();
        let f1 = force(&mut i);
        assert_eq!(force(&mut i), f1, "a getter changes nothing");
        assert!(f1 > 0.0, "the platen is in contact after 4 um: {f1}");
        // A step changes the world; the force must follow (it grows under compression).
        ramp(&mut i, 1, 1e-4, 2e-3);
        let f2 = force(&mut i);
        assert!(f2 > f1, "after a step: {f2} vs {f1}");
        let mut n = [0];
        i.get_integer(&[vr("intact_bonds")], &mut n).unwrap();
        assert_eq!(n[0], 1, "the doublet's one bond");
        // Restoring the saved state gives the saved outputs back.
        i.set_fmu_state(saved).unwrap();
        assert_eq!(force(&mut i), f1);
        // A reset goes back to the unloaded world: the platen just touches, no force.
        i.reset().unwrap();
        i.enter_initialization_mode().unwrap();
        assert_eq!(force(&mut i), 0.0);
    }

    #[test]
    fn state_machine_table() {
        use FmiFunction::*;
        assert!(DoStep.is_allowed_in(State::StepComplete));
        assert!(!DoStep.is_allowed_in(State::InitializationMode));
        assert!(!GetReal.is_allowed_in(State::Instantiated));
        assert!(SetReal.is_allowed_in(State::Instantiated));
        assert!(!SetReal.is_allowed_in(State::Terminated));
        assert!(!ExitInitializationMode.is_allowed_in(State::Instantiated));
        assert!(!CancelStep.is_allowed_in(State::StepComplete));
        for f in FmiFunction::ALL {
            assert!(
                f == FreeInstance
                    || f == GetVersion
                    || f == GetTypesPlatform
                    || !f.is_allowed_in(State::Fatal),
                "{f:?}"
            );
            assert!(f.name().starts_with("fmi2"));
        }
    }

    #[test]
    fn illegal_call_sequence_is_refused_and_logged() {
        let mut i = Instance::new("t", None, false);
        let e = i.do_step(0.0, 1e-3).unwrap_err();
        assert_eq!(e.status, Status::Error);
        assert!(e.message.contains("illegal call sequence"), "{}", e.message);
        let logs = i.take_log_records();
        assert_eq!(logs.len(), 1);
        assert_eq!(logs[0].category, LogCategory::StatusError);
        assert!(logs[0]
            .message
            .starts_with("fmi2DoStep: illegal call sequence"));
        assert_eq!(
            i.state(),
            State::Instantiated,
            "a refused call changes nothing"
        );
        let mut v = [0.0];
        assert!(i.get_real(&[vr("reaction_force")], &mut v).is_err());
        i.enter_initialization_mode().unwrap();
        assert!(i.enter_initialization_mode().is_err());
        assert!(i.setup_experiment(None, 0.0, None).is_err());
    }

    #[test]
    fn parameters_and_inputs() {
        let mut i = Instance::new("t", None, true);
        let mut v = [0.0];
        i.enter_initialization_mode().unwrap();
        i.get_real(&[vr("bond_youngs_modulus")], &mut v).unwrap();
        assert_eq!(v[0], 136e6);
        i.set_real(&[vr("bond_youngs_modulus")], &[100e6]).unwrap();
        i.get_real(&[vr("bond_youngs_modulus")], &mut v).unwrap();
        assert_eq!(v[0], 100e6);
        let e = i
            .set_real(&[vr("particle_poisson_ratio")], &[0.7])
            .unwrap_err();
        assert!(
            e.message.contains("particle_poisson_ratio"),
            "{}",
            e.message
        );
        let e = i
            .set_real(&[vr("platen_displacement")], &[-1e-3])
            .unwrap_err();
        assert!(e.message.contains("platen_displacement") && e.message.contains("-0.001"));
        let e = i
            .set_real(&[vr("platen_displacement")], &[f64::NAN])
            .unwrap_err();
        assert!(e.message.contains("NaN"));
        // Atomic: the first value is not applied when the second is refused.
        assert!(i
            .set_real(&[vr("bond_youngs_modulus"), 9999], &[1e6, 0.0])
            .is_err());
        i.get_real(&[vr("bond_youngs_modulus")], &mut v).unwrap();
        assert_eq!(v[0], 100e6);
        let e = i.set_real(&[vr("reaction_force")], &[1.0]).unwrap_err();
        assert!(e.message.contains("output"));
        let e = i.set_real(&[vr("seed")], &[1.0]).unwrap_err();
        assert!(e.message.contains("Integer"));
        assert!(i.set_integer(&[vr("seed")], &[-3]).is_err());
        i.set_integer(&[vr("seed")], &[7]).unwrap();
        let mut s = [0];
        i.get_integer(&[vr("seed")], &mut s).unwrap();
        assert_eq!(s[0], 7);
        let e = i
            .set_string(&[vr("structure")], &["cube".to_string()])
            .unwrap_err();
        assert!(e.message.contains("cube"));
        assert_eq!(
            i.get_string(&[vr("structure")]).unwrap(),
            ["cubic_tetrahedral"]
        );
        assert!(i.set_boolean(&[1], &[true]).is_err());
        i.set_boolean(&[], &[]).unwrap();
        // Provisional world in initialization mode.
        let mut n = [0];
        i.get_integer(&[vr("intact_bonds")], &mut n).unwrap();
        assert!(n[0] > 0);
        i.exit_initialization_mode().unwrap();
        let e = i
            .set_real(&[vr("bond_youngs_modulus")], &[1e6])
            .unwrap_err();
        assert!(e.message.contains("fixed parameter"));
        i.set_real(&[vr("platen_displacement")], &[1e-6]).unwrap();
    }

    #[test]
    fn bad_structure_file_names_the_line() {
        let dir = std::env::temp_dir().join(format!("agglo_fmi_test_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("bad.csv"), "# c\n0,0,0\n0,0,zz\n").unwrap();
        let mut i = Instance::new("t", Some(dir.clone()), false);
        i.enter_initialization_mode().unwrap();
        i.set_string(&[vr("structure")], &["bad.csv".to_string()])
            .unwrap();
        let e = i.exit_initialization_mode().unwrap_err();
        assert!(e.message.contains("bad.csv:3"), "{}", e.message);
        assert_eq!(i.state(), State::InitializationMode);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn do_step_checks_and_time_sync() {
        let mut i = initialized("doublet");
        assert!(i.do_step(0.0, 0.0).is_err());
        assert!(i.do_step(0.0, -1e-3).is_err());
        assert!(i.do_step(0.0, f64::NAN).is_err());
        assert!(i.do_step(0.1, 1e-3).is_err());
        assert_eq!(i.state(), State::StepComplete);
        i.set_real(&[vr("platen_displacement")], &[1e-6]).unwrap();
        i.do_step(0.0, 1e-3).unwrap();
        assert_eq!(i.time_s(), 1e-3);
        // A communication point within rounding of the FMU time is accepted and resynced.
        i.do_step(1e-3 + 1e-16, 1e-3).unwrap();
        assert_eq!(i.time_s(), 1e-3 + 1e-16 + 1e-3);
        let mut v = [0.0];
        i.get_real(&[vr("applied_displacement")], &mut v).unwrap();
        assert_eq!(v[0], 1e-6);
        let t = i.get_real_status(StatusKind::LastSuccessfulTime).unwrap();
        assert_eq!(t, i.time_s());
        assert!(!i.get_boolean_status(StatusKind::Terminated).unwrap());
        assert_eq!(
            i.get_status(StatusKind::DoStepStatus).unwrap_err().status,
            Status::Discard
        );
        i.terminate().unwrap();
        assert!(i.do_step(i.time_s(), 1e-3).is_err());
        i.get_real(&[vr("reaction_force")], &mut v).unwrap();
    }

    #[test]
    fn setting_the_input_changes_no_output_before_a_step() {
        // The behaviour behind `dependencies=""` in <Outputs>: the outputs are those of the
        // last communication point until fmi2DoStep moves the platen.
        let mut i = initialized("doublet");
        ramp(&mut i, 5, 1e-3, 2e-3);
        let before = outputs(&mut i);
        i.set_real(&[vr("platen_displacement")], &[50e-6]).unwrap();
        assert_eq!(outputs(&mut i), before);
        i.do_step(i.time_s(), 1e-3).unwrap();
        assert_ne!(outputs(&mut i), before, "the step moves the platen");
    }

    #[test]
    fn stop_time_is_enforced() {
        let mut i = Instance::new("t", None, false);
        i.setup_experiment(None, 0.0, Some(2e-3)).unwrap();
        i.enter_initialization_mode().unwrap();
        i.set_string(&[vr("structure")], &["doublet".to_string()])
            .unwrap();
        i.exit_initialization_mode().unwrap();
        i.do_step(0.0, 2e-3).unwrap();
        assert!(i.do_step(2e-3, 1e-3).is_err());
    }

    #[test]
    fn input_derivatives_follow_taylor_and_are_cleared() {
        let mut i = initialized("doublet");
        i.set_real_input_derivatives(&[vr("platen_displacement")], &[1], &[2e-3])
            .unwrap();
        assert!(i
            .set_real_input_derivatives(&[vr("platen_displacement")], &[3], &[0.0])
            .is_err());
        assert!(i
            .set_real_input_derivatives(&[vr("reaction_force")], &[1], &[0.0])
            .is_err());
        i.do_step(0.0, 1e-3).unwrap();
        let mut v = [0.0];
        i.get_real(&[vr("applied_displacement")], &mut v).unwrap();
        assert!((v[0] - 2e-6).abs() < 1e-18, "{}", v[0]);
        // Cleared: the next step ramps linearly to the set value (0).
        i.do_step(1e-3, 1e-3).unwrap();
        i.get_real(&[vr("applied_displacement")], &mut v).unwrap();
        assert_eq!(v[0], 0.0);
    }

    #[test]
    fn input_derivatives_start_from_the_current_platen_position() {
        // The probe of issue 9: the platen at 20 um (10 ms at 2 mm/s), the host sets
        // u = 22 um with du/dt = -2 mm/s for a 1 ms step. The continuous path,
        // u(tau) = 22e-6 - 2e-3 tau + (20e-6 - 22e-6)(1 - tau / 1e-3) = 20e-6 m, holds the
        // platen still: speed 0 along the step, end at u + v D = 20 um. (Taken as the
        // position at the start, the 22 um made it jump 2 um in the first sub-step.)
        let mut i = initialized("doublet");
        ramp(&mut i, 10, 1e-3, 2e-3);
        let u0 = i.world().unwrap().platen_displacement_m();
        assert!((u0 - 20e-6).abs() < 1e-18, "{u0}");
        i.set_real(&[vr("platen_displacement")], &[22e-6]).unwrap();
        i.set_real_input_derivatives(&[vr("platen_displacement")], &[1], &[-2e-3])
            .unwrap();
        i.do_step(i.time_s(), 1e-3).unwrap();
        let platens = i.world().unwrap().platens();
        // Round-off of the path: a few ulp of 2e-6 m over 1e-3 s, well below 1e-9 m/s.
        assert!(
            platens.velocity_m_s.abs() < 1e-9,
            "{}",
            platens.velocity_m_s
        );
        assert!((platens.displacement_m - 20e-6).abs() < 1e-18);
    }

    #[test]
    fn the_speed_guard_sees_the_speed_of_the_offset() {
        // From u0 = 20 um: u = u0 + 0.4 mm, du/dt = 0.3 m/s, d2u/dt2 = -600 m/s^2, D = 1 ms.
        // Speed along the continuous path: 0.3 - 600 tau + 0.4e-3 / 1e-3 = 0.7 - 600 tau,
        // 0.7 m/s at the start, above max_platen_speed = 0.5 m/s: refused. (The mean speed,
        // 0.4 m/s, and the host's polynomial's end speeds, 0.3 m/s, are all below it.)
        let mut i = initialized("doublet");
        ramp(&mut i, 10, 1e-3, 2e-3);
        let u0 = i.world().unwrap().platen_displacement_m();
        let vr_u = vr("platen_displacement");
        i.set_real(&[vr_u], &[u0 + 0.4e-3]).unwrap();
        i.set_real_input_derivatives(&[vr_u, vr_u], &[1, 2], &[0.3, -600.0])
            .unwrap();
        let e = i.do_step(i.time_s(), 1e-3).unwrap_err();
        assert!(e.message.contains("max_platen_speed"), "{}", e.message);
        // Without the offset (u = u0): speed 0.3 - 600 tau, at most 0.3 m/s: accepted, and
        // the platen ends at u0 + 0.3e-3 - 300 * 1e-6 = u0.
        i.set_real(&[vr_u], &[u0]).unwrap();
        i.do_step(i.time_s(), 1e-3).unwrap();
        let u_end = i.world().unwrap().platen_displacement_m();
        assert!((u_end - u0).abs() < 1e-15, "{u_end}");
    }

    #[test]
    fn calls_run_in_the_instance_pool_sized_by_threads() {
        let mut i = Instance::new("pool", None, false);
        assert_eq!(i.pool_threads(), 0, "no pool before the first call");
        i.enter_initialization_mode().unwrap();
        // threads = 0: one per core (rayon's default count, RAYON_NUM_THREADS if set).
        let per_core = std::env::var("RAYON_NUM_THREADS")
            .ok()
            .and_then(|v| v.parse::<usize>().ok())
            .filter(|&n| n > 0)
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        assert_eq!(i.pool_threads(), per_core);
        i.set_integer(&[vr("threads")], &[3]).unwrap();
        // The setters run on the caller's thread: the pool is still the old one.
        i.set_string(&[vr("structure")], &["doublet".to_string()])
            .unwrap();
        assert_eq!(i.pool_threads(), per_core);
        // Rebuilt between calls, before the next pooled one runs (a getter in
        // initialization mode may build the world: pooled).
        let mut f = [0.0];
        i.get_real(&[vr("reaction_force")], &mut f).unwrap();
        assert_eq!(i.pool_threads(), 3);
        let mut n = [0];
        i.get_integer(&[vr("threads")], &mut n).unwrap();
        assert_eq!(n[0], 3);
    }

    #[test]
    fn solver_parameter_is_checked_and_becomes_the_mode_at_initialization() {
        let mut i = Instance::new("t", None, true);
        i.enter_initialization_mode().unwrap();
        assert_eq!(i.get_string(&[vr("solver")]).unwrap(), ["explicit"]);
        // A bad value is refused at once, naming the value and the allowed ones, and the
        // whole call is atomic (the structure of the same call is not applied either).
        let e = i
            .set_string(
                &[vr("structure"), vr("solver")],
                &["doublet".to_string(), "implicit".to_string()],
            )
            .unwrap_err();
        assert!(
            e.message.contains("\"implicit\"")
                && e.message.contains("`explicit`")
                && e.message.contains("`quasi_static`"),
            "{}",
            e.message
        );
        assert_eq!(
            i.get_string(&[vr("structure"), vr("solver")]).unwrap(),
            ["cubic_tetrahedral", "explicit"]
        );
        i.set_string(
            &[vr("structure"), vr("solver")],
            &["doublet".to_string(), "quasi_static".to_string()],
        )
        .unwrap();
        assert_eq!(i.get_string(&[vr("solver")]).unwrap(), ["quasi_static"]);
        assert_eq!(
            i.active_solver(),
            Solver::Explicit,
            "not before initialization"
        );
        i.exit_initialization_mode().unwrap();
        assert_eq!(i.active_solver(), Solver::QuasiStatic);
        let e = i
            .set_string(&[vr("solver")], &["explicit".to_string()])
            .unwrap_err();
        assert!(e.message.contains("fixed parameter"), "{}", e.message);
    }

    fn quasi_static_doublet() -> Instance {
        let mut i = Instance::new("qs", None, true);
        i.setup_experiment(None, 0.0, None).unwrap();
        i.enter_initialization_mode().unwrap();
        i.set_string(
            &[vr("structure"), vr("solver")],
            &["doublet".to_string(), "quasi_static".to_string()],
        )
        .unwrap();
        i.exit_initialization_mode().unwrap();
        i
    }

    #[test]
    fn quasi_static_steps_end_at_rest_on_the_command_and_ignore_the_speed_guard() {
        let mut i = quasi_static_doublet();
        let (mut ke, mut u) = ([0.0], [0.0]);
        // 20 um in a 0.01 ms step: 2 m/s, four times max_platen_speed (0.5 m/s).
        i.set_real(&[vr("platen_displacement")], &[20e-6]).unwrap();
        i.do_step(0.0, 1e-5).unwrap();
        i.get_real(&[vr("kinetic_energy")], &mut ke).unwrap();
        i.get_real(&[vr("applied_displacement")], &mut u).unwrap();
        assert_eq!(ke[0], 0.0, "an equilibrium is at rest");
        assert_eq!(u[0], 20e-6, "the platen is where it was commanded");
        assert_eq!(i.active_solver(), Solver::QuasiStatic);
        // The same jump with the explicit solver is refused by the guard.
        let mut e = initialized("doublet");
        e.set_real(&[vr("platen_displacement")], &[20e-6]).unwrap();
        let err = e.do_step(0.0, 1e-5).unwrap_err();
        assert!(err.message.contains("max_platen_speed"), "{}", err.message);
    }

    #[test]
    fn a_bond_failure_onset_switches_to_explicit_once_and_a_too_fast_rest_is_refused() {
        // The doublet with a compressive strength of 0.2 MPa: its bond fails at an axial force
        // of 0.2e6 Pa x pi (1.3e-3 m)^2 = 1.062 N, which the closed form of SPEC 6.3 puts at
        // u = 2 (9 F^2 / (16 r_p E*^2))^(1/3) + F L_b / (E_b A_b) = 12.1 um + 6.2 um = 18.3 um
        // (E* = 1.2015e9 Pa).
        let mut i = Instance::new("qs", None, true);
        i.setup_experiment(None, 0.0, None).unwrap();
        i.enter_initialization_mode().unwrap();
        i.set_string(
            &[vr("structure"), vr("solver")],
            &["doublet".to_string(), "quasi_static".to_string()],
        )
        .unwrap();
        i.set_real(&[vr("bond_compressive_strength")], &[0.2e6])
            .unwrap();
        i.exit_initialization_mode().unwrap();
        i.take_log_records();
        // 0 -> 60 um in 0.01 ms: the onset is inside, and its explicit rest would run at
        // (60 - 18.3) um / (0.7 x 0.01 ms) = 6 m/s, above max_platen_speed (0.5 m/s):
        // refused, nothing changed.
        let before = outputs(&mut i);
        i.set_real(&[vr("platen_displacement")], &[60e-6]).unwrap();
        let e = i.do_step(0.0, 1e-5).unwrap_err();
        assert!(
            e.message
                .contains("bond reaches its strength within this quasi_static step")
                && e.message.contains("max_platen_speed"),
            "{}",
            e.message
        );
        assert_eq!(i.state(), State::StepComplete);
        assert_eq!(i.time_s(), 0.0);
        assert_eq!(outputs(&mut i), before);
        assert_eq!(i.active_solver(), Solver::QuasiStatic);
        // A ramp of 10 um steps at 0.2 mm/s: the step from 10 to 20 um finds the onset, logs
        // the switch once (fmi2OK, warning category) and ends explicit.
        i.take_log_records();
        let h = 0.05;
        let mut switched_at = None;
        for k in 1..=6 {
            i.set_real(&[vr("platen_displacement")], &[k as f64 * 10e-6])
                .unwrap();
            i.do_step(i.time_s(), h).unwrap();
            let switches: Vec<_> = i
                .take_log_records()
                .into_iter()
                .filter(|r| r.message.starts_with(SOLVER_SWITCH_PREFIX))
                .collect();
            if let Some(r) = switches.first() {
                assert!(switched_at.is_none(), "a second switch: {}", r.message);
                assert_eq!(switches.len(), 1);
                assert_eq!(
                    (r.status, r.category),
                    (Status::Ok, LogCategory::StatusWarning)
                );
                switched_at = Some(k);
            }
            if switched_at.is_none() {
                assert_eq!(i.active_solver(), Solver::QuasiStatic, "step {k}");
            } else {
                assert_eq!(i.active_solver(), Solver::Explicit, "step {k}");
            }
        }
        assert_eq!(switched_at, Some(2), "the bond fails between 10 and 20 um");
        let mut broken = [0];
        i.get_integer(&[vr("broken_bonds")], &mut broken).unwrap();
        assert_eq!(broken[0], 1);
        // Reset: back to the parameter's start value (explicit) ...
        i.reset().unwrap();
        assert_eq!(i.active_solver(), Solver::Explicit);
    }

    #[test]
    fn the_active_solver_is_fmu_state_and_reset_returns_to_the_parameter() {
        let mut i = quasi_static_doublet();
        ramp(&mut i, 5, 1e-3, 2e-3);
        let s = i.get_fmu_state(None).unwrap();
        let at_snapshot = outputs(&mut i);
        // Snapshot -> serialized -> another instance (configured explicit): quasi_static.
        let n = i.serialized_fmu_state_size(s).unwrap();
        let mut buf = vec![0u8; n];
        i.serialize_fmu_state(s, &mut buf).unwrap();
        let mut j = initialized("doublet");
        assert_eq!(j.active_solver(), Solver::Explicit);
        let s2 = j.deserialize_fmu_state(&buf).unwrap();
        j.set_fmu_state(s2).unwrap();
        assert_eq!(j.active_solver(), Solver::QuasiStatic);
        assert_eq!(outputs(&mut j), at_snapshot);
        // A state of an explicit instance restored here makes this one explicit.
        let explicit = j.get_fmu_state(None).unwrap();
        ramp(&mut j, 1, 1e-3, 2e-3);
        let mut k = initialized("doublet");
        let ks = k.get_fmu_state(None).unwrap();
        let n = k.serialized_fmu_state_size(ks).unwrap();
        let mut kbuf = vec![0u8; n];
        k.serialize_fmu_state(ks, &mut kbuf).unwrap();
        let ks_in_j = j.deserialize_fmu_state(&kbuf).unwrap();
        j.set_fmu_state(ks_in_j).unwrap();
        assert_eq!(j.active_solver(), Solver::Explicit);
        j.set_fmu_state(explicit).unwrap();
        assert_eq!(j.active_solver(), Solver::QuasiStatic);
        // Reset: the parameter is back at its start value, and so is the mode once the
        // instance is initialized again.
        i.reset().unwrap();
        assert_eq!(i.active_solver(), Solver::Explicit);
        i.enter_initialization_mode().unwrap();
        assert_eq!(i.get_string(&[vr("solver")]).unwrap(), ["explicit"]);
        i.set_string(
            &[vr("structure"), vr("solver")],
            &["doublet".to_string(), "quasi_static".to_string()],
        )
        .unwrap();
        i.exit_initialization_mode().unwrap();
        assert_eq!(i.active_solver(), Solver::QuasiStatic);
        ramp(&mut i, 5, 1e-3, 2e-3);
        assert_eq!(
            outputs(&mut i),
            at_snapshot,
            "reset, run again: the same outputs"
        );
    }

    #[test]
    fn reset_gives_identical_runs() {
        let mut i = initialized("doublet");
        ramp(&mut i, 20, 1e-3, 2e-3);
        let first = outputs(&mut i);
        i.reset().unwrap();
        assert_eq!(i.state(), State::Instantiated);
        assert_eq!(i.time_s(), 0.0);
        i.enter_initialization_mode().unwrap();
        let mut v = [0.0];
        i.get_real(&[vr("platen_displacement")], &mut v).unwrap();
        assert_eq!(v[0], 0.0);
        assert_eq!(
            i.get_string(&[vr("structure")]).unwrap(),
            ["cubic_tetrahedral"]
        );
        i.set_string(&[vr("structure")], &["doublet".to_string()])
            .unwrap();
        i.exit_initialization_mode().unwrap();
        ramp(&mut i, 20, 1e-3, 2e-3);
        assert_eq!(outputs(&mut i), first);
        assert!(
            first[0] > 0.0,
            "compressed doublet carries a force: {first:?}"
        );
    }

    #[test]
    fn fmu_state_get_set_serialize() {
        let mut i = initialized("doublet");
        ramp(&mut i, 10, 1e-3, 2e-3);
        let s = i.get_fmu_state(None).unwrap();
        let at_snapshot = outputs(&mut i);
        ramp(&mut i, 10, 1e-3, 2e-3);
        let later = outputs(&mut i);
        i.set_fmu_state(s).unwrap();
        assert!((i.time_s() - 10e-3).abs() < 1e-15);
        assert_eq!(outputs(&mut i), at_snapshot);
        ramp(&mut i, 10, 1e-3, 2e-3);
        assert_eq!(
            outputs(&mut i),
            later,
            "replay from a snapshot is identical"
        );

        // Serialize, restore into another instance.
        let n = i.serialized_fmu_state_size(s).unwrap();
        let mut buf = vec![0u8; n];
        assert!(i.serialize_fmu_state(s, &mut buf[..n - 1]).is_err());
        i.serialize_fmu_state(s, &mut buf).unwrap();
        let mut j = Instance::new("other", None, false);
        let s2 = j.deserialize_fmu_state(&buf).unwrap();
        // The state carries its parameters: restored into an instance configured with
        // another structure (the default, cubic_tetrahedral), it brings its own along.
        j.set_fmu_state(s2).unwrap();
        assert_eq!(j.state(), State::StepComplete);
        assert_eq!(j.get_string(&[vr("structure")]).unwrap(), ["doublet"]);
        assert_eq!(outputs(&mut j), at_snapshot);
        ramp(&mut j, 10, 1e-3, 2e-3);
        assert_eq!(outputs(&mut j), later);

        // Garbage, truncated, corrupted and foreign buffers are refused.
        assert!(j.deserialize_fmu_state(b"garbage").is_err());
        assert!(j.deserialize_fmu_state(&[]).is_err());
        assert!(j.deserialize_fmu_state(&buf[..buf.len() / 2]).is_err());
        let mut corrupt = buf.clone();
        let last = corrupt.len() - 1;
        corrupt[last] ^= 0x55;
        assert!(j.deserialize_fmu_state(&corrupt).is_err());
        let mut foreign = buf.clone();
        foreign[15] ^= 0x01; // inside the GUID
        let e = j.deserialize_fmu_state(&foreign).unwrap_err();
        assert!(e.message.contains("GUID"), "{}", e.message);
        // A larger buffer: serialized with zero padding, which deserializes; a non-zero
        // byte after the state is refused.
        let mut longer = vec![0xffu8; n + 16];
        i.serialize_fmu_state(s, &mut longer).unwrap();
        assert_eq!(&longer[..n], &buf[..], "the state comes first");
        assert!(longer[n..].iter().all(|&b| b == 0), "the rest is zeroed");
        let s3 = j.deserialize_fmu_state(&longer).unwrap();
        j.free_fmu_state(s3).unwrap();
        longer[n + 3] = 1;
        assert!(j.deserialize_fmu_state(&longer).is_err());

        // Overwrite an existing snapshot, free, stale handles.
        assert_eq!(i.get_fmu_state(Some(s)).unwrap(), s);
        i.free_fmu_state(s).unwrap();
        assert!(i.free_fmu_state(s).is_err());
        assert!(i.set_fmu_state(s).is_err());
        assert!(i.set_fmu_state(12345).is_err());
        assert_eq!(i.fmu_state_count(), 0);
    }

    #[test]
    fn snapshot_recovers_from_error_state() {
        let mut i = initialized("doublet");
        let s = i.get_fmu_state(None).unwrap();
        i.record_panic(FmiFunction::DoStep, "boom");
        assert_eq!(i.state(), State::Error);
        assert!(i.do_step(0.0, 1e-3).is_err());
        i.set_fmu_state(s).unwrap();
        assert_eq!(i.state(), State::StepComplete);
        i.do_step(0.0, 1e-3).unwrap();
        i.record_panic(FmiFunction::Reset, "boom");
        assert_eq!(i.state(), State::Fatal);
        assert!(i.reset().is_err());
    }

    #[test]
    fn debug_logging_categories() {
        let mut i = Instance::new("t", None, false);
        i.enter_initialization_mode().unwrap();
        i.set_string(&[vr("structure")], &["doublet".to_string()])
            .unwrap();
        i.exit_initialization_mode().unwrap();
        assert!(i.take_log_records().is_empty(), "logEvents off by default");
        i.set_debug_logging(true, &["logEvents"]).unwrap();
        i.reset().unwrap();
        let logs = i.take_log_records();
        assert_eq!(logs.len(), 1);
        assert_eq!(logs[0].category, LogCategory::Events);
        assert!(i.set_debug_logging(true, &["bogus"]).is_err());
        assert_eq!(i.take_log_records().len(), 1, "the refusal is logged");
        i.set_debug_logging(false, &[]).unwrap();
        assert!(i.do_step(0.0, 1.0).is_err());
        assert!(i.take_log_records().is_empty(), "all categories off");
    }
}
