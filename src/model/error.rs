//! Typed errors of the model (parameters, structures, time step, inputs).

use crate::structure::StructureError;

use super::params::ParamError;

/// Every way building or advancing a [`crate::model::World`] can fail.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// A parameter is outside its allowed range.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The structure could not be built or loaded.
    #[error(transparent)]
    Structure(#[from] StructureError),
    /// A user time step above the critical time step.
    #[error(
        "time_step = {requested_s:e} s exceeds the critical time step {critical_s:e} s \
         (Rayleigh {rayleigh_s:e} s, bond {bond_s:e} s)"
    )]
    TimeStepTooLarge {
        /// The requested step (s).
        requested_s: f64,
        /// The critical step min(Rayleigh, bond) (s).
        critical_s: f64,
        /// The Rayleigh step (s).
        rayleigh_s: f64,
        /// The bond critical step 2 / omega_max (s).
        bond_s: f64,
    },
    /// An input of `advance` is not acceptable (non-finite, negative duration, ...).
    #[error("invalid input `{name}` = {value}: {reason}")]
    InvalidInput {
        /// The input's name.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// Why it is refused.
        reason: &'static str,
    },
    /// The commanded platen motion is faster than `max_platen_speed` (a sudden jump); nothing
    /// was integrated, a smaller change of the input (or a longer step) can succeed.
    #[error(
        "platen_displacement: moving from {from_m:e} m to {to_m:e} m in {duration_s:e} s needs \
         {speed_m_s:e} m/s, above max_platen_speed = {limit_m_s:e} m/s; refused"
    )]
    PlatenTooFast {
        /// Displacement at the start of the step (m).
        from_m: f64,
        /// Commanded displacement at the end of the step (m).
        to_m: f64,
        /// Step duration (s).
        duration_s: f64,
        /// The speed the command needs (m/s).
        speed_m_s: f64,
        /// The limit (m/s).
        limit_m_s: f64,
    },
    /// The quasi-static solver found no static equilibrium for the commanded platen
    /// position, even after the allowed halvings of the increment; the world is left in the
    /// last equilibrium it reached (at `reached_m`).
    #[error(
        "quasi_static: no static equilibrium found moving the platen from {from_m:e} m to \
         {displacement_m:e} m: stopped at {reached_m:e} m after {cuts} halvings of the increment \
         (residual {residual_n:e} N, tolerance {tolerance_n:e} N); use smaller communication \
         steps, or solver = explicit for this load path (the structure may be losing its \
         support, sliding freely, or a particle may have lost all its bonds and contacts)"
    )]
    QuasiStaticNotConverged {
        /// Platen displacement at the start of the call (m).
        from_m: f64,
        /// Commanded platen displacement (m).
        displacement_m: f64,
        /// Platen displacement of the last equilibrium reached (m).
        reached_m: f64,
        /// Halvings of the increment tried.
        cuts: u32,
        /// Residual norm of the last attempt (N).
        residual_n: f64,
        /// The convergence tolerance on the residual norm (N).
        tolerance_n: f64,
    },
    /// The simulation produced a non-finite state (an instability).
    #[error("the simulation became unstable at t = {time_s:e} s: {what} is not finite")]
    Unstable {
        /// Simulation time (s) at which it was detected.
        time_s: f64,
        /// Which quantity.
        what: &'static str,
    },
}
