//! SPEC.md check 6.2: one bond between a clamped particle and a free one, and a straight
//! chain of n bonds as a cantilever, under static end loads, solved to equilibrium by
//! dynamic relaxation (mass-proportional damping). Tolerance 0.5 %.

use agglomerate_fmu::model::{Constraint, Params, PlatenPath, World};
use agglomerate_fmu::structure::Structure;
use nalgebra::Vector3;

const L_B: f64 = 4.25e-3;

/// A straight chain of `n` bonds along x, particle 0 clamped, platens off.
fn chain(n: usize, damping_per_s: f64) -> (World, Params) {
    let params = Params {
        global_damping_per_s: damping_per_s,
        ..Params::default()
    };
    let structure = Structure {
        name: format!("chain_{n}"),
        centres_m: (0..=n)
            .map(|k| Vector3::new(k as f64 * L_B, 0.0, 0.0))
            .collect(),
        radii_m: vec![params.particle_radius_m; n + 1],
        bonds: Some((0..n).map(|k| (k, k + 1)).collect()),
        default_contact_radius_m: 0.5 * L_B,
    };
    let mut w = World::new(&params, &structure).unwrap();
    w.set_platens_enabled(false);
    w.set_constraint(0, Constraint::Fixed);
    (w, params)
}

/// The reference bond section, every value typed from SPEC.md sections 1 and 2 (not from
/// the code's helpers): E_b = 136 MPa, nu_b = 0.4 so G_b = E_b / (2 (1 + 0.4)) = E_b / 2.8,
/// r_b = 0.65 x 2 mm = 1.3 mm, kappa = 0.9; A = pi r_b^2, I = pi r_b^4 / 4, J = 2 I.
struct Section {
    e: f64,
    g: f64,
    a: f64,
    i: f64,
    j: f64,
    kappa: f64,
}

fn section() -> Section {
    let r_b: f64 = 1.3e-3;
    let i = std::f64::consts::PI * r_b.powi(4) / 4.0;
    Section {
        e: 136e6,
        g: 136e6 / 2.8,
        a: std::f64::consts::PI * r_b * r_b,
        i,
        j: 2.0 * i,
        kappa: 0.9,
    }
}

/// Relaxes to equilibrium under a tip force and torque; returns tip displacement and rotation.
fn relax(
    w: &mut World,
    force: Vector3<f64>,
    torque: Vector3<f64>,
    duration_s: f64,
) -> (Vector3<f64>, Vector3<f64>) {
    let tip = w.particles().len() - 1;
    w.particles_mut().external_force_n[tip] = force;
    w.particles_mut().external_torque_n_m[tip] = torque;
    w.evaluate_forces();
    let chunk = 1e-3;
    let mut t = 0.0;
    while t < duration_s {
        w.advance(
            chunk,
            &PlatenPath::LinearTo {
                displacement_m: 0.0,
            },
        )
        .unwrap();
        t += chunk;
    }
    let p = w.particles();
    let ke = p.kinetic_energy_j();
    assert!(ke < 1e-18, "not relaxed: kinetic energy {ke:e} J");
    (
        p.position_m[tip] - p.initial_position_m[tip],
        p.orientation[tip].scaled_axis(),
    )
}

fn rel(got: f64, expect: f64) -> f64 {
    (got - expect).abs() / expect.abs()
}

#[test]
fn single_bond_axial_and_torsion() {
    let (mut w, _) = chain(1, 3e4);
    let s = section();
    let force = 0.05;
    let (u, _) = relax(
        &mut w,
        Vector3::new(force, 0.0, 0.0),
        Vector3::zeros(),
        0.02,
    );
    // Axial: u = P L / (E A).
    let expect = force * L_B / (s.e * s.a);
    assert!(rel(u.x, expect) < 0.005, "axial {} vs {}", u.x, expect);

    let (mut w, _) = chain(1, 3e4);
    let torque = 1e-5;
    let (_, phi) = relax(
        &mut w,
        Vector3::zeros(),
        Vector3::new(torque, 0.0, 0.0),
        0.02,
    );
    // Torsion: phi = T L / (G J).
    let expect = torque * L_B / (s.g * s.j);
    assert!(
        rel(phi.x, expect) < 0.005,
        "torsion {} vs {}",
        phi.x,
        expect
    );
}

/// Transverse tip load: deflection P L^3/(3 E I) + P L/(kappa G A), rotation P L^2/(2 E I);
/// for one bond and for chains of 3 and 6 bonds (L = n L_b).
#[test]
fn cantilever_tip_load() {
    for (n, damping, duration) in [(1usize, 3e4, 0.02), (3, 6e3, 0.08), (6, 2e3, 0.25)] {
        let (mut w, _) = chain(n, damping);
        let l = n as f64 * L_B;
        let s = section();
        let (e, g, a, i, kappa) = (s.e, s.g, s.a, s.i, s.kappa);
        // Small enough that the response is linear: deflection about 1e-4 L.
        let load = 1e-4 * l / (l.powi(3) / (3.0 * e * i) + l / (kappa * g * a));
        let (u, theta) = relax(
            &mut w,
            Vector3::new(0.0, load, 0.0),
            Vector3::zeros(),
            duration,
        );
        let deflection = load * l.powi(3) / (3.0 * e * i) + load * l / (kappa * g * a);
        let rotation = load * l * l / (2.0 * e * i);
        println!(
            "n = {n}: deflection {:.6e} vs {:.6e}, rotation {:.6e} vs {:.6e}",
            u.y, deflection, theta.z, rotation
        );
        assert!(
            rel(u.y, deflection) < 0.005,
            "n = {n}: deflection {} vs {}",
            u.y,
            deflection
        );
        assert!(
            rel(theta.z, rotation) < 0.005,
            "n = {n}: rotation {} vs {}",
            theta.z,
            rotation
        );
        // Euler-Bernoulli alone would be off by the shear term: the check tells them apart.
        let euler = load * l.powi(3) / (3.0 * e * i);
        if n == 1 {
            assert!(rel(euler, deflection) > 0.05);
        }
    }
}
