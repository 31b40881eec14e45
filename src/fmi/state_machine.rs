//! The FMI 2.0 Co-Simulation state machine: the states an instance can be in, the 34
//! functions and in which states each is allowed, and the error type of a call.

use serde::{Deserialize, Serialize};

use super::logging::Status;

/// The states of the FMI 2.0 Co-Simulation state machine that this FMU can be in (it never
/// runs steps asynchronously, so stepInProgress / stepCanceled do not occur. A step refused
/// with `fmi2Error` before it started (a platen command above `max_platen_speed`, an invalid
/// step size) changes nothing and leaves the instance in StepComplete).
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
    /// Whether the message has been queued for the logger already (by [`super::Instance`]); the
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
