//! # agglomerate_tools
//!
//! What only the tools around the FMU need, apart from the FMU's own crate
//! (`agglomerate_fmu`, whose library is the shared library in the .fmu):
//! - [`study`]: the reproduction study of the published 3D-printed agglomerate work
//!   (compression runs, loading-rate sensitivity, bond-strain ranges, calibration, breakage),
//!   run on the library's `World` directly;
//! - [`plot`]: its SVG figures.
//!
//! The binary `harness` (`tools/src/bin/harness.rs`) is an FMI 2.0 master: it imports the .fmu with
//! the `fmi` crate, drives a compression through it, and runs the study (`harness study`).

pub mod plot;
pub mod study;
