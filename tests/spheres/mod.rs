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

use agglomerate_fmu::model::{Params, PlatenPath, World};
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

/// Unbonded spheres at `centres`, all at rest but spheres `i` and `i + 1`, which the caller
/// places on the x axis of each other at a gap beyond the neighbour reach 2 r + skin (skin
/// 0.2 r = 0.4 mm), so that their pair enters the list only through a rebuild once one of
/// them has moved skin / 2; they approach head-on at 0.05 m/s each. Elastic (e = 1),
/// platens off, no gravity. Checks that after 5.5 ms each has its speed reversed (equal
/// masses, head on) to 1 % (at the automatic step, 2.3 us, about 30 steps per contact of
/// 74 us, velocity Verlet keeps the Hertz energy to a few 1e-4; seen: 6e-5), that they have
/// separated, and that every other sphere is still at rest. A list that is never rebuilt
/// lets them pass through each other with their velocities kept.
pub fn check_head_on_impact_found_by_a_rebuild(centres: &[Vector3<f64>], i: usize) {
    let params = Params {
        particle_restitution: 1.0,
        ..Params::default()
    };
    let mut w = unbonded_world(&params, centres);
    w.set_platens_enabled(false);
    let v = 0.05;
    w.particles_mut().velocity_m_s[i] = Vector3::new(v, 0.0, 0.0);
    w.particles_mut().velocity_m_s[i + 1] = Vector3::new(-v, 0.0, 0.0);
    w.evaluate_forces();
    // A gap below 0.5 mm closes at 2 v within 5 ms; the contact lasts about 74 us.
    let hold = PlatenPath::LinearTo {
        displacement_m: 0.0,
    };
    w.advance(5.5e-3, &hold).unwrap();
    let p = w.particles();
    let (a, b) = (p.velocity_m_s[i], p.velocity_m_s[i + 1]);
    assert!(
        (a.x + v).abs() < 0.01 * v && (b.x - v).abs() < 0.01 * v,
        "{a:?} {b:?}"
    );
    assert!(p.position_m[i].x < p.position_m[i + 1].x - 2.0 * R);
    for k in (0..centres.len()).filter(|&k| k != i && k != i + 1) {
        assert_eq!(p.velocity_m_s[k], Vector3::zeros(), "sphere {k}");
    }
}
