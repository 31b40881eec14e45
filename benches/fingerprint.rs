//! Bit fingerprint of the explicit step (`cargo bench --bench fingerprint`): a hash of every
//! particle's position, velocity, orientation, spin, force and torque, of the intact flags
//! and of the observables after a fast compression that breaks bonds (cube, sphere, a
//! 6-cell diamond block above the parallel threshold) and a short run of `diamond_block_16`,
//! each on 1 and 2 threads. For changes that must keep the bits: run it before and after
//! and compare the lines (the two thread counts of a case must agree, too). Not a test of
//! the model: the hashes are only compared with themselves. `--baseline` forces the
//! baseline x86-64 path of the bond kernel and the particle pass (lanes of 4, SSE2); the
//! hashes must be the same.

use std::hash::{DefaultHasher, Hash, Hasher};

use agglomerate_fmu::model::{KernelPath, Params, PlatenPath, World};
use agglomerate_fmu::structure::{cubic_tetrahedral, diamond_block, spherical_random, Structure};

/// Runs `steps` steps with the top platen at `speed_m_s` on `threads` threads (on the
/// compiled `path`, `None`: the detected one) and prints the fingerprint.
fn run(
    name: &str,
    structure: &Structure,
    threads: usize,
    steps: u64,
    speed_m_s: f64,
    path: Option<KernelPath>,
) {
    let params = Params::default();
    let mut world = World::new(&params, structure).expect("valid structure");
    world.set_bond_kernel_path(path);
    let dt = world.time_step_s();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let duration = steps as f64 * dt;
    pool.install(|| {
        world
            .advance(
                duration,
                &PlatenPath::LinearTo {
                    displacement_m: duration * speed_m_s,
                },
            )
            .expect("stable")
    });
    let p = world.particles();
    let mut h = DefaultHasher::new();
    for k in 0..p.len() {
        for v in [
            &p.position_m[k],
            &p.velocity_m_s[k],
            &p.angular_velocity_rad_s[k],
            &p.force_n[k],
            &p.torque_n_m[k],
        ] {
            v.iter().for_each(|c| c.to_bits().hash(&mut h));
        }
        let q = p.orientation[k].quaternion();
        for c in [q.w, q.i, q.j, q.k] {
            c.to_bits().hash(&mut h);
        }
    }
    world.bonds().intact.hash(&mut h);
    format!("{:?}", world.observables()).hash(&mut h);
    println!(
        "{name:<10} {threads} thread(s) {steps:>6} steps: {:>5} of {:>5} bonds intact, \
         fingerprint {:016x}",
        world.bonds().intact_count(),
        world.bonds().len(),
        h.finish()
    );
}

fn main() {
    let baseline = std::env::args().any(|a| a == "--baseline");
    let path = baseline.then_some(KernelPath::Baseline);
    let r = Params::default().particle_radius_m;
    let cases: [(&str, Structure, u64, f64); 4] = [
        ("cube", cubic_tetrahedral(r), 30_000, 0.05),
        (
            "sphere",
            spherical_random(r, 1).expect("seed 1 packs"),
            20_000,
            0.05,
        ),
        ("block_6", diamond_block(6, 4.25e-3, r), 8_000, 0.45),
        ("block_16", diamond_block(16, 4.25e-3, r), 300, 0.45),
    ];
    for (name, structure, steps, speed) in &cases {
        for threads in [1, 2] {
            run(name, structure, threads, *steps, *speed, path);
        }
    }
}
