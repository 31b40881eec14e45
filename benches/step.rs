//! Time-step benchmark (release mode, `cargo bench --bench step`): microseconds per time
//! step, nanoseconds per bond-step, the share of each phase of the step and the memory per
//! particle and per bond, for the cubic agglomerate, the spherical one and diamond blocks of
//! about 10^3, 3.4 10^4 and 10^5 particles, on 1 and 2 threads.
//!
//! Each case is first compressed a little so that the platen contacts are active, then
//! timed over a fixed number of steps; the best of several repetitions is reported (the
//! least disturbed by other load on the machine), with the median beside it. The phase
//! shares come from a separate run of [`World::profile_steps`] (the same step with a clock
//! read at each phase boundary). Memory is measured by a counting allocator: the heap bytes
//! a clone of the particle state, of the bond state and of the whole world allocate.
//!
//! Options: `--quick` (fewer steps and repetitions), `--only NAME` (the cases whose name
//! starts with NAME), `--threads LIST` (e.g. `1` or `1,2`; default `1,2`).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use agglomerate_fmu::model::{Params, PlatenPath, World};
use agglomerate_fmu::structure::{cubic_tetrahedral, diamond_block, spherical_random, Structure};

/// The system allocator, counting the bytes allocated (never decremented: the difference
/// around a clone is what the clone allocated).
struct Counting;

static ALLOCATED: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATED.fetch_add(layout.size(), Ordering::Relaxed);
        // SAFETY: the caller's contract for `alloc` is passed on unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract for `dealloc` is passed on unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATED.fetch_add(new_size.saturating_sub(layout.size()), Ordering::Relaxed);
        // SAFETY: the caller's contract for `realloc` is passed on unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Heap bytes allocated while building `f()` (the value is dropped after counting).
fn heap_bytes<T>(f: impl FnOnce() -> T) -> usize {
    let before = ALLOCATED.load(Ordering::Relaxed);
    let value = f();
    let after = ALLOCATED.load(Ordering::Relaxed);
    drop(value);
    after - before
}

/// Builds a benchmark structure from the particle radius (m).
type Builder = fn(f64) -> Structure;

/// Platen speed of the benchmark's compression (m/s), the reference loading rate.
const SPEED_M_S: f64 = 2e-3;

fn bench(name: &str, structure: &Structure, reps: usize, threads: usize, quick: bool) {
    let params = Params::default();
    let mut world = World::new(&params, structure).expect("valid structure");
    let dt = world.time_step_s();
    let bonds = world.bonds().len();
    let n = world.particles().len();
    // About 0.7 s per repetition at 100 ns per bond-step, at least 50 steps.
    let steps = ((5_000_000 / bonds.max(1)) as u64).clamp(50, 20_000) / if quick { 10 } else { 1 };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        // Pre-compress at 2 mm/s over as many steps as one repetition (at least 2000 on the
        // small cases), so that the platen contacts are active.
        let pre = steps.max(2000.min(20 * steps)) as f64;
        world
            .advance(
                pre * dt,
                &PlatenPath::LinearTo {
                    displacement_m: pre * dt * SPEED_M_S,
                },
            )
            .expect("stable")
    });
    let mut samples = Vec::with_capacity(reps);
    for _ in 0..reps {
        let u = world.platen_displacement_m() + steps as f64 * dt * SPEED_M_S;
        let start = Instant::now();
        pool.install(|| {
            world
                .advance(
                    steps as f64 * dt,
                    &PlatenPath::LinearTo { displacement_m: u },
                )
                .expect("stable")
        });
        samples.push(start.elapsed().as_secs_f64() / steps as f64);
    }
    samples.sort_by(f64::total_cmp);
    let best = samples[0];
    let median = samples[samples.len() / 2];
    let phases = pool.install(|| world.profile_steps(steps, SPEED_M_S));
    let total = phases.total_s();
    let share = |s: f64| 100.0 * s / total;
    println!(
        "{name:<18} {n:>7} particles {bonds:>7} bonds {threads} thread(s): {:>9.2} us/step \
         (median {:>9.2}), {:>6.1} ns/bond-step (median {:>6.1}); phases: bonds {:.0} %, \
         contacts {:.0} %, particles {:.0} %, other {:.0} %",
        best * 1e6,
        median * 1e6,
        best / bonds as f64 * 1e9,
        median / bonds as f64 * 1e9,
        share(phases.bonds_s),
        share(phases.contacts_s),
        share(phases.particles_s),
        share(phases.other_s),
    );
    if threads == 1 {
        let particle_b = heap_bytes(|| world.particles().clone());
        let bond_b = heap_bytes(|| world.bonds().clone());
        let world_b = heap_bytes(|| world.clone());
        println!(
            "{name:<18} memory: {:.0} B per particle (particle state), {:.0} B per bond (bond \
             state), whole world {:.1} MB = {:.0} B per particle",
            particle_b as f64 / n as f64,
            bond_b as f64 / bonds as f64,
            world_b as f64 / 1e6,
            world_b as f64 / n as f64,
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|k| args.get(k + 1).cloned())
    };
    // `--only NAME` runs the cases whose name starts with NAME (e.g. for instruction counts).
    let only = value("--only");
    let threads: Vec<usize> = value("--threads")
        .map(|t| {
            t.split(',')
                .map(|x| x.parse().expect("thread count"))
                .collect()
        })
        .unwrap_or(vec![1, 2]);
    let wanted = |name: &str| only.as_deref().is_none_or(|o| name.starts_with(o));
    let params = Params::default();
    let r = params.particle_radius_m;
    let reps = if quick { 3 } else { 7 };
    let cases: [(&str, Builder); 5] = [
        ("cubic_tetrahedral", cubic_tetrahedral),
        ("spherical_random", |r| {
            spherical_random(r, 1).expect("seed 1 packs")
        }),
        ("diamond_block_5", |r| diamond_block(5, 4.25e-3, r)),
        ("diamond_block_16", |r| diamond_block(16, 4.25e-3, r)),
        ("diamond_block_23", |r| diamond_block(23, 4.25e-3, r)),
    ];
    for (name, build) in &cases {
        if !wanted(name) {
            continue;
        }
        let structure = build(r);
        for &t in &threads {
            bench(name, &structure, reps, t, quick);
        }
    }
}
