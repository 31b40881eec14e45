//! The Hertz range warning of a particle-platen contact names the platen that the particle
//! overlaps and that overlap (SPEC.md section 3: Hertz theory holds for overlaps up to
//! 0.1 r; beyond, the world warns once per run). One sphere pressed 0.3 mm (0.15 r, r = 2 mm)
//! into one platen, out of reach of the other.

mod spheres;

use agglomerate_fmu::model::{Params, World};
use nalgebra::Vector3;
use spheres::{unbonded_world, R};

/// Sphere 0 on the bottom platen (z = r), sphere 1 far above, touching the top platen
/// (top platen at 21 r).
fn two_spheres() -> World {
    unbonded_world(
        &Params::default(),
        &[
            Vector3::new(0.0, 0.0, R),
            Vector3::new(-20.0 * R, 0.0, 20.0 * R),
        ],
    )
}

fn warning(w: &mut World) -> String {
    w.evaluate_forces();
    let warnings = w.take_warnings();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    warnings[0].clone()
}

/// 0.3 mm into the bottom platen: "particle 0 and the bottom platen overlaps by 3.0000e-4 m".
#[test]
fn deep_bottom_contact_names_the_bottom_platen() {
    let mut w = two_spheres();
    w.particles_mut().position_m[0].z = R - 0.3e-3;
    let text = warning(&mut w);
    assert!(
        text.contains("particle 0 and the bottom platen overlaps by 3.0000e-4 m"),
        "{text}"
    );
}

/// 0.3 mm into the top platen: "particle 1 and the top platen overlaps by 3.0000e-4 m".
#[test]
fn deep_top_contact_names_the_top_platen() {
    let mut w = two_spheres();
    w.particles_mut().position_m[1].z = 20.0 * R + 0.3e-3;
    let text = warning(&mut w);
    assert!(
        text.contains("particle 1 and the top platen overlaps by 3.0000e-4 m"),
        "{text}"
    );
}
