//! Bond-phase benchmark (release mode, `cargo bench --bench bond_kernel`): nanoseconds per
//! bond evaluation of the bond kernel alone (deformation, loads, failure test, force sums)
//! on each compiled path this CPU runs, beside the scalar law bond by bond (the public
//! functions of `model::bond` in the form the time step used before the kernel: per-bond
//! actions into a buffer, then summed in bond order).
//!
//! The state is the one of the step benchmark: each case compressed a little so that the
//! bonds are loaded. Best of several repetitions (the least disturbed by other load on the
//! machine), median beside it.

use std::time::Instant;

use agglomerate_fmu::model::bond::{self, fails, BondAction};
use agglomerate_fmu::model::bond_kernel::{BondKernel, KernelPath};
use agglomerate_fmu::model::{Params, PlatenPath, World};
use agglomerate_fmu::structure::{cubic_tetrahedral, diamond_block, Structure};
use nalgebra::Vector3;

fn loaded_world(structure: &Structure) -> World {
    let params = Params::default();
    let mut world = World::new(&params, structure).expect("valid structure");
    let dt = world.time_step_s();
    let pre_steps = 2000.0;
    world
        .advance(
            pre_steps * dt,
            &PlatenPath::LinearTo {
                displacement_m: pre_steps * dt * 2e-3,
            },
        )
        .expect("stable");
    world
}

/// Best and median seconds per call of `f` over `reps` repetitions of `calls` calls.
fn time(reps: usize, calls: usize, mut f: impl FnMut()) -> (f64, f64) {
    let mut samples: Vec<f64> = (0..reps)
        .map(|_| {
            let start = Instant::now();
            for _ in 0..calls {
                f();
            }
            start.elapsed().as_secs_f64() / calls as f64
        })
        .collect();
    samples.sort_by(f64::total_cmp);
    (samples[0], samples[samples.len() / 2])
}

fn bench(name: &str, structure: &Structure, calls: usize, reps: usize, threads: usize) {
    let world = loaded_world(structure);
    let p = world.particles();
    let n_b = world.bonds().len();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let report = |what: &str, (best, median): (f64, f64)| {
        println!(
            "{name:<20} {n_b:>7} bonds {threads} thread(s) {what:<22} {:>7.1} ns/bond (median {:>7.1})",
            best / n_b as f64 * 1e9,
            median / n_b as f64 * 1e9
        );
    };
    let mut force = p.force_n.clone();
    let mut torque = p.torque_n_m.clone();
    for path in KernelPath::supported() {
        let mut bonds = world.bonds().clone();
        let mut kernel = BondKernel::default();
        kernel.set_path(Some(path));
        let t = pool.install(|| {
            time(reps, calls, || {
                kernel.accumulate(
                    &mut bonds,
                    &p.position_m,
                    &p.orientation,
                    &mut force,
                    &mut torque,
                )
            })
        });
        report(&format!("kernel {path:?}"), t);
    }
    if threads == 1 {
        let mut bonds = world.bonds().clone();
        let mut actions = vec![BondAction::default(); n_b];
        let t = time(reps, calls, || {
            scalar_law(&mut bonds, p, &mut actions, &mut force, &mut torque)
        });
        report("scalar law + buffer", t);
    }
}

/// The bond phase as the time step ran it before the kernel, with the public functions.
fn scalar_law(
    b: &mut bond::Bonds,
    p: &agglomerate_fmu::model::particles::Particles,
    actions: &mut [BondAction],
    force: &mut [Vector3<f64>],
    torque: &mut [Vector3<f64>],
) {
    for (k, action) in actions.iter_mut().enumerate() {
        *action = BondAction::default();
        if !b.intact[k] {
            continue;
        }
        let d = bond::deformation(&b.geometry(k, &p.position_m, &p.orientation));
        let l = b.coefficients[k].local_loads(&d);
        let s = l.stresses(b.section[k].radius_m);
        if fails(
            &s,
            b.compressive_strength_pa[k],
            b.tensile_strength_pa[k],
            b.shear_strength_pa[k],
        ) {
            b.intact[k] = false;
        } else {
            *action = l.action(&d.frame);
        }
    }
    for (k, a) in actions.iter().enumerate() {
        let (i, j) = (b.ends[k].0 as usize, b.ends[k].1 as usize);
        force[i] -= a.force_on_j_n;
        force[j] += a.force_on_j_n;
        torque[i] += a.moment_on_i_n_m;
        torque[j] += a.moment_on_j_n_m;
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let only = args
        .iter()
        .position(|a| a == "--only")
        .and_then(|k| args.get(k + 1).cloned());
    let wanted = |name: &str| only.as_deref().is_none_or(|o| name.starts_with(o));
    let r = Params::default().particle_radius_m;
    let (calls_small, calls_large, reps) = if quick { (200, 2, 3) } else { (20_000, 50, 7) };
    println!("detected kernel path: {:?}", KernelPath::detect());
    if wanted("cubic_tetrahedral") {
        bench(
            "cubic_tetrahedral",
            &cubic_tetrahedral(r),
            calls_small,
            reps,
            1,
        );
    }
    if wanted("diamond_block_16") {
        let large = diamond_block(16, 4.25e-3, r);
        bench("diamond_block_16", &large, calls_large, reps, 1);
        bench("diamond_block_16", &large, calls_large, reps, 2);
    }
}
