//! `harness`: compresses an agglomerate through the AgglomerateCompression FMU.
//!
//! Imports the `.fmu` with the `fmi` crate exactly as any FMI 2.0 Co-Simulation master would
//! (unpack, read modelDescription.xml, load the shared library, instantiate), looks every
//! value reference up by name in the model description, and drives the platen at constant
//! speed: before each `fmi2DoStep` from t_k to t_k+1 it sets `platen_displacement` to
//! `speed * t_k+1`, the value at the END of the step (the FMU ramps linearly within the step).
//! It writes every output at every communication point to a CSV file, reports progress on
//! stderr and prints a short force-displacement table.
//!
//! It does not link the model library: all physics comes from the FMU. The exception is the
//! `study` subcommand, which runs the reproduction study on the library directly.
//!
//! Run `harness --help` for the options.

// A binary's root file takes its modules from its own directory; these live in harness/.
#[path = "harness/cli.rs"]
mod cli;
#[path = "harness/error.rs"]
mod error;
#[path = "harness/logger.rs"]
mod logger;
#[path = "harness/study.rs"]
mod study;
#[path = "harness/variables.rs"]
mod variables;

use std::ffi::CString;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common, InstanceCS};
use fmi::fmi2::Fmi2Error;
use fmi::traits::FmiImport;

use tempfile::NamedTempFile;

use cli::{Command, Options, STRUCTURE_PARAMETER, USAGE};
use error::Error;
use variables::{Value, VarType, Variable, VariableTable};

/// The FMU's input (FMI.md interface contract).
const INPUT: &str = "platen_displacement";
/// Outputs shown in the summary table (FMI.md interface contract).
const APPLIED_DISPLACEMENT: &str = "applied_displacement";
const REACTION_FORCE: &str = "reaction_force";
const PEAK_BOND_STRESS: &str = "peak_bond_stress";
const INTACT_BONDS: &str = "intact_bonds";
/// The FMU's folder parameter for the VTK series and the per-bond tables.
const VTK_OUTPUT_DIR: &str = "vtk_output_dir";
/// Rows of the summary table: u = 0, 10 %, ..., 100 % of the final displacement.
const TABLE_ROWS: usize = 11;

fn main() -> ExitCode {
    let opts = match cli::parse(std::env::args().skip(1)) {
        Ok(Command::Run(opts)) => opts,
        Ok(Command::Help) => {
            print!("{USAGE}");
            return ExitCode::SUCCESS;
        }
        Ok(Command::Study {
            parts,
            out,
            seeds,
            sets,
            structure,
        }) => return study::run(&parts, &out, seeds, &sets, structure.as_deref()),
        Err(e) => {
            eprintln!(
                "{}",
                Error::with_hint(e, "`harness --help` lists the options")
            );
            return ExitCode::from(2);
        }
    };
    logger::install(opts.verbose);
    match run(&opts) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{e}");
            ExitCode::FAILURE
        }
    }
}

/// Describes a failed FMI call; the FMU's own messages were printed by the logger already.
fn fmi_call(call: impl std::fmt::Display) -> impl Fn(Fmi2Error) -> String {
    move |e| format!("{call} returned fmi2{e} (the FMU's messages, if any, are above)")
}

/// One communication point as the summary table needs it.
struct Point {
    applied_displacement_m: f64,
    reaction_force_n: f64,
    peak_bond_stress_pa: f64,
    intact_bonds: i32,
}

/// Reads all outputs at a communication point and writes them as one CSV row, into a
/// temporary file beside the CSV path that [`Recorder::finish`] renames to it: a failed run
/// leaves the previous CSV as it was and no file of its own (the temporary file is deleted
/// when the recorder is dropped unfinished).
struct Recorder {
    /// For each CSV output column, in declaration order: (type, index within its type).
    columns: Vec<(VarType, usize)>,
    real_vrs: Vec<u32>,
    integer_vrs: Vec<u32>,
    boolean_vrs: Vec<u32>,
    real_values: Vec<f64>,
    integer_values: Vec<i32>,
    boolean_values: Vec<i32>,
    csv: BufWriter<NamedTempFile>,
    /// Where the CSV goes on success.
    csv_path: PathBuf,
    // Indices (within their type) of the outputs the summary table shows.
    applied: usize,
    force: usize,
    peak_stress: usize,
    intact: usize,
}

impl Recorder {
    fn new(table: &VariableTable, input: &Variable, csv_path: &Path) -> Result<Self, String> {
        let mut rec_columns = Vec::new();
        let mut header = vec!["time [s]".to_owned(), input.header()];
        let (mut reals, mut integers, mut booleans) = (Vec::new(), Vec::new(), Vec::new());
        for v in table.outputs() {
            let list = match v.ty {
                VarType::Real => &mut reals,
                VarType::Integer => &mut integers,
                VarType::Boolean => &mut booleans,
                // No String outputs in the contract; a CSV column of text would not help.
                VarType::String => continue,
            };
            rec_columns.push((v.ty, list.len()));
            list.push(v);
            header.push(v.header());
        }
        let index_of = |list: &[&Variable], name: &str, ty: VarType| -> Result<usize, String> {
            let v = table.get_typed(name, ty)?;
            list.iter()
                .position(|o| o.vr == v.vr)
                .ok_or_else(|| format!("`{name}` is not an output of the FMU"))
        };
        let applied = index_of(&reals, APPLIED_DISPLACEMENT, VarType::Real)?;
        let force = index_of(&reals, REACTION_FORCE, VarType::Real)?;
        let peak_stress = index_of(&reals, PEAK_BOND_STRESS, VarType::Real)?;
        let intact = index_of(&integers, INTACT_BONDS, VarType::Integer)?;

        if let Some(dir) = csv_path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        }
        let file = temporary_beside(csv_path)
            .map_err(|e| format!("cannot create a file beside {}: {e}", csv_path.display()))?;
        let mut csv = BufWriter::new(file);
        writeln!(csv, "{}", header.join(",")).map_err(|e| e.to_string())?;

        let vrs = |list: &[&Variable]| list.iter().map(|v| v.vr).collect::<Vec<_>>();
        Ok(Self {
            real_vrs: vrs(&reals),
            integer_vrs: vrs(&integers),
            boolean_vrs: vrs(&booleans),
            real_values: vec![0.0; reals.len()],
            integer_values: vec![0; integers.len()],
            boolean_values: vec![0; booleans.len()],
            columns: rec_columns,
            csv,
            csv_path: csv_path.to_owned(),
            applied,
            force,
            peak_stress,
            intact,
        })
    }

    /// Gets all outputs at time `t_s` (after the step that ended there, with input value
    /// `input_m`), appends the CSV row and returns the table's quantities.
    fn record(&mut self, inst: &mut InstanceCS, t_s: f64, input_m: f64) -> Result<Point, String> {
        if !self.real_vrs.is_empty() {
            inst.get_real(&self.real_vrs, &mut self.real_values)
                .map_err(fmi_call("fmi2GetReal"))?;
        }
        if !self.integer_vrs.is_empty() {
            inst.get_integer(&self.integer_vrs, &mut self.integer_values)
                .map_err(fmi_call("fmi2GetInteger"))?;
        }
        if !self.boolean_vrs.is_empty() {
            inst.get_boolean(&self.boolean_vrs, &mut self.boolean_values)
                .map_err(fmi_call("fmi2GetBoolean"))?;
        }
        // `{:e}` prints the shortest representation that reads back to the same bits.
        let mut row = format!("{t_s:e},{input_m:e}");
        for &(ty, i) in &self.columns {
            row.push(',');
            row.push_str(&match ty {
                VarType::Real => format!("{:e}", self.real_values[i]),
                VarType::Integer => self.integer_values[i].to_string(),
                _ => (self.boolean_values[i] != 0).to_string(),
            });
        }
        writeln!(self.csv, "{row}").map_err(|e| format!("writing the CSV: {e}"))?;
        Ok(Point {
            applied_displacement_m: self.real_values[self.applied],
            reaction_force_n: self.real_values[self.force],
            peak_bond_stress_pa: self.real_values[self.peak_stress],
            intact_bonds: self.integer_values[self.intact],
        })
    }

    /// Flushes the rows and renames the temporary file to the CSV path (replacing it).
    fn finish(self) -> Result<(), String> {
        let file = self
            .csv
            .into_inner()
            .map_err(|e| format!("writing the CSV: {}", e.error()))?;
        file.persist(&self.csv_path).map_err(|e| {
            format!(
                "cannot rename the finished CSV to {}: {}",
                self.csv_path.display(),
                e.error
            )
        })?;
        Ok(())
    }

    /// Number of output columns (for the start-up line).
    fn output_count(&self) -> usize {
        self.columns.len()
    }
}

/// An empty temporary file in the folder of `path` (so that the final rename stays on one
/// file system), named `.<file name>.<random>.tmp`, with the permissions a new file gets.
fn temporary_beside(path: &Path) -> std::io::Result<NamedTempFile> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path.file_name().map_or_else(
        || "harness.csv".into(),
        |n| n.to_string_lossy().into_owned(),
    );
    let prefix = format!(".{name}.");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        // tempfile's default is 0600; a CSV is as readable as any file the user creates
        // (the umask still applies).
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    builder.tempfile_in(dir)
}

/// Sets one parameter by value reference, with the setter of its type.
fn set_value(inst: &mut InstanceCS, var: &Variable, value: &Value) -> Result<(), String> {
    let failed = |setter: &str| fmi_call(format!("{setter} of `{}`", var.name));
    match value {
        Value::Real(x) => inst
            .set_real(&[var.vr], &[*x])
            .map(drop)
            .map_err(failed("fmi2SetReal")),
        Value::Integer(x) => inst
            .set_integer(&[var.vr], &[*x])
            .map(drop)
            .map_err(failed("fmi2SetInteger")),
        Value::Boolean(x) => inst
            .set_boolean(&[var.vr], &[i32::from(*x)])
            .map(drop)
            .map_err(failed("fmi2SetBoolean")),
        Value::String(s) => {
            let c = CString::new(s.as_str())
                .map_err(|_| format!("the value of `{}` contains a NUL byte", var.name))?;
            inst.set_string(&[var.vr], &[c])
                .map_err(failed("fmi2SetString"))
        }
    }
}

/// Communication points t_0 = 0 < t_1 < ... < t_n = `stop_s`, spaced `step_s` apart except a
/// shorter last step when `stop_s` is not a multiple of `step_s`.
fn communication_points(stop_s: f64, step_s: f64) -> Vec<f64> {
    // A 1e-9 step tolerance keeps 0.5 / 1e-3 at 500 steps despite rounding.
    let n = ((stop_s / step_s) - 1e-9).ceil().max(1.0) as usize;
    (0..=n)
        .map(|k| if k == n { stop_s } else { k as f64 * step_s })
        .collect()
}

fn run(opts: &Options) -> Result<(), Error> {
    let wall = Instant::now();
    let fmu = &opts.fmu;
    if !fmu.is_file() {
        return Err(Error::with_hint(
            format!("{}: no such file", fmu.display()),
            "build the FMU with `bash build/package.sh`",
        ));
    }
    let import: Fmi2Import =
        fmi::import::from_path(fmu).map_err(|e| format!("cannot import {}: {e}", fmu.display()))?;
    let md = import.model_description();
    let xml_path = import.archive_path().join("modelDescription.xml");
    let xml = std::fs::read_to_string(&xml_path)
        .map_err(|e| format!("cannot read {}: {e}", xml_path.display()))?;
    let table = VariableTable::new(md, &xml)?;
    let input = table.get_typed(INPUT, VarType::Real)?;

    // Convert every parameter before instantiating, so a typo fails fast.
    let mut parameters = Vec::new();
    if let Some(structure) = &opts.structure {
        parameters.push(table.parse_parameter(STRUCTURE_PARAMETER, structure)?);
    }
    for (name, text) in &opts.sets {
        parameters.push(table.parse_parameter(name, text)?);
    }

    // The folder the FMU writes its VTK series and bond tables to (relative to the current
    // folder, as the FMU resolves it), printed at the end.
    let vtk_dir = opts
        .sets
        .iter()
        .rev()
        .find(|(name, _)| name == VTK_OUTPUT_DIR)
        .map(|(_, dir)| dir)
        .filter(|dir| !dir.is_empty())
        .map(|dir| std::path::absolute(dir).unwrap_or_else(|_| PathBuf::from(dir)));

    let csv_path = opts.csv_path();
    let mut recorder = Recorder::new(&table, input, &csv_path)?;
    let stop_s = opts.stop_time_s();
    let times = communication_points(stop_s, opts.step_s);
    let n_steps = times.len() - 1;
    if !opts.quiet {
        eprintln!(
            "harness: {} ({} outputs), structure {}, platen 0 -> {} mm at {} mm/s, \
             communication step {} s ({n_steps} steps)",
            fmu.display(),
            recorder.output_count(),
            opts.structure.as_deref().unwrap_or("(FMU default)"),
            opts.final_displacement_m * 1e3,
            opts.speed_m_per_s * 1e3,
            opts.step_s,
        );
    }

    // logging_on = true: an FMU may drop even its error messages otherwise; the logger
    // filters what is shown.
    let mut inst = import.instantiate_cs("harness", false, true).map_err(|e| {
        format!("fmi2Instantiate failed: {e} (the FMU's messages, if any, are above)")
    })?;
    Common::setup_experiment(&mut inst, None, 0.0, Some(stop_s))
        .map_err(fmi_call("fmi2SetupExperiment"))?;
    for (var, value) in &parameters {
        set_value(&mut inst, var, value)?;
    }
    Common::enter_initialization_mode(&mut inst)
        .map_err(fmi_call("fmi2EnterInitializationMode"))?;
    inst.set_real(&[input.vr], &[0.0])
        .map_err(fmi_call("fmi2SetReal of platen_displacement"))?;
    Common::exit_initialization_mode(&mut inst).map_err(fmi_call("fmi2ExitInitializationMode"))?;

    let stepping = Instant::now();
    let mut points = Vec::with_capacity(times.len());
    points.push(recorder.record(&mut inst, 0.0, 0.0)?);
    let progress_every = n_steps.div_ceil(10);
    for (k, pair) in times.windows(2).enumerate() {
        let (t0, t1) = (pair[0], pair[1]);
        // The value at the end of the step; the final point lands exactly on the target.
        let u1 = if k + 1 == n_steps {
            opts.final_displacement_m
        } else {
            opts.speed_m_per_s * t1
        };
        inst.set_real(&[input.vr], &[u1])
            .map_err(fmi_call("fmi2SetReal of platen_displacement"))?;
        inst.do_step(t0, t1 - t0, true).map_err(fmi_call(format!(
            "fmi2DoStep(t = {t0} s, h = {} s)",
            t1 - t0
        )))?;
        let p = recorder.record(&mut inst, t1, u1)?;
        if !p.reaction_force_n.is_finite() {
            eprintln!(
                "harness: warning: reaction_force is {} at t = {t1} s",
                p.reaction_force_n
            );
        }
        if !opts.quiet && ((k + 1) % progress_every == 0 || k + 1 == n_steps) {
            eprintln!(
                "  {:3.0} %  t = {t1:.4} s  u = {:.4} mm  F = {:.4} N  ({:.1} s)",
                100.0 * (k + 1) as f64 / n_steps as f64,
                p.applied_displacement_m * 1e3,
                p.reaction_force_n,
                wall.elapsed().as_secs_f64(),
            );
        }
        points.push(p);
    }
    let stepping_s = stepping.elapsed().as_secs_f64();
    Common::terminate(&mut inst).map_err(fmi_call("fmi2Terminate"))?;
    recorder.finish()?;

    if !opts.quiet {
        print_table(&points, opts.final_displacement_m);
        println!("CSV: {}", csv_path.display());
        if let Some(dir) = &vtk_dir {
            println!("VTK: {}", dir.display());
        }
        println!(
            "wall time: {:.2} s ({stepping_s:.2} s in {n_steps} communication steps)",
            wall.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// Prints the points nearest to u = 0, 10 %, ..., 100 % of the final displacement.
fn print_table(points: &[Point], final_displacement_m: f64) {
    println!(
        "{:>10} {:>20} {:>24} {:>13}",
        "u [mm]", "reaction_force [N]", "peak_bond_stress [MPa]", "intact_bonds"
    );
    let mut last = None;
    for row in 0..TABLE_ROWS {
        let target = final_displacement_m * row as f64 / (TABLE_ROWS - 1) as f64;
        let Some((i, p)) = points.iter().enumerate().min_by(|(_, a), (_, b)| {
            let da = (a.applied_displacement_m - target).abs();
            let db = (b.applied_displacement_m - target).abs();
            da.total_cmp(&db)
        }) else {
            return;
        };
        if last == Some(i) {
            continue; // fewer points than rows: do not repeat one
        }
        last = Some(i);
        println!(
            "{:>10.4} {:>20.4} {:>24.4} {:>13}",
            p.applied_displacement_m * 1e3,
            p.reaction_force_n,
            p.peak_bond_stress_pa * 1e-6,
            p.intact_bonds
        );
    }
}

#[cfg(test)]
mod tests {
    use super::communication_points;

    #[test]
    fn communication_points_end_exactly_at_the_stop_time() {
        let t = communication_points(0.5, 1e-3);
        assert_eq!(t.len(), 501);
        assert_eq!(t[0], 0.0);
        assert_eq!(t[500], 0.5);
        let t = communication_points(0.125, 1e-3);
        assert_eq!(t.len(), 126);
        let t = communication_points(0.0105, 1e-3);
        assert_eq!(t.len(), 12);
        assert_eq!(t[10], 10.0 * 1e-3);
        assert_eq!(t[11], 0.0105);
    }
}
