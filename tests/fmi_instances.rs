//! Several instances in one process (issue 4, items 7 and 8), through the exported C
//! functions of the library:
//! - 4 instances with different structures on 4 threads at once give, at every
//!   communication point, bitwise the outputs of 4 single runs;
//! - a structure big enough for the parallel bond loop (>= 2048 bonds) gives bitwise
//!   identical outputs with `threads` = 1, 2 and 0 (one thread per core);
//! - `diamond_block_13` with touching particles, big enough for every parallel path
//!   (contacts, platens, integration, force reset, neighbour list), likewise with 1 and 2.

mod fmi_common;

use std::sync::{Arc, Barrier};

use agglomerate_fmu::structure::{diamond_block, write_structure_csv};
use fmi_common::*;

/// Communication step (s) and platen speed (m/s) of the runs.
const H_S: f64 = 1e-3;
const SPEED_M_S: f64 = 10e-3;

/// The outputs at every communication point of a ramp of `steps` steps.
fn trajectory(params: &[(&str, &str)], steps: usize) -> Vec<OutputBits> {
    let fmu = Fmu::initialized(params);
    let mut out = vec![fmu.outputs()];
    for _ in 0..steps {
        fmu.ramp(1, H_S, SPEED_M_S);
        out.push(fmu.outputs());
    }
    out
}

#[test]
fn four_instances_on_four_threads_match_single_runs() {
    let cases: Vec<Vec<(&'static str, &'static str)>> = vec![
        vec![("structure", "doublet")],
        vec![("structure", "cubic_tetrahedral")],
        vec![("structure", "spherical_random")],
        vec![("structure", "doublet"), ("doublet_gap", "5e-4")],
    ];
    let steps = 20;
    let single: Vec<_> = cases.iter().map(|p| trajectory(p, steps)).collect();
    // The cases really differ (else the comparison would prove little).
    for a in 0..single.len() {
        for b in a + 1..single.len() {
            assert_ne!(single[a].last(), single[b].last(), "cases {a} and {b}");
        }
    }
    let barrier = Arc::new(Barrier::new(cases.len()));
    let handles: Vec<_> = cases
        .iter()
        .cloned()
        .map(|p| {
            let barrier = Arc::clone(&barrier);
            std::thread::spawn(move || {
                // All four instantiate, then start stepping at the same moment.
                let fmu = Fmu::initialized(&p);
                barrier.wait();
                let mut out = vec![fmu.outputs()];
                for _ in 0..steps {
                    fmu.ramp(1, H_S, SPEED_M_S);
                    out.push(fmu.outputs());
                }
                out
            })
        })
        .collect();
    for (k, h) in handles.into_iter().enumerate() {
        let parallel = h.join().expect("thread panicked");
        assert_eq!(parallel, single[k], "case {k}: {:?}", cases[k]);
    }
}

#[test]
fn bitwise_identical_with_one_and_two_threads() {
    let structure = diamond_block(6, 4.25e-3, 2e-3);
    let dir = temp_dir("threads");
    let path = dir.join("diamond_6.csv");
    std::fs::write(&path, write_structure_csv(&structure, None)).unwrap();
    let path = path_str(&path).to_string();
    let run = |threads: &str| {
        let t0 = std::time::Instant::now();
        let traj = trajectory(&[("structure", &path), ("threads", threads)], 3);
        eprintln!("threads = {threads}: {:.2} s", t0.elapsed().as_secs_f64());
        traj
    };
    let one = run("1");
    let bonds = one[0].1[0];
    assert!(
        bonds >= 2048,
        "{bonds} bonds: too few for the parallel bond loop"
    );
    let last = one.last().unwrap();
    let reaction = f64::from_bits(last.0[0]);
    assert!(reaction > 0.0 && reaction.is_finite(), "{reaction}");
    assert_eq!(run("2"), one, "threads = 2 differs from threads = 1");
    assert_eq!(run("0"), one, "the global pool differs from threads = 1");
    std::fs::remove_dir_all(&dir).ok();
}

/// Every parallel path at once: `diamond_block_13` (by name: 18,626 particles, 35,152
/// bonds) with radius 2.125 mm, so that neighbours touch (gap 0) and the compression makes
/// particle-particle contacts (about 31,000 after 5 um). Its sizes exceed every threshold:
/// at least 16,384 particles (force reset; integration and neighbour list from 4,096),
/// 8,192 neighbour pairs and 512 platen candidates (the top and bottom lattice layers). The
/// outputs at every communication point must be bitwise the same on 1 and 2 threads; a
/// World run of the same schedule shows that touching pair and platen contacts occur.
#[test]
fn every_parallel_path_is_thread_invariant() {
    use agglomerate_fmu::model::{ContactPartner, Params, PlatenPath, World};
    use agglomerate_fmu::structure::StructureKind;
    const H: f64 = 0.25e-3;
    const STEPS: usize = 2;
    let radius = "2.125e-3";
    let run = |threads: &str| {
        let fmu = Fmu::initialized(&[
            ("structure", "diamond_block_13"),
            ("particle_radius", radius),
            ("threads", threads),
        ]);
        let mut out = vec![fmu.outputs()];
        for _ in 0..STEPS {
            fmu.ramp(1, H, SPEED_M_S);
            out.push(fmu.outputs());
        }
        out
    };
    let one = run("1");
    assert_eq!(one[0].1[0], 35_152, "intact bonds at the start");
    let reaction = f64::from_bits(one.last().unwrap().0[0]);
    assert!(reaction > 0.0 && reaction.is_finite(), "{reaction}");
    assert_eq!(run("2"), one, "threads = 2 differs from threads = 1");

    let params = Params {
        particle_radius_m: 2.125e-3,
        ..Params::default()
    };
    let structure = StructureKind::parse("diamond_block_13", None)
        .unwrap()
        .build(&params)
        .unwrap();
    assert_eq!(structure.len(), 18_626);
    let mut world = World::new(&params, &structure).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    for k in 1..=STEPS {
        let u = SPEED_M_S * H * k as f64;
        pool.install(|| world.advance(H, &PlatenPath::LinearTo { displacement_m: u }))
            .unwrap();
    }
    let contacts = world.contact_reports();
    let pairs = contacts
        .iter()
        .filter(|c| matches!(c.partner, ContactPartner::Particle(_)))
        .count();
    let platen = contacts.len() - pairs;
    let candidates = world.platens().candidates.len();
    assert!(
        pairs > 0 && platen > 0 && candidates >= 512,
        "{pairs} pair and {platen} platen contacts, {candidates} platen candidates"
    );
    eprintln!("{pairs} touching pairs, {platen} platen contacts, {candidates} candidates");
}
