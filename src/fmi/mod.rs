//! The FMI 2.0 Co-Simulation boundary (the only `unsafe` code).
//!
//! - [`variables`]: the variable table (names, value references, units, bindings).
//! - [`model_description`]: `modelDescription.xml` and the GUID, rendered from the table.
//! - [`documentation`]: the FMU's `documentation/index.html`, rendered from the table.
//! - [`instance`]: one instance without FFI: lifecycle, stepping, status queries.
//! - [`state_machine`]: the states, the 34 functions and where each is allowed, call errors.
//! - [`values`]: `fmi2Get*` / `fmi2Set*` and input derivatives through the table.
//! - [`snapshot`]: the FMU state store and the serialized form of a state.
//! - [`export_io`]: VTK series and per-bond tables written during a run.
//! - [`paths`]: the rule for relative path parameters (working directory, then resources).
//! - [`pool`]: the thread pool of an instance, joined when it is freed.
//! - [`logging`]: log categories, the per-instance category filter, `%` escaping.
//! - [`c_types`]: the FMI 2.0 C types, by hand from the standard's headers.
//! - [`uri`]: decoding of `fmuResourceLocation`.
//! - [`resources`]: the contents of the FMU's `resources/` folder.
//! - `exports`: the 34 `extern "C"` `fmi2*` functions; they convert C arguments, call
//!   [`instance::Instance`] inside `catch_unwind`, and pass queued messages to the host's
//!   logger. Nothing else in the crate is `unsafe`.

pub mod c_types;
pub mod documentation;
pub mod export_io;
pub mod exports;
pub mod instance;
pub mod logging;
pub mod model_description;
pub mod paths;
pub mod pool;
pub mod resources;
pub mod snapshot;
pub mod state_machine;
pub mod uri;
pub mod values;
pub mod variables;

pub use documentation::documentation_html;
pub use instance::Instance;
pub use model_description::{guid, model_description_xml};
pub use state_machine::{FmiFunction, State};
