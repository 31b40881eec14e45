//! Several instances in one process (issue 4, items 7 and 8), through the exported C
//! functions of the library:
//! - 4 instances with different structures on 4 threads at once give, at every
//!   communication point, bitwise the outputs of 4 single runs;
//! - a structure big enough for the parallel bond loop (>= 2048 bonds) gives bitwise
//!   identical outputs with `threads` = 1, 2 and 0 (one thread per core).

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
