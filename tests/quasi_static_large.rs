//! The quasi-static solver on a block of >= 10^4 particles (issue 11): a survey, not a
//! check. `#[ignore]`d (minutes); run with
//! `QL_CELLS=11 QL_STEPS=5 cargo test --release --test quasi_static_large -- --ignored --nocapture`
//! (`QL_START_UM=300`: first one call to 0.3 mm, then the steps from there).
//! Prints per communication step (0 -> 1 mm in 500 steps, 2 um each) the Newton iterations,
//! factorisations and their time, the GMRES solves, their iterations and the time of the
//! preconditioner applications (the large-block method, `sparse`), and the wall time, and
//! at the end the means per step (the wall time split into the solves, the tangent
//! assemblies, the factorisations and the rest); asserts only convergence. A smaller block
//! (`QL_CELLS=8`, 4,501 particles, above the LU fallback's size as `diamond_block_11`)
//! shows the same growth of the GMRES iterations along the ramp at a quarter of the cost.

use agglomerate_fmu::model::{Params, QuasiStaticOutcome, World};
use agglomerate_fmu::structure::StructureKind;
use std::time::Instant;

#[test]
#[ignore = "survey: minutes; run with --ignored --nocapture"]
fn diamond_block_first_steps() {
    let env = |k: &str, d: usize| std::env::var(k).map_or(d, |v| v.parse().unwrap());
    let cells = env("QL_CELLS", 11);
    let steps = env("QL_STEPS", 3);
    // QL_START_UM: one first call from 0 to that displacement (um), then the ramp's steps
    // from there (to reach a late part of the ramp cheaply).
    let start_m = env("QL_START_UM", 0) as f64 * 1e-6;
    let params = Params::default();
    let s = StructureKind::DiamondBlock(cells).build(&params).unwrap();
    let mut w = World::new(&params, &s).unwrap();
    println!("diamond_block_{cells}: {} particles", s.centres_m.len());
    let total = Instant::now();
    // Totals over the steps: Newton iterations, factorisations, GMRES iterations, and the
    // wall time of the calls, of their solves, tangent assemblies and factorisations (s).
    let mut sums = (0u32, 0u32, 0u32, [0.0f64; 4]);
    if start_m > 0.0 {
        let t0 = Instant::now();
        let r = w.equilibrate(start_m, 1e-3).unwrap();
        println!(
            "to {:.1} um in one call: {:.1} s, {r:?}",
            start_m * 1e6,
            t0.elapsed().as_secs_f64()
        );
    }
    for k in 1..=steps {
        let u = start_m + 1e-3 * k as f64 / 500.0;
        let t0 = Instant::now();
        let r = match w.equilibrate(u, 1e-3).unwrap() {
            QuasiStaticOutcome::Converged(r) => r,
            other => panic!("step {k}: {other:?}"),
        };
        let wall = t0.elapsed().as_secs_f64();
        sums.0 += r.newton_iterations;
        sums.1 += r.factorizations;
        sums.2 += r.krylov_iterations;
        for (t, v) in sums.3.iter_mut().zip([
            wall,
            r.solve_time_s,
            r.tangent_time_s,
            r.factorization_time_s,
        ]) {
            *t += v;
        }
        let f = w.observables().reaction_force_n;
        println!(
            "step {k} (u = {:.1} um): {:.3} s, {} Newton, {} factorisations ({:.2} s each), {} sub-increments, solves {:.1} s (GMRES {} solves, {} iterations, preconditioner {:.1} s), tangents {:.1} s, {} residual evaluations, GMRES short of tolerance {} (worst {:.1e}), LU fallbacks {} (LDL^T failed) + {} (GMRES), F = {f:.6e} N",
            u * 1e6,
            wall,
            r.newton_iterations,
            r.factorizations,
            r.factorization_time_s / r.factorizations.max(1) as f64,
            r.sub_increments,
            r.solve_time_s,
            r.krylov_solves,
            r.krylov_iterations,
            r.preconditioner_time_s,
            r.tangent_time_s,
            r.residual_evaluations,
            r.krylov_failures,
            r.worst_krylov_residual,
            r.lu_fallbacks_ldlt,
            r.lu_fallbacks_krylov,
        );
    }
    let n = steps.max(1) as f64;
    let [wall, solves, tangents, factorizations] = sums.3.map(|t| t / n);
    println!(
        "{steps} steps: {:.1} s; per step {} Newton iterations, {} factorisations, {} GMRES iterations; {wall:.3} s = solves {solves:.3} + tangent assemblies {tangents:.3} + factorisations {factorizations:.3} + the rest (residual evaluations, ordering) {:.3}",
        total.elapsed().as_secs_f64(),
        sums.0 as f64 / n,
        sums.1 as f64 / n,
        sums.2 as f64 / n,
        wall - solves - tangents - factorizations
    );
}
