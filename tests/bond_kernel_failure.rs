//! Each SPEC.md section 2 failure criterion on its own, through the world's bond kernel (the
//! squared-form test `fails_l` of `src/model/bond_kernel.rs` and its per-block stress
//! constants), on the default doublet (one bond, L = 4.25 mm): the bond is loaded by a pure
//! compression, a pure twist, pure bending, antisymmetric bending (shear force) or a turn of
//! one end only, to 0.99 and 1.01 of the strength that criterion meets first; intact below,
//! broken above. And a twist of 2 rad (beyond the small-angle series of the rotation
//! vector) in a chain of two bonds, on every kernel path: the torsion moment stays
//! G J phi / L, the unloaded bond carries nothing. Written for the cargo-mutants survey (docs/testing.md): the older tests break
//! bonds in tension only, and the lib's unit test compares the kernel with the scalar law.
//!
//! Every expected value is a closed form typed here (E_b = 136 MPa, G_b = E_b / 2.8,
//! kappa = 0.9, r_b = 0.65 x 2 mm = 1.3 mm, A = pi r_b^2, I = pi r_b^4 / 4, J = 2 I,
//! Phi = 12 E I / (kappa G A L^2) = 3 x 2.8 r_b^2 / (kappa L^2) = 0.8733). The particle
//! states are chosen so that the co-rotated end rotations are exact (no chord change, no
//! small-angle approximation): the closed forms hold to round-off, far inside the 1 % margin
//! either side of the strength.

use agglomerate_fmu::model::{KernelPath, Observables, Params, World};
use agglomerate_fmu::structure::{doublet, Structure};
use nalgebra::{UnitQuaternion, Vector3};

const E: f64 = 136e6;
const G: f64 = 136e6 / 2.8;
const KAPPA: f64 = 0.9;
const R_B: f64 = 1.3e-3;
const L: f64 = 4.25e-3;

fn phi() -> f64 {
    3.0 * 2.8 * R_B * R_B / (KAPPA * L * L)
}

/// The default doublet with `p`'s strengths, no platens; `load` sets the particle state
/// (particle 0 at z = -L/2 is end i, particle 1 at z = +L/2 end j); one force evaluation.
fn loaded(p: &Params, load: impl Fn(&mut World)) -> Observables {
    let mut w = World::new(p, &doublet(2e-3, 0.25e-3)).unwrap();
    w.set_platens_enabled(false);
    assert_eq!(w.bonds().ends, vec![(0, 1)]);
    load(&mut w);
    w.evaluate_forces();
    w.observables()
}

fn turn(w: &mut World, particle: usize, axis: Vector3<f64>, angle_rad: f64) {
    let q = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle_rad);
    w.particles_mut().orientation[particle] = q;
}

/// Intact (with the reported stress `stress(o)` = 0.99 `strength_pa`, 1e-9 relative) at
/// `at(0.99)`, broken at `at(1.01)`.
fn breaks_at(
    p: &Params,
    strength_pa: f64,
    stress: impl Fn(&Observables) -> f64,
    at: impl Fn(f64) -> Box<dyn Fn(&mut World)>,
) {
    let below = loaded(p, at(0.99));
    assert_eq!((below.intact_bonds, below.broken_bonds), (1, 0));
    let s = stress(&below);
    assert!(
        (s - 0.99 * strength_pa).abs() < 1e-9 * strength_pa,
        "stress {s} Pa, expected {} Pa",
        0.99 * strength_pa
    );
    let above = loaded(p, at(1.01));
    assert_eq!((above.intact_bonds, above.broken_bonds), (0, 1));
}

/// Axial shortening delta: sigma_C = E delta / L. S_C lowered to 5 MPa so that
/// delta = 0.156 mm stays below the 0.25 mm gap (no particle contact).
#[test]
fn compression_breaks_at_the_compressive_strength() {
    let p = Params {
        bond_compressive_strength_pa: 5e6,
        ..Params::default()
    };
    breaks_at(
        &p,
        5e6,
        |o| o.max_compressive_bond_stress_pa,
        |f| {
            let delta = f * 5e6 * L / E;
            Box::new(move |w| w.particles_mut().position_m[1].z -= delta)
        },
    );
}

/// End j twisted by phi about the bond axis (either sense): M_x = G J phi / L,
/// tau = M_x r_b / (2 I) = G phi r_b / L. S_tau lowered to 1 MPa (phi = 0.067 rad).
#[test]
fn twist_breaks_at_the_shear_strength() {
    let p = Params {
        bond_shear_strength_pa: 1e6,
        ..Params::default()
    };
    for sense in [1.0, -1.0] {
        breaks_at(
            &p,
            1e6,
            |o| o.max_shear_bond_stress_pa,
            |f| {
                let angle = sense * f * 1e6 * L / (G * R_B);
                Box::new(move |w| turn(w, 1, Vector3::z(), angle))
            },
        );
    }
}

/// Ends i and j turned by -theta and +theta about an axis across the bond: constant
/// moment E I 2 theta / L, no shear force, sigma = r_b M / I = 2 E r_b theta / L on both
/// ends. With S_T = 10 MPa < S_C it breaks in tension; with S_C = 5 MPa < S_T in compression.
/// Both axes across the bond (both components of the bending moment).
#[test]
fn pure_bending_breaks_at_the_tensile_or_compressive_strength() {
    for (p, strength) in [
        (Params::default(), 10e6),
        (
            Params {
                bond_compressive_strength_pa: 5e6,
                ..Params::default()
            },
            5e6,
        ),
    ] {
        for axis in [Vector3::x(), Vector3::y()] {
            let stress = |o: &Observables| {
                if strength == 10e6 {
                    o.max_tensile_bond_stress_pa
                } else {
                    o.max_compressive_bond_stress_pa
                }
            };
            breaks_at(&p, strength, stress, |f| {
                let theta = f * strength * L / (2.0 * E * R_B);
                Box::new(move |w| {
                    turn(w, 0, axis, -theta);
                    turn(w, 1, axis, theta);
                })
            });
        }
    }
}

/// Both ends turned by theta about an axis across the bond (chord fixed): both end moments
/// 6 E I theta / ((1 + Phi) L), shear force F_s = 12 E I theta / ((1 + Phi) L^2),
/// tau = 4 F_s / (3 A) = 4 E r_b^2 theta / ((1 + Phi) L^2); the bending stress is
/// 1.5 L / r_b = 4.9 times tau, so with S_tau = 1 MPa it breaks in shear (at 4.9 MPa of
/// bending, below S_T = 10 MPa). Both axes (both components of the shear force).
#[test]
fn shear_force_breaks_at_the_shear_strength() {
    let p = Params {
        bond_shear_strength_pa: 1e6,
        ..Params::default()
    };
    for axis in [Vector3::x(), Vector3::y()] {
        breaks_at(
            &p,
            1e6,
            |o| o.max_shear_bond_stress_pa,
            |f| {
                let theta = f * 1e6 * (1.0 + phi()) * L * L / (4.0 * E * R_B * R_B);
                Box::new(move |w| {
                    turn(w, 0, axis, theta);
                    turn(w, 1, axis, theta);
                })
            },
        );
    }
}

/// One end turned by theta across the bond, the other not: the turned end carries
/// (4 + Phi) E I theta / ((1 + Phi) L), the other (2 - Phi) E I theta / ((1 + Phi) L), so
/// sigma_T = (4 + Phi) E r_b theta / ((1 + Phi) L) at the turned end, whichever end it is
/// (tau is 0.13 times that: the tensile criterion, S_T = 10 MPa, meets first).
#[test]
fn bending_at_either_end_breaks_at_the_larger_end_moment() {
    let p = Params::default();
    for end in [0, 1] {
        breaks_at(
            &p,
            10e6,
            |o| o.max_tensile_bond_stress_pa,
            |f| {
                let theta = f * 10e6 * (1.0 + phi()) * L / ((4.0 + phi()) * E * R_B);
                Box::new(move |w| turn(w, end, Vector3::x(), theta))
            },
        );
    }
}

/// A chain of three particles on the z axis, 4.25 mm apart (bonds (0, 1) and (1, 2), the same
/// bond as the doublet's), end 2 twisted by phi = +-2 rad about the axis: far beyond the
/// small-angle series of the rotation vector (its exact branch). The co-rotated end
/// rotations of bond (1, 2) are exactly -+phi/2, so its torsion moment is the linear
/// G J phi / L = 48.571e6 x 4.4863e-12 x 2 / 4.25e-3 = 0.10255 N m, restoring (-M on 2,
/// +M on 1, about z), no other moment; bond (0, 1), in the same block of lanes, carries
/// nothing (a result written to the wrong lane shows on particle 0). The reported
/// shear stress G phi r_b / L = 29.71 MPa (S_tau raised to 1 GPa: intact). On every kernel
/// path the CPU runs (lanes of 4 and 8), 1e-9 relative (round-off only).
#[test]
fn large_twist_keeps_the_linear_torsion_law() {
    let p = Params {
        bond_shear_strength_pa: 1e9,
        ..Params::default()
    };
    let chain = Structure {
        name: "chain".into(),
        centres_m: (0..3)
            .map(|k| Vector3::new(0.0, 0.0, k as f64 * L))
            .collect(),
        radii_m: vec![2e-3; 3],
        bonds: Some(vec![(0, 1), (1, 2)]),
        default_contact_radius_m: 0.5 * L,
    };
    let j_m4 = std::f64::consts::PI * R_B.powi(4) / 2.0;
    // Every x86-64 CPU runs the baseline (SSE2) path; the list ends with the detected one.
    let paths = KernelPath::supported();
    assert_eq!(paths.first(), Some(&KernelPath::Baseline));
    assert_eq!(paths.last(), Some(&KernelPath::detect()));
    for path in paths {
        for phi in [2.0, -2.0] {
            let mut w = World::new(&p, &chain).unwrap();
            w.set_platens_enabled(false);
            w.set_bond_kernel_path(Some(path));
            turn(&mut w, 2, Vector3::z(), phi);
            w.evaluate_forces();
            let m = G * j_m4 * phi / L;
            let t = &w.particles().torque_n_m;
            let tol = 1e-9 * m.abs();
            assert!((t[2].z + m).abs() < tol, "{path:?} phi {phi}: {}", t[2].z);
            assert!((t[1].z - m).abs() < tol, "{path:?} phi {phi}: {}", t[1].z);
            assert!(t[0].norm() < tol, "{path:?} phi {phi}: {}", t[0]);
            for v in [t[1], t[2]] {
                assert!(
                    v.x.abs() < tol && v.y.abs() < tol,
                    "{path:?} phi {phi}: {v}"
                );
            }
            let o = w.observables();
            assert_eq!(o.intact_bonds, 2);
            let tau = G * phi.abs() * R_B / L;
            assert!((o.max_shear_bond_stress_pa - tau).abs() < 1e-9 * tau);
        }
    }
}
