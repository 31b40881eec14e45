//! Command-line options of the harness (hand-parsed: a handful of `--name value` pairs).

use std::path::PathBuf;

/// Usage text printed by `--help` and after a usage error.
pub const USAGE: &str = "\
Usage: harness [OPTIONS]

Compresses an agglomerate through the AgglomerateCompression FMU (FMI 2.0 Co-Simulation):
the top platen moves down at constant speed from 0 to the final displacement.

Options:
  --fmu PATH                 the .fmu to import [default: target/fmu/AgglomerateCompression.fmu]
  --structure NAME           cubic_tetrahedral, spherical_random, doublet, diamond_block_N or a structure file
                             (relative paths resolve against the FMU's resources/)
                             [default: the FMU's start value, cubic_tetrahedral]
  --final-displacement M     final platen displacement (m) [default: 1e-3]
  --speed M_PER_S            platen speed (m/s) [default: 2e-3]
  --step S                   communication step (s) [default: 1e-3]
  --set NAME=VALUE           set any parameter by its FMU name (repeatable); the type comes
                             from modelDescription.xml, e.g. --set bond_youngs_modulus=1.2e8
  --csv PATH                 output CSV [default: target/harness/<structure>.csv]
  --quiet                    print nothing but errors and the FMU's warnings
  --verbose                  also print the FMU's informational log messages
  -h, --help                 print this help

Usage: harness study [PART...] [--out DIR] [--seeds A-B] [--set NAME=VALUE]... [--structure FILE]

Runs parts of the reproduction study of the published 3D-printed agglomerate work and writes
SVG figures and summary.md into DIR [default: docs/figures]. PART is compression
(force-displacement of both agglomerates, bond-strain ranges, bond-stress totals), rate
(0.2, 2, 20 mm/s), calibration (doublets held and resting), breakage (cubic to failure),
ensemble (spherical_random over seeds 1-50, or A-B with --seeds A-B), sensitivity
(friction, restitution, time step; cube and spheres 1-3) or all [default]. --set changes a
Real parameter (or seed) of the model by its FMU name for every part, e.g.
--set platen_friction=0.1. --structure (a structure file, or a built-in name) replaces the
built-in structures of compression, rate and breakage; the other parts refuse it. The study runs the model library directly: it needs per-bond data and
doublets with their ends held by the platens, which are not part of the FMU interface.
";

/// Name of the FMU's structure parameter (FMI.md interface contract).
pub const STRUCTURE_PARAMETER: &str = "structure";

/// Parsed command line.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Path of the .fmu archive.
    pub fmu: PathBuf,
    /// Value for the `structure` parameter; `None` keeps the FMU's start value.
    pub structure: Option<String>,
    /// Final platen displacement (m).
    pub final_displacement_m: f64,
    /// Platen speed (m/s).
    pub speed_m_per_s: f64,
    /// Communication step (s).
    pub step_s: f64,
    /// Parameters to set, in command-line order: (FMU variable name, value as typed).
    pub sets: Vec<(String, String)>,
    /// Output CSV; `None` = `target/harness/<structure>.csv`.
    pub csv: Option<PathBuf>,
    /// Suppress progress, table and summary.
    pub quiet: bool,
    /// Print the FMU's informational log messages too.
    pub verbose: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            fmu: PathBuf::from("target/fmu/AgglomerateCompression.fmu"),
            structure: None,
            final_displacement_m: 1e-3,
            speed_m_per_s: 2e-3,
            step_s: 1e-3,
            sets: Vec::new(),
            csv: None,
            quiet: false,
            verbose: false,
        }
    }
}

/// What the command line asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Run the compression.
    Run(Options),
    /// Print the usage text.
    Help,
    /// Run parts of the reproduction study (library, not the FMU) into a folder.
    Study {
        /// The parts, in order.
        parts: Vec<agglomerate_tools::study::Part>,
        /// Output folder of the figures and `summary.md`.
        out: PathBuf,
        /// Seeds A..=B of the ensemble part (`--seeds A-B`); `None` = the default 1-50.
        seeds: Option<(u64, u64)>,
        /// Parameter overrides (`--set NAME=VALUE`), in order.
        sets: Vec<(String, String)>,
        /// A user's structure (`--structure FILE`) for the parts that take one.
        structure: Option<String>,
    },
}

/// Default output folder of `harness study`.
pub const STUDY_OUT: &str = "docs/figures";

fn parse_study<I: Iterator<Item = String>>(mut args: I) -> Result<Command, String> {
    use agglomerate_tools::study::Part;
    let mut parts = Vec::new();
    let mut out = PathBuf::from(STUDY_OUT);
    let mut seeds = None;
    let mut sets = Vec::new();
    let mut structure = None;
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "all" => parts.extend(Part::ALL),
            "--set" => {
                let v = args.next().ok_or("--set needs a value (NAME=VALUE)")?;
                let (name, value) = v
                    .split_once('=')
                    .ok_or_else(|| format!("--set `{v}`: expected NAME=VALUE"))?;
                sets.push((name.to_string(), value.to_string()));
            }
            "--seeds" => {
                let v = args.next().ok_or("--seeds needs a value (A-B)")?;
                let range = v
                    .split_once('-')
                    .and_then(|(a, b)| Some((a.parse::<u64>().ok()?, b.parse::<u64>().ok()?)))
                    .filter(|(a, b)| a <= b)
                    .ok_or_else(|| format!("--seeds `{v}`: expected A-B with integers A <= B"))?;
                seeds = Some(range);
            }
            "--structure" => {
                structure = Some(args.next().ok_or("--structure needs a value (FILE)")?)
            }
            "--out" => out = PathBuf::from(args.next().ok_or("--out needs a value (DIR)")?),
            "-h" | "--help" => return Ok(Command::Help),
            name => parts.push(Part::parse(name).ok_or_else(|| {
                format!("unknown study part `{name}`: expected compression, rate, calibration, breakage, ensemble, sensitivity or all")
            })?),
        }
    }
    if parts.is_empty() {
        parts.extend(Part::ALL);
    }
    Ok(Command::Study {
        parts,
        out,
        seeds,
        sets,
        structure,
    })
}

impl Options {
    /// The structure name used for the default CSV file name: the file stem of a path, or the
    /// built-in name; `cubic_tetrahedral` (the FMU's default) when none was given.
    pub fn structure_label(&self) -> String {
        match &self.structure {
            None => "cubic_tetrahedral".to_owned(),
            Some(s) => std::path::Path::new(s)
                .file_stem()
                .and_then(|stem| stem.to_str())
                .filter(|stem| !stem.is_empty())
                .unwrap_or(s)
                .to_owned(),
        }
    }

    /// The CSV path: `--csv` or `target/harness/<structure>.csv`.
    pub fn csv_path(&self) -> PathBuf {
        self.csv.clone().unwrap_or_else(|| {
            PathBuf::from("target/harness").join(format!("{}.csv", self.structure_label()))
        })
    }

    /// End time of the run (s): final displacement / speed.
    pub fn stop_time_s(&self) -> f64 {
        self.final_displacement_m / self.speed_m_per_s
    }
}

fn parse_positive(option: &str, text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!(
            "{option} expects a finite number > 0, got `{text}`"
        )),
    }
}

/// Parses the arguments (without the program name).
pub fn parse<I: IntoIterator<Item = String>>(args: I) -> Result<Command, String> {
    let mut opts = Options::default();
    let mut args = args.into_iter().peekable();
    if args.peek().map(String::as_str) == Some("study") {
        args.next();
        return parse_study(args);
    }
    while let Some(arg) = args.next() {
        // Accept both `--name value` and `--name=value`.
        let (name, inline) = match arg.split_once('=') {
            Some((n, v)) if n.starts_with("--") => (n.to_owned(), Some(v.to_owned())),
            _ => (arg.clone(), None),
        };
        let mut value = |what: &str| -> Result<String, String> {
            inline
                .clone()
                .or_else(|| args.next())
                .ok_or_else(|| format!("{name} needs a value ({what})"))
        };
        match name.as_str() {
            "-h" | "--help" => return Ok(Command::Help),
            "--quiet" => opts.quiet = true,
            "--verbose" => opts.verbose = true,
            "--fmu" => opts.fmu = PathBuf::from(value("PATH")?),
            "--structure" => opts.structure = Some(value("NAME")?),
            "--final-displacement" => {
                opts.final_displacement_m = parse_positive(&name, &value("M")?)?
            }
            "--speed" => opts.speed_m_per_s = parse_positive(&name, &value("M_PER_S")?)?,
            "--step" => opts.step_s = parse_positive(&name, &value("S")?)?,
            "--csv" => opts.csv = Some(PathBuf::from(value("PATH")?)),
            "--set" => {
                let pair = value("NAME=VALUE")?;
                let (var, val) = pair
                    .split_once('=')
                    .filter(|(var, _)| !var.is_empty())
                    .ok_or_else(|| format!("--set expects NAME=VALUE, got `{pair}`"))?;
                if var == STRUCTURE_PARAMETER {
                    opts.structure = Some(val.to_owned());
                } else {
                    opts.sets.push((var.to_owned(), val.to_owned()));
                }
            }
            _ => return Err(format!("unknown argument `{arg}`")),
        }
    }
    Ok(Command::Run(opts))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(args: &[&str]) -> Options {
        match parse(args.iter().map(|s| s.to_string())).unwrap() {
            Command::Run(o) => o,
            other => panic!("unexpected {other:?}"),
        }
    }

    #[test]
    fn study_subcommand() {
        use agglomerate_tools::study::Part;
        let parse_args = |a: &[&str]| parse(a.iter().map(|s| s.to_string()));
        assert_eq!(
            parse_args(&["study"]).unwrap(),
            Command::Study {
                parts: Part::ALL.to_vec(),
                out: PathBuf::from(STUDY_OUT),
                seeds: None,
                sets: vec![],
                structure: None
            }
        );
        assert_eq!(
            parse_args(&["study", "rate", "breakage", "--out", "/tmp/x"]).unwrap(),
            Command::Study {
                parts: vec![Part::Rate, Part::Breakage],
                out: PathBuf::from("/tmp/x"),
                seeds: None,
                sets: vec![],
                structure: None
            }
        );
        assert_eq!(
            parse_args(&[
                "study",
                "ensemble",
                "--seeds",
                "3-7",
                "--set",
                "platen_friction=0.1"
            ])
            .unwrap(),
            Command::Study {
                parts: vec![Part::Ensemble],
                out: PathBuf::from(STUDY_OUT),
                seeds: Some((3, 7)),
                sets: vec![("platen_friction".into(), "0.1".into())],
                structure: None
            }
        );
        assert_eq!(
            parse_args(&["study", "rate", "--structure", "my/agg.csv"]).unwrap(),
            Command::Study {
                parts: vec![Part::Rate],
                out: PathBuf::from(STUDY_OUT),
                seeds: None,
                sets: vec![],
                structure: Some("my/agg.csv".into())
            }
        );
        assert!(parse_args(&["study", "--seeds", "7-3"])
            .unwrap_err()
            .contains("7-3"));
        assert!(parse_args(&["study", "nonsense"])
            .unwrap_err()
            .contains("nonsense"));
    }

    #[test]
    fn defaults_match_the_documented_ones() {
        let o = run(&[]);
        assert_eq!(o, Options::default());
        assert_eq!(o.stop_time_s(), 0.5);
        assert_eq!(
            o.csv_path(),
            PathBuf::from("target/harness/cubic_tetrahedral.csv")
        );
    }

    #[test]
    fn options_with_separate_and_inline_values() {
        let o = run(&[
            "--structure",
            "doublet",
            "--final-displacement=2.5e-4",
            "--speed",
            "2e-3",
            "--step",
            "5e-4",
            "--set",
            "bond_youngs_modulus=1e8",
            "--set=seed=3",
            "--quiet",
        ]);
        assert_eq!(o.structure.as_deref(), Some("doublet"));
        assert_eq!(o.final_displacement_m, 2.5e-4);
        assert_eq!(o.step_s, 5e-4);
        assert_eq!(
            o.sets,
            vec![
                ("bond_youngs_modulus".to_owned(), "1e8".to_owned()),
                ("seed".to_owned(), "3".to_owned())
            ]
        );
        assert!(o.quiet);
        assert_eq!(o.csv_path(), PathBuf::from("target/harness/doublet.csv"));
    }

    #[test]
    fn set_structure_is_the_structure_option() {
        let o = run(&["--set", "structure=/data/my agglomerate.csv"]);
        assert_eq!(o.structure.as_deref(), Some("/data/my agglomerate.csv"));
        assert_eq!(o.structure_label(), "my agglomerate");
    }

    #[test]
    fn bad_arguments_are_refused() {
        let err = |args: &[&str]| parse(args.iter().map(|s| s.to_string())).unwrap_err();
        assert!(err(&["--speed", "0"]).contains("--speed"));
        assert!(err(&["--step", "nan"]).contains("--step"));
        assert!(err(&["--set", "novalue"]).contains("NAME=VALUE"));
        assert!(err(&["--csv"]).contains("needs a value"));
        assert!(err(&["--bogus"]).contains("unknown argument"));
    }
}
