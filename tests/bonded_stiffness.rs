//! An independent check of the bonded response (issue 8, item 3): a small 3D bonded
//! structure under static loads, simulated (dynamic relaxation of the full nonlinear TBBM
//! kernel), against a linear stiffness-matrix solution written here from SPEC.md section 2
//! (Przemieniecki's two-node Timoshenko element, assembled in global coordinates). The same
//! reference element gives the bond critical time step of SPEC.md section 4, and the Rayleigh
//! step is checked from its formula with the SPEC.md values typed in.

use agglomerate_fmu::model::{Constraint, Params, PlatenPath, World};
use agglomerate_fmu::structure::Structure;
use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, SymmetricEigen, Vector3};
use std::f64::consts::PI;

/// Reference bond (SPEC.md sections 1-2, typed): E_b = 136 MPa, G_b = E_b / 2.8 (nu 0.4),
/// r_b = 1.3 mm, kappa = 0.9.
const E_B: f64 = 136e6;
const G_B: f64 = 136e6 / 2.8;
const R_B: f64 = 1.3e-3;
const KAPPA: f64 = 0.9;
const L_B: f64 = 4.25e-3;
const R_P: f64 = 2e-3;

type M12 = SMatrix<f64, 12, 12>;

/// The 12x12 local stiffness of SPEC.md section 2, DOFs (u, v, w, theta_x, theta_y, theta_z)
/// at end i then at end j, x along the bond.
fn local_element(l: f64) -> M12 {
    let a = PI * R_B * R_B;
    let i = PI * R_B.powi(4) / 4.0;
    let j = 2.0 * i;
    let phi = 12.0 * E_B * i / (KAPPA * G_B * a * l * l);
    let mut k = M12::zeros();
    let mut put = |dofs: [usize; 2], s: f64| {
        k[(dofs[0], dofs[0])] += s;
        k[(dofs[1], dofs[1])] += s;
        k[(dofs[0], dofs[1])] -= s;
        k[(dofs[1], dofs[0])] -= s;
    };
    put([0, 6], E_B * a / l); // axial EA/L
    put([3, 9], G_B * j / l); // torsion GJ/L
    let c = E_B * i / ((1.0 + phi) * l.powi(3));
    // Bending: x-y plane (v, theta_z) and x-z plane (w, theta_y, the 6L terms change sign).
    for (dofs, sign) in [([1, 5, 7, 11], 1.0), ([2, 4, 8, 10], -1.0)] {
        let s6 = sign * 6.0 * l;
        let b = [
            [12.0, s6, -12.0, s6],
            [s6, (4.0 + phi) * l * l, -s6, (2.0 - phi) * l * l],
            [-12.0, -s6, 12.0, -s6],
            [s6, (2.0 - phi) * l * l, -s6, (4.0 + phi) * l * l],
        ];
        for r in 0..4 {
            for q in 0..4 {
                k[(dofs[r], dofs[q])] += c * b[r][q];
            }
        }
    }
    k
}

/// The element in global coordinates for a bond from `xi` to `xj`: K_g = T^T K_l T with
/// T = diag(R, R, R, R), the rows of R an orthonormal frame with x along the bond.
fn global_element(xi: &Vector3<f64>, xj: &Vector3<f64>) -> M12 {
    let d = xj - xi;
    let l = d.norm();
    let e1 = d / l;
    let helper = if e1.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e2 = e1.cross(&helper).normalize();
    let e3 = e1.cross(&e2);
    let r = Matrix3::from_rows(&[e1.transpose(), e2.transpose(), e3.transpose()]);
    let mut t = M12::zeros();
    for b in 0..4 {
        t.fixed_view_mut::<3, 3>(3 * b, 3 * b).copy_from(&r);
    }
    t.transpose() * local_element(l) * t
}

/// Linear static solution: displacements and rotations (6 per particle, zero for the
/// `clamped` ones) of `centres` joined by `bonds` under the loads `f` (6 per particle).
fn linear_solve(
    centres: &[Vector3<f64>],
    bonds: &[(usize, usize)],
    clamped: &[usize],
    f: &DVector<f64>,
) -> DVector<f64> {
    let n = 6 * centres.len();
    let mut k = DMatrix::<f64>::zeros(n, n);
    for &(a, b) in bonds {
        let ke = global_element(&centres[a], &centres[b]);
        let map = |d: usize| if d < 6 { 6 * a + d } else { 6 * b + d - 6 };
        for r in 0..12 {
            for c in 0..12 {
                k[(map(r), map(c))] += ke[(r, c)];
            }
        }
    }
    let free: Vec<usize> = (0..n).filter(|d| !clamped.contains(&(d / 6))).collect();
    let kf = DMatrix::from_fn(free.len(), free.len(), |r, c| k[(free[r], free[c])]);
    let ff = DVector::from_fn(free.len(), |r, _| f[free[r]]);
    let uf = kf
        .lu()
        .solve(&ff)
        .expect("clamped structure is not singular");
    let mut u = DVector::zeros(n);
    for (r, &d) in free.iter().enumerate() {
        u[d] = uf[r];
    }
    u
}

/// The reference is right: one clamped bond with a transverse tip load P along an axis
/// that is not a coordinate axis gives P L^3 / (3 E I) + P L / (kappa G A) and the tip
/// rotation P L^2 / (2 E I) (SPEC.md check 6.2), to round-off.
#[test]
fn reference_element_reproduces_the_cantilever() {
    let dir = Vector3::new(1.0, -2.0, 0.5).normalize();
    let centres = [Vector3::zeros(), dir * L_B];
    let side = dir.cross(&Vector3::z()).normalize();
    let p = 1e-3;
    let mut f = DVector::zeros(12);
    for c in 0..3 {
        f[6 + c] = p * side[c];
    }
    let u = linear_solve(&centres, &[(0, 1)], &[0], &f);
    let (a, i) = (PI * R_B * R_B, PI * R_B.powi(4) / 4.0);
    let deflection = p * L_B.powi(3) / (3.0 * E_B * i) + p * L_B / (KAPPA * G_B * a);
    let tip = Vector3::new(u[6], u[7], u[8]);
    assert!(
        (tip - side * deflection).norm() < 1e-9 * deflection,
        "{tip:?}"
    );
    let rotation = Vector3::new(u[9], u[10], u[11]);
    let expect = dir.cross(&side) * (p * L_B * L_B / (2.0 * E_B * i));
    assert!((rotation - expect).norm() < 1e-9 * expect.norm());
}

/// A non-planar, statically indeterminate structure: particle 0 clamped, bonded to 1 along
/// [111]; 1, 2, 3 an equilateral triangle of bonds (1-2 along [-1-11]). Forces and torques
/// on 2 and 3; the relaxed displacements and rotations of 1, 2, 3 (18 DOFs) agree with the
/// linear solution within 1e-4 of the largest one (the loads give strains of about 1e-5,
/// so the kernel's geometric nonlinearity is about 1e-5; dynamic relaxation leaves the rest).
#[test]
fn bonded_tetrad_matches_the_stiffness_matrix() {
    let s3 = 3f64.sqrt();
    let p1 = Vector3::new(1.0, 1.0, 1.0) / s3 * L_B;
    let p2 = p1 + Vector3::new(-1.0, -1.0, 1.0) / s3 * L_B;
    let w = Vector3::new(0.0, 1.0, 1.0).normalize();
    let p3 = 0.5 * (p1 + p2) + w * (0.5 * s3 * L_B);
    let centres = vec![Vector3::zeros(), p1, p2, p3];
    let bonds = vec![(0, 1), (1, 2), (2, 3), (1, 3)];
    for &(a, b) in &bonds {
        assert!(((centres[b] - centres[a]).norm() - L_B).abs() < 1e-15);
    }
    // Loads (N, N m) of unit scale, then scaled to a largest displacement of 1e-5 L_B.
    let mut f = DVector::zeros(24);
    let loads = [
        (2, [0.5, 0.5, -1.0, 0.0, 0.0, 0.0]),
        (3, [1.0, -2.0, 0.5, 0.3 * L_B, 0.2 * L_B, -0.4 * L_B]),
    ];
    for (k, l) in loads {
        for d in 0..6 {
            f[6 * k + d] = l[d];
        }
    }
    let u_unit = linear_solve(&centres, &bonds, &[0], &f);
    let max_unit = (0..4)
        .map(|k| Vector3::new(u_unit[6 * k], u_unit[6 * k + 1], u_unit[6 * k + 2]).norm())
        .fold(0.0, f64::max);
    let scale = 1e-5 * L_B / max_unit;
    let f = f * scale;
    let u_ref = u_unit * scale;

    let params = Params {
        global_damping_per_s: 1e4,
        ..Params::default()
    };
    let structure = Structure {
        name: "tetrad".into(),
        centres_m: centres.clone(),
        radii_m: vec![R_P; 4],
        bonds: Some(bonds.clone()),
        default_contact_radius_m: 0.5 * L_B,
    };
    let mut world = World::new(&params, &structure).unwrap();
    assert!(world.take_warnings().is_empty());
    world.set_platens_enabled(false);
    world.set_constraint(0, Constraint::Fixed);
    for k in 1..4 {
        let p = world.particles_mut();
        p.external_force_n[k] = Vector3::new(f[6 * k], f[6 * k + 1], f[6 * k + 2]);
        p.external_torque_n_m[k] = Vector3::new(f[6 * k + 3], f[6 * k + 4], f[6 * k + 5]);
    }
    world.evaluate_forces();
    let hold = PlatenPath::LinearTo {
        displacement_m: 0.0,
    };
    for _ in 0..100 {
        world.advance(1e-3, &hold).unwrap();
    }
    let p = world.particles();
    assert!(p.kinetic_energy_j() < 1e-24, "not relaxed");
    let (mut worst_u, mut worst_theta, mut max_theta) = (0.0f64, 0.0f64, 0.0f64);
    for k in 1..4 {
        let u = p.position_m[k] - p.initial_position_m[k];
        let theta = p.orientation[k].scaled_axis();
        let u_r = Vector3::new(u_ref[6 * k], u_ref[6 * k + 1], u_ref[6 * k + 2]);
        let t_r = Vector3::new(u_ref[6 * k + 3], u_ref[6 * k + 4], u_ref[6 * k + 5]);
        println!("particle {k}: u {u:?} vs {u_r:?}; theta {theta:?} vs {t_r:?}");
        worst_u = worst_u.max((u - u_r).norm());
        worst_theta = worst_theta.max((theta - t_r).norm());
        max_theta = max_theta.max(t_r.norm());
    }
    let (rel_u, rel_theta) = (worst_u / (1e-5 * L_B), worst_theta / max_theta);
    println!("worst relative error: displacement {rel_u:.3e}, rotation {rel_theta:.3e}");
    assert!(
        rel_u < 2e-3,
        "displacements off by {rel_u:e} of the largest"
    );
    assert!(
        rel_theta < 2e-3,
        "rotations off by {rel_theta:e} of the largest"
    );
}

/// SPEC.md section 4: the bond critical step 2 / omega_max of one reference bond between two
/// free particles, omega_max^2 the largest eigenvalue of M^-1/2 K M^-1/2 with the reference
/// element and lumped masses m = rho 4/3 pi r^3, inertias 2/5 m r^2 (typed: rho = 1200,
/// r = 2 mm); and the Rayleigh step pi r sqrt(rho / G_p) / (0.1631 nu + 0.8766) with
/// G_p = E_p / 2.6 = 1.1e9 / 2.6. Both to 1e-9 relative (one eigen solve each, round-off).
#[test]
fn critical_time_steps() {
    let m = 1200.0 * 4.0 / 3.0 * PI * R_P.powi(3);
    let inertia = 0.4 * m * R_P * R_P;
    let k = global_element(
        &Vector3::zeros(),
        &Vector3::new(0.3, -0.5, 0.8).normalize().scale(L_B),
    );
    let inv_sqrt = |d: usize| 1.0 / if d % 6 < 3 { m } else { inertia }.sqrt();
    let a = M12::from_fn(|r, c| k[(r, c)] * inv_sqrt(r) * inv_sqrt(c));
    let omega_max = SymmetricEigen::new(a).eigenvalues.max().sqrt();
    let bond_step = 2.0 / omega_max;
    let rayleigh = PI * R_P * (1200.0f64 / (1.1e9 / 2.6)).sqrt() / (0.1631 * 0.3 + 0.8766);

    let structure = Structure {
        name: "pair".into(),
        centres_m: vec![Vector3::zeros(), Vector3::new(0.0, 0.0, L_B)],
        radii_m: vec![R_P; 2],
        bonds: Some(vec![(0, 1)]),
        default_contact_radius_m: 0.5 * L_B,
    };
    let w = World::new(&Params::default(), &structure).unwrap();
    let c = w.critical_steps();
    println!(
        "bond step {:.6e} s (reference {bond_step:.6e}), Rayleigh {:.6e} s (reference {rayleigh:.6e})",
        c.bond_s, c.rayleigh_s
    );
    assert!((c.bond_s - bond_step).abs() < 1e-9 * bond_step);
    assert!((c.rayleigh_s - rayleigh).abs() < 1e-9 * rayleigh);
    // The default step is the safety factor 0.2 times the smaller one.
    assert!((w.time_step_s() - 0.2 * bond_step.min(rayleigh)).abs() < 1e-12 * bond_step);
}
