//! Shared by the integration tests of unbonded spheres (contacts, friction, motion, the
//! parallel force loops): the default material constants typed from SPEC.md section 1, the
//! closed forms those tests compare against, and the unbonded structures they build. Nothing
//! here calls the code under test except to build a `World`: every closed form is written
//! out from the constants below.
//!
//! Reference values (r = 2 mm, rho = 1200 kg/m^3, E_p = 1.1 GPa, nu_p = 0.3; platen
//! E = 182 GPa, G = 70 GPa, nu = 0.3):
//! - m = rho 4/3 pi r^3 = 4.0212e-5 kg, I = 2/5 m r^2 = 6.4340e-11 kg m^2
//! - particle-particle E* = E_p / (2 (1 - nu_p^2)) = 6.0440e8 Pa, R* = r / 2
//! - particle-platen 1/E* = (1 - 0.09)/1.1e9 + (1 - 0.09)/182e9, R* = r
//! - G_p = E_p / (2 (1 + nu_p)) = E_p / 2.6 = 4.2308e8 Pa,
//!   particle-platen 1/G* = (2 - 0.3)/G_p + (2 - 0.3)/70e9
#![allow(dead_code)]

use agglomerate_fmu::model::{Params, World};
use agglomerate_fmu::structure::Structure;
use nalgebra::Vector3;
use std::f64::consts::PI;

/// Particle radius (m).
pub const R: f64 = 2.0e-3;
/// Particle density (kg/m^3).
pub const RHO: f64 = 1200.0;
/// Particle Young's modulus (Pa) and Poisson ratio.
pub const E_P: f64 = 1.1e9;
pub const NU_P: f64 = 0.3;
/// Particle shear modulus (Pa): E_p / (2 (1 + nu_p)) with nu_p = 0.3 typed as 2.6.
pub const G_P: f64 = 1.1e9 / 2.6;
/// Platen Young's modulus, shear modulus (Pa) and Poisson ratio.
pub const E_PLATEN: f64 = 182e9;
pub const G_PLATEN: f64 = 70e9;
pub const NU_PLATEN: f64 = 0.3;

/// Mass (kg) of a sphere of radius R: rho 4/3 pi r^3.
pub fn mass() -> f64 {
    RHO * 4.0 / 3.0 * PI * R.powi(3)
}

/// Moment of inertia (kg m^2) of a solid sphere of radius R: 2/5 m r^2.
pub fn inertia() -> f64 {
    0.4 * mass() * R * R
}

/// Particle-particle effective modulus (Pa), two equal materials.
pub fn e_star_pp() -> f64 {
    E_P / (2.0 * (1.0 - NU_P * NU_P))
}

/// Particle-platen effective modulus (Pa).
pub fn e_star_platen() -> f64 {
    1.0 / ((1.0 - NU_P * NU_P) / E_P + (1.0 - NU_PLATEN * NU_PLATEN) / E_PLATEN)
}

/// Particle-platen effective shear modulus (Pa) (Mindlin).
pub fn g_star_platen() -> f64 {
    1.0 / ((2.0 - NU_P) / G_P + (2.0 - NU_PLATEN) / G_PLATEN)
}

/// Hertz normal force (N) at overlap `d` (m): 4/3 E* sqrt(R*) d^1.5.
pub fn hertz_force(d: f64, e_star: f64, r_star: f64) -> f64 {
    4.0 / 3.0 * e_star * r_star.sqrt() * d.powf(1.5)
}

/// Hertz overlap (m) carrying normal force `f_n` (N): the inverse of `hertz_force`.
pub fn hertz_overlap(f_n: f64, e_star: f64, r_star: f64) -> f64 {
    (3.0 * f_n / (4.0 * e_star * r_star.sqrt())).powf(2.0 / 3.0)
}

/// Relative difference |got - expect| / |expect|.
pub fn rel(got: f64, expect: f64) -> f64 {
    (got - expect).abs() / expect.abs()
}

/// Unbonded spheres at `centres` (m) with `radii` (m): an explicit empty bond list.
pub fn spheres(centres: &[Vector3<f64>], radii: &[f64]) -> Structure {
    assert_eq!(centres.len(), radii.len());
    Structure {
        name: "spheres".into(),
        centres_m: centres.to_vec(),
        radii_m: radii.to_vec(),
        bonds: Some(vec![]),
        default_contact_radius_m: 1e-3,
    }
}

/// A world of unbonded spheres of radius R at `centres` (m). Its one construction warning,
/// that the structure has no bonds, is checked and taken.
pub fn unbonded_world(params: &Params, centres: &[Vector3<f64>]) -> World {
    spheres_world(params, centres, &vec![R; centres.len()])
}

/// As [`unbonded_world`], with a radius (m) per sphere.
pub fn spheres_world(params: &Params, centres: &[Vector3<f64>], radii: &[f64]) -> World {
    let mut w = World::new(params, &spheres(centres, radii)).unwrap();
    let warnings = w.take_warnings();
    assert!(
        warnings.len() == 1 && warnings[0].contains("no bonds"),
        "{warnings:?}"
    );
    w
}
