//! The physics of the model: particles, TBBM bonds, Hertz-Mindlin contacts, platens, time
//! integration, and the [`World`] that owns the state. No FFI, no file I/O.

pub mod bond;
pub mod contact;
mod error;
pub mod neighbor;
pub mod params;
pub mod particles;
pub mod platen;
pub mod quasi_static;
pub mod world;

pub use error::ModelError;
pub use params::{ParamError, Params};
pub use particles::Constraint;
pub use platen::PlatenPath;
pub use quasi_static::{QuasiStaticLinearization, QuasiStaticOutcome, QuasiStaticReport};
pub use world::{
    BondReport, ContactPartner, ContactReport, Observables, ParticleReport, World,
    HERTZ_OVERLAP_WARNING_FRACTION,
};
