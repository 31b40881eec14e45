//! One FMU instance without any FFI: the FMI 2.0 Co-Simulation state machine, parameter and
//! input storage, the [`World`] it drives, FMU state snapshots and their serialized form.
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
//! returns `fmi2Discard` (also changing nothing) for a platen command faster than
//! `max_platen_speed`, which a retry with a smaller change or a longer step can satisfy. A
//! failure after the model was modified (an unstable integration, an export file that cannot
//! be written after the step was computed, a panic) moves the instance to [`State::Error`],
//! from which `fmi2Reset` or `fmi2SetFMUstate` recover. A panic inside the recovery functions
//! themselves moves it to [`State::Fatal`].
//!
//! Exports (`vtk_output_dir`, `bond_csv_displacements`): the files are written at the end of
//! `fmi2ExitInitializationMode` (VTK frame 0) and of `fmi2DoStep`; what has been written (the
//! VTK frame list, the bond tables done) is part of the FMU state, so a restored state
//! continues the series from where it was saved. The optional per-instance thread pool
//! (`threads`) is not state: it is rebuilt when needed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::export::{bonds_csv, VtkSeries};
use crate::model::{ModelError, Observables, Params, PlatenPath, World};
use crate::structure::StructureKind;

use super::logging::{LogCategory, LogFilter, LogRecord, Status};
use super::variables::{
    self, format_real as real, Binding, Causality, VarType, Variable, DEFAULT_STRUCTURE,
    PLATEN_DISPLACEMENT_START_M,
};

/// The states of the FMI 2.0 Co-Simulation state machine that this FMU can be in (it never
/// runs steps asynchronously, so stepInProgress / stepCanceled do not occur. A step refused
/// with `fmi2Discard` (a platen command above `max_platen_speed`) changes nothing and leaves
/// the instance in StepComplete, so that the master can retry with another input).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum State {
    /// After `fmi2Instantiate` or `fmi2Reset`.
    Instantiated,
    /// Between `fmi2EnterInitializationMode` and `fmi2ExitInitializationMode`.
    InitializationMode,
    /// Initialized, ready for `fmi2DoStep` (FMI "slaveInitialized / stepComplete").
    StepComplete,
    /// After `fmi2Terminate`.
    Terminated,
    /// A computation failed; `fmi2Reset`, `fmi2SetFMUstate` or `fmi2FreeInstance` next.
    Error,
    /// An internal error inside a recovery function; only `fmi2FreeInstance` is allowed.
    Fatal,
}

/// The 34 functions of the FMI 2.0 Co-Simulation interface.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[allow(missing_docs)]
pub enum FmiFunction {
    GetTypesPlatform,
    GetVersion,
    SetDebugLogging,
    Instantiate,
    FreeInstance,
    SetupExperiment,
    EnterInitializationMode,
    ExitInitializationMode,
    Terminate,
    Reset,
    GetReal,
    GetInteger,
    GetBoolean,
    GetString,
    SetReal,
    SetInteger,
    SetBoolean,
    SetString,
    GetFMUstate,
    SetFMUstate,
    FreeFMUstate,
    SerializedFMUstateSize,
    SerializeFMUstate,
    DeSerializeFMUstate,
    GetDirectionalDerivative,
    SetRealInputDerivatives,
    GetRealOutputDerivatives,
    DoStep,
    CancelStep,
    GetStatus,
    GetRealStatus,
    GetIntegerStatus,
    GetBooleanStatus,
    GetStringStatus,
}

impl FmiFunction {
    /// Every function, for tests and exhaustive checks.
    pub const ALL: [FmiFunction; 34] = [
        FmiFunction::GetTypesPlatform,
        FmiFunction::GetVersion,
        FmiFunction::SetDebugLogging,
        FmiFunction::Instantiate,
        FmiFunction::FreeInstance,
        FmiFunction::SetupExperiment,
        FmiFunction::EnterInitializationMode,
        FmiFunction::ExitInitializationMode,
        FmiFunction::Terminate,
        FmiFunction::Reset,
        FmiFunction::GetReal,
        FmiFunction::GetInteger,
        FmiFunction::GetBoolean,
        FmiFunction::GetString,
        FmiFunction::SetReal,
        FmiFunction::SetInteger,
        FmiFunction::SetBoolean,
        FmiFunction::SetString,
        FmiFunction::GetFMUstate,
        FmiFunction::SetFMUstate,
        FmiFunction::FreeFMUstate,
        FmiFunction::SerializedFMUstateSize,
        FmiFunction::SerializeFMUstate,
        FmiFunction::DeSerializeFMUstate,
        FmiFunction::GetDirectionalDerivative,
        FmiFunction::SetRealInputDerivatives,
        FmiFunction::GetRealOutputDerivatives,
        FmiFunction::DoStep,
        FmiFunction::CancelStep,
        FmiFunction::GetStatus,
        FmiFunction::GetRealStatus,
        FmiFunction::GetIntegerStatus,
        FmiFunction::GetBooleanStatus,
        FmiFunction::GetStringStatus,
    ];

    /// The C name, e.g. `fmi2DoStep`.
    pub fn name(self) -> &'static str {
        use FmiFunction::*;
        match self {
            GetTypesPlatform => "fmi2GetTypesPlatform",
            GetVersion => "fmi2GetVersion",
            SetDebugLogging => "fmi2SetDebugLogging",
            Instantiate => "fmi2Instantiate",
            FreeInstance => "fmi2FreeInstance",
            SetupExperiment => "fmi2SetupExperiment",
            EnterInitializationMode => "fmi2EnterInitializationMode",
            ExitInitializationMode => "fmi2ExitInitializationMode",
            Terminate => "fmi2Terminate",
            Reset => "fmi2Reset",
            GetReal => "fmi2GetReal",
            GetInteger => "fmi2GetInteger",
            GetBoolean => "fmi2GetBoolean",
            GetString => "fmi2GetString",
            SetReal => "fmi2SetReal",
            SetInteger => "fmi2SetInteger",
            SetBoolean => "fmi2SetBoolean",
            SetString => "fmi2SetString",
            GetFMUstate => "fmi2GetFMUstate",
            SetFMUstate => "fmi2SetFMUstate",
            FreeFMUstate => "fmi2FreeFMUstate",
            SerializedFMUstateSize => "fmi2SerializedFMUstateSize",
            SerializeFMUstate => "fmi2SerializeFMUstate",
            DeSerializeFMUstate => "fmi2DeSerializeFMUstate",
            GetDirectionalDerivative => "fmi2GetDirectionalDerivative",
            SetRealInputDerivatives => "fmi2SetRealInputDerivatives",
            GetRealOutputDerivatives => "fmi2GetRealOutputDerivatives",
            DoStep => "fmi2DoStep",
            CancelStep => "fmi2CancelStep",
            GetStatus => "fmi2GetStatus",
            GetRealStatus => "fmi2GetRealStatus",
            GetIntegerStatus => "fmi2GetIntegerStatus",
            GetBooleanStatus => "fmi2GetBooleanStatus",
            GetStringStatus => "fmi2GetStringStatus",
        }
    }

    /// Whether the function may be called in `state` (FMI 2.0.4, section 4.2.4, table of the
    /// Co-Simulation state machine, restricted to the states above). `fmi2FreeInstance` is
    /// accepted in every state so that an instance can always be disposed of.
    pub fn is_allowed_in(self, state: State) -> bool {
        use FmiFunction::*;
        use State::*;
        match self {
            GetTypesPlatform | GetVersion | FreeInstance => true,
            // Instantiate creates the instance: never called on one.
            Instantiate => false,
            SetDebugLogging
            | Reset
            | GetFMUstate
            | SetFMUstate
            | FreeFMUstate
            | SerializedFMUstateSize
            | SerializeFMUstate
            | DeSerializeFMUstate => state != Fatal,
            SetupExperiment | EnterInitializationMode => state == Instantiated,
            ExitInitializationMode => state == InitializationMode,
            Terminate | DoStep => state == StepComplete,
            GetReal | GetInteger | GetBoolean | GetString | GetDirectionalDerivative => {
                matches!(
                    state,
                    InitializationMode | StepComplete | Terminated | Error
                )
            }
            SetReal | SetInteger | SetBoolean | SetString | SetRealInputDerivatives => {
                matches!(state, Instantiated | InitializationMode | StepComplete)
            }
            GetRealOutputDerivatives => matches!(state, StepComplete | Terminated | Error),
            // Only in stepInProgress, which this FMU never enters.
            CancelStep => false,
            GetStatus | GetRealStatus | GetIntegerStatus | GetBooleanStatus | GetStringStatus => {
                matches!(state, StepComplete | Terminated)
            }
        }
    }
}

/// Why a call did not succeed: the status to return and the message to log.
#[derive(Debug, Clone, PartialEq)]
pub struct FmiError {
    /// `Discard`, `Error` or `Fatal`.
    pub status: Status,
    /// The reason, naming the offending variable / value.
    pub message: String,
    /// Whether the model was left modified (the instance goes to [`State::Error`]).
    pub poisoned: bool,
    /// Whether the message has been queued for the logger already (by [`Instance`]); the
    /// exports log the errors of their own argument checks, which have not.
    pub logged: bool,
}

impl FmiError {
    /// A refused call: nothing changed.
    pub fn refused(message: impl Into<String>) -> Self {
        FmiError {
            status: Status::Error,
            message: message.into(),
            poisoned: false,
            logged: false,
        }
    }

    /// A failure that left the model in an unusable state.
    pub fn failed(message: impl Into<String>) -> Self {
        FmiError {
            status: Status::Error,
            message: message.into(),
            poisoned: true,
            logged: false,
        }
    }

    /// A status query that has no answer (`fmi2Discard`).
    pub fn discard(message: impl Into<String>) -> Self {
        FmiError {
            status: Status::Discard,
            message: message.into(),
            poisoned: false,
            logged: false,
        }
    }
}

/// Result of an FMI call.
pub type FmiResult<T> = Result<T, FmiError>;

/// `fmi2StatusKind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StatusKind {
    /// `fmi2DoStepStatus`.
    DoStepStatus,
    /// `fmi2PendingStatus`.
    PendingStatus,
    /// `fmi2LastSuccessfulTime`.
    LastSuccessfulTime,
    /// `fmi2Terminated`.
    Terminated,
}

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
    /// `threads` (0 = rayon's global pool).
    pub threads: u32,
}

/// One requested per-bond table (`bond_csv_displacements`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CsvTarget {
    /// The displacement as written by the user (names the file `bonds_u<text>.csv`).
    pub text: String,
    /// The displacement (m).
    pub displacement_m: f64,
    /// Whether the table has been written.
    pub written: bool,
}

/// What the exports have written so far; created by `fmi2ExitInitializationMode`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ExportProgress {
    /// The VTK time series (absolute folder and frames written), if `vtk_output_dir` is set.
    pub vtk: Option<VtkSeries>,
    /// Absolute folder of the bond tables (if any are requested).
    pub csv_dir: Option<PathBuf>,
    /// The requested bond tables.
    pub csv_targets: Vec<CsvTarget>,
}

/// Everything an FMU state snapshot holds: the state machine, parameters, inputs, time,
/// the world and the export progress. Pointer-free and serde-serializable.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModelState {
    state: State,
    params: Params,
    structure: String,
    settings: Settings,
    platen_displacement_m: f64,
    input_derivatives: Option<InputDerivatives>,
    time_s: f64,
    stop_time_s: Option<f64>,
    /// The world: provisional (built on demand from the current parameters) in
    /// initialization mode, the simulated one afterwards.
    world: Option<World>,
    export: ExportProgress,
}

impl ModelState {
    fn new() -> Self {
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
        }
    }
}

/// Largest number of DEM time steps one `fmi2DoStep` may take; a longer communication step
/// is refused (it would block the caller for hours, or forever for an absurd step size).
pub const MAX_DEM_STEPS_PER_DO_STEP: f64 = 1e8;

/// Largest accepted value of the `threads` parameter.
pub const MAX_THREADS: i32 = 1024;

/// The message of a VTK frame that could not be written (names the files and the folder).
fn vtk_frame_error(dir: &Path, k: usize, e: &std::io::Error) -> String {
    format!(
        "cannot write VTK frame {k} (agglomerate_{k:06}.vtp, platens_{k:06}.vtp, \
         agglomerate.pvd) into {}: {e}",
        dir.display()
    )
}

/// Parses `bond_csv_displacements`: comma-separated finite displacements >= 0 (m).
pub fn parse_displacements(text: &str) -> Result<Vec<CsvTarget>, String> {
    if text.trim().is_empty() {
        return Ok(Vec::new());
    }
    text.split(',')
        .map(str::trim)
        .map(|item| match item.parse::<f64>() {
            Ok(u) if u.is_finite() && u >= 0.0 => Ok(CsvTarget {
                text: item.to_string(),
                displacement_m: u,
                written: false,
            }),
            _ => Err(format!(
                "bond_csv_displacements = \"{text}\" is invalid: entry `{item}` is not a finite \
                 displacement >= 0 in m (expected e.g. \"2e-4,5e-4,1e-3\")"
            )),
        })
        .collect()
}

/// An FMU state created by `fmi2GetFMUstate` or `fmi2DeSerializeFMUstate`.
#[derive(Debug)]
struct Snapshot {
    model: ModelState,
    /// Cached serialized form (between `fmi2SerializedFMUstateSize` and `fmi2SerializeFMUstate`).
    serialized: Option<Vec<u8>>,
}

/// Magic bytes at the start of a serialized FMU state.
const STATE_MAGIC: &[u8; 8] = b"AGGLOFMU";
/// Version of the serialized FMU state layout (header and payload).
const STATE_FORMAT_VERSION: u32 = 2;

/// One FMU instance.
#[derive(Debug)]
pub struct Instance {
    name: String,
    resource_dir: Option<PathBuf>,
    model: ModelState,
    log_filter: LogFilter,
    pending_logs: Vec<LogRecord>,
    /// Live FMU states, keyed by the address of their heap allocation (the opaque
    /// `fmi2FMUstate` handle): handles are checked here, never dereferenced.
    fmu_states: BTreeMap<usize, Box<Snapshot>>,
    /// This instance's thread pool when `threads` > 0 (not state: rebuilt when needed).
    pool: Option<rayon::ThreadPool>,
}

fn check_finite(name: &str, value: f64, unit: &str) -> FmiResult<()> {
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

    /// Queues a message if its category is on. `All` is never used as a message category.
    pub fn log(&mut self, status: Status, message: impl Into<String>) {
        let category = LogCategory::for_status(status);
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

    /// Runs one FMI call: state check, body, error logging and the Error state transition.
    fn call<T>(
        &mut self,
        f: FmiFunction,
        body: impl FnOnce(&mut Self) -> FmiResult<T>,
    ) -> FmiResult<T> {
        let mut result = self.check_call(f).and_then(|()| body(self));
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
    fn build_world(&self) -> Result<World, String> {
        let kind = StructureKind::parse(&self.model.structure, self.resource_dir.as_deref())
            .map_err(|e| e.to_string())?;
        let structure = kind.build(&self.model.params).map_err(|e| e.to_string())?;
        World::new(&self.model.params, &structure).map_err(|e| e.to_string())
    }

    /// Logs, at warning level, the warnings the world raised since the last call.
    fn log_world_warnings(&mut self) {
        let warnings = match self.model.world.as_mut() {
            Some(world) => world.take_warnings(),
            None => return,
        };
        for w in warnings {
            self.log(Status::Warning, w);
        }
    }

    /// Builds the (provisional) world if there is none.
    fn ensure_world(&mut self) -> Result<&World, String> {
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
            s.model.state = State::StepComplete;
            Ok(())
        })
    }

    /// Resolves the export folders against the working directory, creates the VTK folder
    /// and writes frame 0.
    fn start_export(&self) -> Result<ExportProgress, String> {
        let settings = &self.model.settings;
        let world = self
            .model
            .world
            .as_ref()
            .ok_or("no world (internal error)")?;
        let cwd = || {
            std::env::current_dir()
                .map_err(|e| format!("cannot determine the current working directory: {e}"))
        };
        let vtk_dir = if settings.vtk_output_dir.is_empty() {
            None
        } else {
            let p = PathBuf::from(&settings.vtk_output_dir);
            Some(if p.is_relative() { cwd()?.join(p) } else { p })
        };
        let vtk = match &vtk_dir {
            None => None,
            Some(dir) => {
                let mut series = VtkSeries::create(dir).map_err(|e| {
                    format!(
                        "vtk_output_dir: cannot create the folder {}: {e}",
                        dir.display()
                    )
                })?;
                series
                    .write_frame(world)
                    .map_err(|e| vtk_frame_error(dir, 0, &e))?;
                Some(series)
            }
        };
        let csv_targets = parse_displacements(&settings.bond_csv_displacements)?;
        let csv_dir = match (csv_targets.is_empty(), vtk_dir) {
            (true, _) => None,
            (false, Some(dir)) => Some(dir),
            (false, None) => Some(cwd()?),
        };
        Ok(ExportProgress {
            vtk,
            csv_dir,
            csv_targets,
        })
    }

    /// After a step: a VTK frame if one is due, the bond tables of displacements reached.
    fn write_exports(&mut self) -> Result<(), String> {
        let model = &mut self.model;
        let world = model.world.as_ref().ok_or("no world (internal error)")?;
        let interval = model.settings.vtk_interval_s;
        if let Some(series) = &mut model.export.vtk {
            let due = match series.frames.last() {
                Some(&(t_last, _)) => {
                    interval == 0.0 || world.time_s() - t_last >= interval * (1.0 - 1e-9)
                }
                None => true,
            };
            if due {
                let k = series.frames.len();
                let dir = series.dir.clone();
                series
                    .write_frame(world)
                    .map_err(|e| vtk_frame_error(&dir, k, &e))?;
            }
        }
        let u = world.platen_displacement_m();
        let export = &mut model.export;
        for target in export.csv_targets.iter_mut().filter(|t| !t.written) {
            // A relative tolerance, so that a ramp computed as speed x time reaches the value.
            if u >= target.displacement_m * (1.0 - 1e-9) {
                let dir = export.csv_dir.as_deref().unwrap_or(Path::new("."));
                let path = dir.join(format!("bonds_u{}.csv", target.text));
                std::fs::write(&path, bonds_csv(world))
                    .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
                target.written = true;
            }
        }
        Ok(())
    }

    /// `fmi2Terminate`: writes the final VTK frame if the state has moved on since the last
    /// one, and logs the bond tables whose displacement was never reached.
    pub fn terminate(&mut self) -> FmiResult<()> {
        self.call(FmiFunction::Terminate, |s| {
            s.finish_exports()
                .map_err(|e| FmiError::failed(format!("the final export failed: {e}")))?;
            s.model.state = State::Terminated;
            Ok(())
        })
    }

    /// At the end of a run: the final VTK frame (a run whose end is not a multiple of
    /// `vtk_interval` keeps its last state) and a warning naming each requested
    /// `bond_csv_displacements` value the platen never reached.
    fn finish_exports(&mut self) -> Result<(), String> {
        let model = &mut self.model;
        let Some(world) = model.world.as_ref() else {
            return Ok(());
        };
        if let Some(series) = &mut model.export.vtk {
            if series
                .frames
                .last()
                .is_some_and(|&(t_last, _)| t_last < world.time_s())
            {
                let k = series.frames.len();
                let dir = series.dir.clone();
                series
                    .write_frame(world)
                    .map_err(|e| vtk_frame_error(&dir, k, &e))?;
            }
        }
        let u = world.platen_displacement_m();
        let unreached: Vec<String> = model
            .export
            .csv_targets
            .iter()
            .filter(|t| !t.written)
            .map(|t| t.text.clone())
            .collect();
        if !unreached.is_empty() {
            self.log(
                Status::Warning,
                format!(
                    "bond_csv_displacements: the platen never reached {} (applied_displacement \
                     ended at {u:e} m); no table was written for it",
                    unreached.join(", ")
                ),
            );
        }
        Ok(())
    }

    /// `fmi2Reset`: back to the state right after instantiation (default parameters, time 0,
    /// no world, no exports). Log settings and live FMU states are kept; files already
    /// written stay (a new run overwrites them).
    pub fn reset(&mut self) -> FmiResult<()> {
        self.call(FmiFunction::Reset, |s| {
            s.model = ModelState::new();
            s.log(Status::Ok, "reset to the state after instantiation");
            Ok(())
        })
    }

    fn lookup(&self, vr: u32, ty: VarType, f: FmiFunction) -> FmiResult<&'static Variable> {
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
    fn check_settable(&self, v: &Variable) -> FmiResult<()> {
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
    fn observables_for_outputs(&mut self, name: &str) -> FmiResult<Observables> {
        if self.model.state == State::InitializationMode {
            self.ensure_world().map_err(|e| {
                FmiError::refused(format!(
                    "cannot compute `{name}` in initialization mode: {e}"
                ))
            })?;
        }
        Ok(self
            .model
            .world
            .as_ref()
            .map(World::observables)
            .unwrap_or_default())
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
    fn parameters_changed(&mut self) {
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
                                     (0 = the process-wide rayon pool)"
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

    /// `fmi2DoStep`: integrates exactly from `current_communication_point_s` to
    /// `current_communication_point_s + step_s` with the platen on a linear ramp to the set
    /// `platen_displacement` (or on the Taylor path of the input derivatives).
    pub fn do_step(&mut self, current_communication_point_s: f64, step_s: f64) -> FmiResult<()> {
        self.call(FmiFunction::DoStep, |s| {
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
            let threads = s.model.settings.threads as usize;
            if threads > 0
                && s.pool.as_ref().map(rayon::ThreadPool::current_num_threads) != Some(threads)
            {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .map_err(|e| {
                        FmiError::refused(format!(
                            "threads = {threads}: cannot start the thread pool: {e}"
                        ))
                    })?;
                s.pool = Some(pool);
            }
            let world = s
                .model
                .world
                .as_mut()
                .ok_or_else(|| FmiError::failed("no world (internal error)"))?;
            let result = match &s.pool {
                Some(pool) if threads > 0 => pool.install(|| world.advance(h, &path)),
                _ => world.advance(h, &path),
            };
            match result {
                Ok(()) => {}
                // Refused before any integration step: nothing changed.
                Err(e @ ModelError::InvalidInput { .. }) => {
                    return Err(FmiError::refused(e.to_string()))
                }
                // A sudden jump of the input, refused before any integration step: nothing
                // changed, and a retry with a smaller change (or a longer step) can succeed.
                Err(e @ ModelError::PlatenTooFast { .. }) => {
                    return Err(FmiError::discard(e.to_string()))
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

    fn insert_state(&mut self, model: ModelState) -> usize {
        let snapshot = Box::new(Snapshot {
            model,
            serialized: None,
        });
        let handle = &*snapshot as *const Snapshot as usize;
        self.fmu_states.insert(handle, snapshot);
        handle
    }

    fn state_mut(&mut self, handle: usize) -> FmiResult<&mut Snapshot> {
        self.fmu_states
            .get_mut(&handle)
            .map(|b| &mut **b)
            .ok_or_else(|| {
                FmiError::refused(format!(
                    "{handle:#x} is not an FMU state of this instance (never created here, or \
                     already freed)"
                ))
            })
    }

    /// `fmi2GetFMUstate`: a snapshot of the whole model (state machine, parameters, inputs,
    /// time, world). With `existing`, that snapshot is overwritten and its handle returned.
    pub fn get_fmu_state(&mut self, existing: Option<usize>) -> FmiResult<usize> {
        self.call(FmiFunction::GetFMUstate, |s| {
            let model = s.model.clone();
            match existing {
                Some(handle) => {
                    let snap = s.state_mut(handle)?;
                    snap.model = model;
                    snap.serialized = None;
                    Ok(handle)
                }
                None => Ok(s.insert_state(model)),
            }
        })
    }

    /// `fmi2SetFMUstate`: restores a snapshot (also out of the Error state). A snapshot whose
    /// `structure` differs from the instance's current `structure` parameter is refused, so
    /// that a state file of another agglomerate cannot silently replace the configured one.
    pub fn set_fmu_state(&mut self, handle: usize) -> FmiResult<()> {
        self.call(FmiFunction::SetFMUstate, |s| {
            let snapshot = s.state_mut(handle)?.model.clone();
            if snapshot.structure != s.model.structure {
                return Err(FmiError::refused(format!(
                    "the FMU state {handle:#x} was saved with structure = \"{}\", this instance \
                     has structure = \"{}\": a state of another structure is refused (set the \
                     structure parameter to the state's before restoring it)",
                    snapshot.structure, s.model.structure
                )));
            }
            s.model = snapshot;
            s.log(
                Status::Ok,
                format!(
                    "FMU state restored: t = {} s, state {:?}",
                    s.model.time_s, s.model.state
                ),
            );
            Ok(())
        })
    }

    /// `fmi2FreeFMUstate`.
    pub fn free_fmu_state(&mut self, handle: usize) -> FmiResult<()> {
        self.call(FmiFunction::FreeFMUstate, |s| {
            s.fmu_states.remove(&handle).map(drop).ok_or_else(|| {
                FmiError::refused(format!(
                    "{handle:#x} is not an FMU state of this instance (never created here, or \
                     already freed)"
                ))
            })
        })
    }

    /// `fmi2SerializedFMUstateSize`.
    pub fn serialized_fmu_state_size(&mut self, handle: usize) -> FmiResult<usize> {
        self.call(FmiFunction::SerializedFMUstateSize, |s| {
            let snap = s.state_mut(handle)?;
            if snap.serialized.is_none() {
                snap.serialized = Some(encode_state(&snap.model)?);
            }
            Ok(snap.serialized.as_ref().map_or(0, Vec::len))
        })
    }

    /// `fmi2SerializeFMUstate`: writes the serialized state into `out`, whose length must be
    /// the size reported by [`Self::serialized_fmu_state_size`].
    pub fn serialize_fmu_state(&mut self, handle: usize, out: &mut [u8]) -> FmiResult<()> {
        self.call(FmiFunction::SerializeFMUstate, |s| {
            let snap = s.state_mut(handle)?;
            if snap.serialized.is_none() {
                snap.serialized = Some(encode_state(&snap.model)?);
            }
            let bytes = snap.serialized.as_ref().expect("just encoded");
            if bytes.len() != out.len() {
                return Err(FmiError::refused(format!(
                    "buffer of {} bytes given, the serialized FMU state has {} bytes \
                     (fmi2SerializedFMUstateSize)",
                    out.len(),
                    bytes.len()
                )));
            }
            out.copy_from_slice(bytes);
            Ok(())
        })
    }

    /// `fmi2DeSerializeFMUstate`: a new FMU state from a buffer written by
    /// `fmi2SerializeFMUstate` (possibly in another process). Foreign, truncated or corrupt
    /// buffers are refused.
    pub fn deserialize_fmu_state(&mut self, bytes: &[u8]) -> FmiResult<usize> {
        self.call(FmiFunction::DeSerializeFMUstate, |s| {
            let model = decode_state(bytes).map_err(FmiError::refused)?;
            Ok(s.insert_state(model))
        })
    }
}

/// FNV-1a 64 of `bytes` (the payload checksum).
fn checksum(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// Header: magic, format version (u32 LE), GUID length (u16 LE) and bytes, crate version
/// length (u16 LE) and bytes, payload length (u64 LE), payload checksum (u64 LE); then the
/// postcard payload.
fn encode_state(model: &ModelState) -> FmiResult<Vec<u8>> {
    let payload = postcard::to_allocvec(model)
        .map_err(|e| FmiError::refused(format!("cannot serialize the FMU state: {e}")))?;
    let guid = variables::guid();
    let version = env!("CARGO_PKG_VERSION");
    let mut out = Vec::with_capacity(payload.len() + 96);
    out.extend_from_slice(STATE_MAGIC);
    out.extend_from_slice(&STATE_FORMAT_VERSION.to_le_bytes());
    for text in [guid.as_str(), version] {
        out.extend_from_slice(&(text.len() as u16).to_le_bytes());
        out.extend_from_slice(text.as_bytes());
    }
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&checksum(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

/// A byte reader that reports truncation.
struct Reader<'a> {
    bytes: &'a [u8],
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        if self.bytes.len() < n {
            return Err(format!("the serialized FMU state is truncated ({what})"));
        }
        let (head, tail) = self.bytes.split_at(n);
        self.bytes = tail;
        Ok(head)
    }

    fn u16(&mut self, what: &str) -> Result<u16, String> {
        let b = self.take(2, what)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes(b.try_into().expect("4 bytes")))
    }

    fn u64(&mut self, what: &str) -> Result<u64, String> {
        let b = self.take(8, what)?;
        Ok(u64::from_le_bytes(b.try_into().expect("8 bytes")))
    }

    fn text(&mut self, what: &str) -> Result<&'a str, String> {
        let n = self.u16(what)? as usize;
        std::str::from_utf8(self.take(n, what)?).map_err(|_| format!("{what} is not UTF-8"))
    }
}

fn decode_state(bytes: &[u8]) -> Result<ModelState, String> {
    let mut r = Reader { bytes };
    if r.take(STATE_MAGIC.len(), "magic")? != STATE_MAGIC {
        return Err("not a serialized FMU state of AgglomerateCompression (bad magic)".into());
    }
    let format = r.u32("format version")?;
    if format != STATE_FORMAT_VERSION {
        return Err(format!(
            "serialized FMU state format {format} is not supported (expected {STATE_FORMAT_VERSION})"
        ));
    }
    let guid = r.text("GUID")?;
    if guid != variables::guid() {
        return Err(format!(
            "the serialized FMU state belongs to another model interface (GUID {guid}, this FMU \
             has {})",
            variables::guid()
        ));
    }
    let version = r.text("crate version")?;
    if version != env!("CARGO_PKG_VERSION") {
        return Err(format!(
            "the serialized FMU state was written by agglomerate_fmu {version}, this is {}",
            env!("CARGO_PKG_VERSION")
        ));
    }
    let len = r.u64("payload length")?;
    let sum = r.u64("checksum")?;
    let len = usize::try_from(len).map_err(|_| "payload length too large".to_string())?;
    let payload = r.take(len, "payload")?;
    if !r.bytes.is_empty() {
        return Err(format!(
            "{} unexpected bytes after the serialized FMU state",
            r.bytes.len()
        ));
    }
    if checksum(payload) != sum {
        return Err("the serialized FMU state is corrupt (checksum mismatch)".into());
    }
    let (model, rest): (ModelState, &[u8]) = postcard::take_from_bytes(payload)
        .map_err(|e| format!("the serialized FMU state is corrupt: {e}"))?;
    if !rest.is_empty() {
        return Err("the serialized FMU state is corrupt (trailing payload bytes)".into());
    }
    if model.state == State::Fatal {
        return Err("the serialized FMU state is in the Fatal state".into());
    }
    Ok(model)
}

#[cfg(test)]
mod tests {
    use super::*;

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
        // A state of another structure is refused, and changes nothing.
        let e = j.set_fmu_state(s2).unwrap_err();
        assert!(
            e.message.contains("\"doublet\"") && e.message.contains("\"cubic_tetrahedral\""),
            "{}",
            e.message
        );
        assert_eq!(j.state(), State::Instantiated);
        j.set_string(&[vr("structure")], &["doublet".to_string()])
            .unwrap();
        j.set_fmu_state(s2).unwrap();
        assert_eq!(j.state(), State::StepComplete);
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
        let mut longer = buf.clone();
        longer.push(0);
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
