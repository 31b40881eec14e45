//! `harness study`: runs parts of the reproduction study (agglomerate_fmu::study) and writes
//! the figures and a Markdown summary of the numbers into one folder.

use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use agglomerate_fmu::model::Params;
use agglomerate_fmu::study::{run_ensemble, run_part, Part};

/// Runs `parts` with the published parameters into `out`; writes `out/summary.md`. `seeds`
/// (A, B) replaces the ensemble's default seeds by A..=B.
pub fn run(parts: &[Part], out: &Path, seeds: Option<(u64, u64)>) -> ExitCode {
    let params = Params::default();
    let mut summary = String::from(
        "# Study summary\n\nWritten by `harness study`; published parameters (SPEC.md section 1).\n",
    );
    for &part in parts {
        let start = Instant::now();
        eprintln!("study: running {part:?} ...");
        let mut progress = |line: &str| eprintln!("study: {line}");
        let result = match (part, seeds) {
            (Part::Ensemble, Some((a, b))) => {
                run_ensemble(&params, &(a..=b).collect::<Vec<_>>(), out, &mut progress)
            }
            _ => run_part(part, &params, out, &mut progress),
        };
        match result {
            Ok(md) => {
                let secs = start.elapsed().as_secs_f64();
                eprintln!("study: {part:?} finished in {secs:.1} s");
                println!("\n## {part:?}\n\n{md}");
                summary.push_str(&format!("\n## {part:?}\n\n{md}"));
            }
            Err(e) => {
                eprintln!("harness study: error in {part:?}: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    let path = out.join("summary.md");
    if let Err(e) = std::fs::write(&path, summary) {
        eprintln!("harness study: cannot write {}: {e}", path.display());
        return ExitCode::FAILURE;
    }
    eprintln!("study: figures and summary.md in {}", out.display());
    ExitCode::SUCCESS
}
