//! # agglomerate_fmu
//!
//! A Discrete Element Method (DEM) solver for agglomerates of rigid spherical primary
//! particles joined by elastic Timoshenko beam bonds (TBBM), touching through Hertz-Mindlin
//! contacts, crushed between two flat platens; delivered as an FMI 2.0 Co-Simulation FMU.
//!
//! All quantities are SI (m, N, Pa, kg, s, rad); each field names its unit.
//!
//! Modules:
//! - [`model`]: physics only (parameters, particles, bonds, contacts, platens, [`model::World`]).
//! - [`structure`]: agglomerate generators and the CSV structure file loader.
//! - [`calibration`]: bond modulus from a doublet stiffness (SPEC.md section 5).
//! - [`export`]: VTK XML time series (ParaView) and per-bond CSV tables.
//! - [`fmi`]: the FMI 2.0 boundary, the only place with `unsafe`.
//!
//! The crate is what the FMU's shared library needs, and nothing else: the harness (an FMI
//! importer) and the reproduction study with its figures are the workspace's second crate,
//! `agglomerate_tools` (`tools/`), with their own dependencies.

pub mod calibration;
pub mod export;
pub mod fmi;
pub mod model;
pub mod structure;
