//! Seeded random testing (issue 4, item 9); every case is reproducible from its seed.
//!
//! - `structure_parser_never_panics`: 20 000 inputs to the structure CSV parser (random
//!   bytes, random strings over the tokens of the format, mutations of valid files), each
//!   followed, when it parses, by the checks the FMU runs next (overlap, bond list); a few
//!   hundred are written to files and loaded as the FMU loads them. No input may panic, and
//!   every parse error must name the file and a line that exists.
//! - `random_call_sequences_never_panic`: 2 000 sequences of 30 random FMI calls with random
//!   arguments (NaN, infinities, NULL arrays, unknown value references, bogus FMU state
//!   handles and buffers, calls in any order) on a doublet instance through the exported C
//!   functions. Every status must be one of OK / Warning / Discard / Error / Fatal, no call
//!   may panic (a caught panic is logged as "internal error (panic)" and counts as a
//!   failure), and after every successful fmi2DoStep all outputs must be finite.
//!
//! `AGGLO_FUZZ_SCALE` (a factor, default 1) scales the case counts for longer local runs.
#![allow(clippy::undocumented_unsafe_blocks)] // the `unsafe` blocks call the exported
                                              // functions on a live instance with arrays of the announced length, or NULL on purpose

mod fmi_common;

use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::ptr::{null, null_mut};

use agglomerate_fmu::fmi::c_types::fmi2FMUstate;
use agglomerate_fmu::fmi::exports::*;
use agglomerate_fmu::fmi::variables::{VarType, VARIABLES};
use agglomerate_fmu::model::Params;
use agglomerate_fmu::structure::{
    cubic_tetrahedral, doublet, parse_structure_csv, write_structure_csv, StructureError,
    StructureKind,
};
use fmi_common::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn scale() -> usize {
    std::env::var("AGGLO_FUZZ_SCALE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1)
}

// ------------------------------------------------------------------------------------------
// The structure file parser
// ------------------------------------------------------------------------------------------

const TOKENS: &[&str] = &[
    "0",
    "1",
    "2",
    "9",
    ".",
    "e",
    "E",
    "-",
    "+",
    ",",
    ",",
    ",",
    "\n",
    "\n",
    "\r\n",
    "#",
    " ",
    "\t",
    "bond",
    "BOND",
    "x",
    "y",
    "z",
    "radius",
    "nan",
    "inf",
    "-inf",
    "1e308",
    "1e-320",
    "2e-3",
    "4.25e-3",
    "-2.125e-3",
    "0x10",
    "é",
    "\u{0}",
    "\u{feff}",
    "18446744073709551616",
    "99999999999",
    ",,",
    "x,y,z",
    "x,y,z,radius",
];

fn random_tokens(rng: &mut ChaCha8Rng) -> String {
    let n = rng.random_range(0..400);
    (0..n)
        .map(|_| TOKENS[rng.random_range(0..TOKENS.len())])
        .collect()
}

fn random_bytes(rng: &mut ChaCha8Rng) -> Vec<u8> {
    let n = rng.random_range(0..3000);
    (0..n).map(|_| rng.random::<u8>()).collect()
}

fn mutate(rng: &mut ChaCha8Rng, valid: &str) -> String {
    let mut bytes = valid.as_bytes().to_vec();
    let max_mutations = if rng.random_range(0..2) == 0 { 3 } else { 12 };
    for _ in 0..rng.random_range(1..max_mutations) {
        if bytes.is_empty() {
            break;
        }
        let at = rng.random_range(0..bytes.len());
        match rng.random_range(0..7) {
            0 => bytes[at] = rng.random::<u8>(),
            1 => bytes[at] = b"0123456789.,e-+#\n x"[rng.random_range(0..19)],
            2 => {
                let end = (at + rng.random_range(1..200)).min(bytes.len());
                bytes.drain(at..end);
            }
            3 => {
                let token = TOKENS[rng.random_range(0..TOKENS.len())];
                bytes.splice(at..at, token.bytes());
            }
            4 => {
                // Duplicate a line (overlapping particles, duplicate bonds).
                let text = String::from_utf8_lossy(&bytes).into_owned();
                let lines: Vec<&str> = text.lines().collect();
                let k = rng.random_range(0..lines.len().max(1));
                let mut out: Vec<&str> = lines.clone();
                if let Some(l) = lines.get(k) {
                    out.insert(k, l);
                }
                bytes = out.join("\n").into_bytes();
            }
            5 => {
                let text = String::from_utf8_lossy(&bytes).into_owned();
                let mut lines: Vec<&str> = text.lines().collect();
                if lines.len() > 1 {
                    let (a, b) = (
                        rng.random_range(0..lines.len()),
                        rng.random_range(0..lines.len()),
                    );
                    lines.swap(a, b);
                }
                bytes = lines.join("\n").into_bytes();
            }
            _ => bytes.truncate(at),
        }
    }
    String::from_utf8_lossy(&bytes).into_owned()
}

/// Parses `text` (never allowed to panic) and, if it parses, runs the checks `World::new`
/// runs next. `Err(())` = something panicked.
fn parse_and_check(text: &str) -> Result<Result<(), StructureError>, ()> {
    let parsed = catch_unwind(AssertUnwindSafe(|| {
        parse_structure_csv(text, "fuzz.csv", 2e-3)
    }))
    .map_err(|_| ())?;
    let s = match parsed {
        Ok(s) => s,
        Err(e) => return Ok(Err(e)),
    };
    // The random inputs have at most a few thousand rows, so the pair searches stay small.
    catch_unwind(AssertUnwindSafe(|| -> Result<(), StructureError> {
        s.check_no_overlap()?;
        s.bond_pairs(0.0)?;
        Ok(())
    }))
    .map_err(|_| ())
}

#[test]
fn structure_parser_never_panics() {
    let params = Params::default();
    let cubic = cubic_tetrahedral(2e-3);
    let valid = [
        write_structure_csv(&cubic, None),
        write_structure_csv(&cubic, Some(&cubic.bond_pairs(0.0).unwrap())),
        write_structure_csv(&doublet(2e-3, 0.25e-3), Some(&[(0, 1)])),
        "# header\nx,y,z\n0,0,-2.1e-3\n0,0,2.1e-3\n".to_string(),
    ];
    for v in &valid {
        parse_and_check(v)
            .unwrap()
            .expect("the valid files are valid");
    }
    let n = 20_000 * scale();
    let (mut ok, mut parse_errors, mut other_errors, mut panics) = (0, 0, 0, Vec::new());
    let t0 = std::time::Instant::now();
    for case in 0..n as u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(case);
        let text = match case % 4 {
            0 => String::from_utf8_lossy(&random_bytes(&mut rng)).into_owned(),
            1 => random_tokens(&mut rng),
            _ => {
                let k = rng.random_range(0..valid.len());
                mutate(&mut rng, &valid[k])
            }
        };
        match parse_and_check(&text) {
            Ok(Ok(())) => ok += 1,
            Ok(Err(StructureError::Parse { path, line, .. })) => {
                assert_eq!(path, "fuzz.csv");
                assert!(
                    line >= 1 && line <= text.lines().count().max(1),
                    "case {case}: line {line} of {} lines",
                    text.lines().count()
                );
                parse_errors += 1;
            }
            Ok(Err(_)) => other_errors += 1,
            Err(()) => {
                eprintln!("case {case} panicked on {text:?}");
                panics.push(case)
            }
        }
    }
    // The same through files, as the FMU loads them (raw bytes: also non-UTF-8 input).
    let dir = temp_dir("fuzz_files");
    let files = 300 * scale();
    for case in 0..files as u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(1_000_000 + case);
        let bytes = if case % 2 == 0 {
            random_bytes(&mut rng)
        } else {
            let mut b = mutate(&mut rng, &valid[0]).into_bytes();
            b.push(rng.random::<u8>());
            b
        };
        let path = dir.join(format!("case_{case}.csv"));
        std::fs::write(&path, &bytes).unwrap();
        let kind = StructureKind::parse(path_str(&path), None).unwrap();
        let result = catch_unwind(AssertUnwindSafe(|| kind.build(&params)));
        match result {
            Ok(Err(StructureError::Parse { path: p, .. })) => {
                assert_eq!(p, path_str(&path), "the error names the file");
            }
            Ok(_) => {}
            Err(_) => panics.push(1_000_000 + case),
        }
    }
    std::fs::remove_dir_all(&dir).ok();
    eprintln!(
        "structure parser: {n} strings ({ok} valid, {parse_errors} parse errors, \
         {other_errors} other errors) and {files} files in {:.1} s; panics: {panics:?}",
        t0.elapsed().as_secs_f64()
    );
    assert!(panics.is_empty(), "cases that panicked: {panics:?}");
    assert!(ok > 0 && parse_errors > 0 && other_errors > 0);
}

// ------------------------------------------------------------------------------------------
// Random FMI call sequences
// ------------------------------------------------------------------------------------------

const NASTY_REALS: &[f64] = &[
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    -1.0,
    0.0,
    -0.0,
    1.0,
    1e300,
    -1e300,
    1e-300,
    f64::MIN_POSITIVE,
    5e-324,
];

fn nasty_or_near(rng: &mut ChaCha8Rng, typical: f64) -> f64 {
    if rng.random_range(0..3) == 0 {
        NASTY_REALS[rng.random_range(0..NASTY_REALS.len())]
    } else {
        typical * rng.random_range(0.5..2.0)
    }
}

/// The phase of the state machine the sequence believes it is in (from the statuses it
/// saw); used only to bias the random choice towards calls that make progress.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Instantiated,
    Initialization,
    Stepping,
    Other,
}

/// The state of one random sequence: the instance, the FMU states it has, the buffers.
struct Session {
    fmu: Fmu,
    states: Vec<fmi2FMUstate>,
    buffers: Vec<Vec<u8>>,
    dir: std::path::PathBuf,
    time: f64,
    phase: Phase,
}

/// A call that moves the sequence on in its phase (so that the random calls also meet an
/// initialized, stepping instance often).
fn progress_call(rng: &mut ChaCha8Rng, s: &mut Session) -> Option<(&'static str, Status)> {
    let fmu = &s.fmu;
    match s.phase {
        Phase::Instantiated => {
            let status = fmu.enter_init();
            if status == OK {
                s.phase = Phase::Initialization;
            }
            Some(("fmi2EnterInitializationMode", status))
        }
        Phase::Initialization => {
            let status = fmu.exit_init();
            if status == OK {
                s.phase = Phase::Stepping;
            }
            Some(("fmi2ExitInitializationMode", status))
        }
        Phase::Stepping => {
            let h = [1e-3, 5e-4, 2e-3][rng.random_range(0..3)];
            fmu.set_real(
                &[vr("platen_displacement")],
                &[2e-3 * (s.time + h).max(0.0)],
            );
            let status = fmu.do_step(s.time, h);
            if status == OK {
                s.time += h;
                check_finite_outputs(fmu);
            }
            Some(("fmi2DoStep", status))
        }
        Phase::Other => None,
    }
}

/// After a successful step every output is finite (issue 4, item 3).
fn check_finite_outputs(fmu: &Fmu) {
    let (reals_out, _) = output_vrs();
    let (st, values) = fmu.get_real(&reals_out);
    assert_eq!(st, OK);
    assert!(
        values.iter().all(|x| x.is_finite()),
        "non-finite output after an OK step: {values:?}"
    );
}

/// One random call; returns (function name, status).
fn random_call(rng: &mut ChaCha8Rng, s: &mut Session) -> (&'static str, Status) {
    if rng.random_range(0..2) == 0 {
        if let Some(r) = progress_call(rng, s) {
            return r;
        }
    }
    let fmu = &s.fmu;
    let reals: Vec<u32> = VARIABLES
        .iter()
        .filter(|v| v.var_type == VarType::Real)
        .map(|v| v.value_reference)
        .collect();
    let ints: Vec<u32> = VARIABLES
        .iter()
        .filter(|v| v.var_type == VarType::Integer)
        .map(|v| v.value_reference)
        .collect();
    let any_vr = |rng: &mut ChaCha8Rng, typed: &[u32]| -> u32 {
        match rng.random_range(0..10) {
            0 => rng.random::<u32>(),
            1 => VARIABLES[rng.random_range(0..VARIABLES.len())].value_reference,
            _ => typed[rng.random_range(0..typed.len())],
        }
    };
    let u = vr("platen_displacement");
    let h_choices = [
        1e-3,
        1e-3,
        1e-3,
        2.5e-4,
        5e-3,
        0.0,
        -1e-3,
        f64::NAN,
        f64::INFINITY,
        1e300,
        1e-300,
        5e-324,
    ];
    match rng.random_range(0..24) {
        0 => {
            let start = [0.0, 0.0, 1.0, -1.0, f64::NAN][rng.random_range(0..5)];
            let stop = [0.01, 1.0, 0.0, f64::NAN, 1e300, -1.0][rng.random_range(0..6)];
            let status = unsafe {
                fmi2SetupExperiment(
                    fmu.c,
                    rng.random_range(0..2),
                    nasty_or_near(rng, 1e-6),
                    start,
                    rng.random_range(0..2),
                    stop,
                )
            };
            if status == OK {
                s.time = start;
            }
            ("fmi2SetupExperiment", status)
        }
        1 => ("fmi2EnterInitializationMode", fmu.enter_init()),
        2 => ("fmi2ExitInitializationMode", fmu.exit_init()),
        3 => {
            let status = fmu.terminate();
            if status == OK {
                s.phase = Phase::Other;
            }
            ("fmi2Terminate", status)
        }
        4 => {
            let status = fmu.reset();
            s.time = 0.0;
            if status == OK {
                s.phase = Phase::Instantiated;
            }
            // Mostly back to the doublet, to keep the sequences short to run.
            if rng.random_range(0..20) > 0 {
                fmu.set_string(&[vr("structure")], &["doublet"]);
            }
            ("fmi2Reset", status)
        }
        5 => {
            // Random Real variables (parameters, outputs, unknown) with random values.
            let n = rng.random_range(1..4);
            let vrs: Vec<u32> = (0..n).map(|_| any_vr(rng, &reals)).collect();
            let values: Vec<f64> = vrs
                .iter()
                .map(|&r| {
                    let typical = VARIABLES
                        .iter()
                        .find(|v| v.value_reference == r)
                        .and_then(|v| match v.start() {
                            Some(agglomerate_fmu::fmi::variables::StartValue::Real(x)) => Some(x),
                            _ => None,
                        })
                        .unwrap_or(1e-3);
                    nasty_or_near(rng, if typical == 0.0 { 1e-4 } else { typical })
                })
                .collect();
            let status = fmu.set_real(&vrs, &values);
            ("fmi2SetReal", status)
        }
        6 | 7 => {
            // The input: a ramp, a jump, or garbage.
            let value = match rng.random_range(0..6) {
                0 => NASTY_REALS[rng.random_range(0..NASTY_REALS.len())],
                1 => rng.random_range(0.0..1e-2),
                _ => 2e-3 * (s.time + 1e-3).max(0.0),
            };
            ("fmi2SetReal", fmu.set_real(&[u], &[value]))
        }
        8 => {
            let n = rng.random_range(1..3);
            let vrs: Vec<u32> = (0..n).map(|_| any_vr(rng, &ints)).collect();
            let values: Vec<i32> = vrs
                .iter()
                .map(|_| [-1, 0, 1, 2, 7, 5000, i32::MAX, i32::MIN][rng.random_range(0..8)])
                .collect();
            ("fmi2SetInteger", fmu.set_integer(&vrs, &values))
        }
        9 => {
            let dir = path_str(&s.dir).to_string();
            let status = match rng.random_range(0..5) {
                0 => {
                    let value = [
                        "doublet",
                        "doublet",
                        "cube",
                        "",
                        "missing.csv",
                        "/dev/null",
                        "/",
                        "a/../../b.csv",
                        "\u{1F600}",
                    ][rng.random_range(0..9)];
                    fmu.set_string(&[vr("structure")], &[value])
                }
                1 => fmu.set_string(&[vr("vtk_output_dir")], &[&dir]),
                2 => {
                    // Bond tables only together with the temporary folder (never the cwd).
                    let csv = ["", "1e-5,2e-5", "abc", "nan", "-1", "0", "1e-4, 1e-6"]
                        [rng.random_range(0..7)];
                    fmu.set_string(
                        &[vr("vtk_output_dir"), vr("bond_csv_displacements")],
                        &[&dir, csv],
                    )
                }
                3 => {
                    // Any variable but the export folders (which would write into the cwd).
                    let mut target = any_vr(rng, &ints);
                    if target == vr("vtk_output_dir") || target == vr("bond_csv_displacements") {
                        target = vr("structure");
                    }
                    fmu.set_string(&[target], &["x"])
                }
                _ => unsafe { fmi2SetString(fmu.c, null(), rng.random_range(0..3), null()) },
            };
            ("fmi2SetString", status)
        }
        10 => {
            let n = rng.random_range(0..4);
            let vrs: Vec<u32> = (0..n).map(|_| any_vr(rng, &reals)).collect();
            ("fmi2GetReal", fmu.get_real(&vrs).0)
        }
        11 => {
            let n = rng.random_range(0..4);
            let vrs: Vec<u32> = (0..n).map(|_| any_vr(rng, &ints)).collect();
            ("fmi2GetInteger", fmu.get_integer(&vrs).0)
        }
        12 => {
            let strings = [vr("structure"), vr("vtk_output_dir"), rng.random::<u32>()];
            let n = rng.random_range(0..3);
            ("fmi2GetString", fmu.get_string(&strings[..n]).0)
        }
        13..=16 => {
            let h = h_choices[rng.random_range(0..h_choices.len())];
            let t = match rng.random_range(0..8) {
                0 => f64::NAN,
                1 => s.time + 1e-3,
                2 => 0.0,
                _ => s.time,
            };
            let status = fmu.do_step(t, h);
            if status == OK {
                s.time = t + h;
                check_finite_outputs(fmu);
            } else if status == ERROR && fmu.last_message().contains("Error state") {
                s.phase = Phase::Other;
            }
            ("fmi2DoStep", status)
        }
        17 => {
            let (status, h) = fmu.get_state();
            if status == OK {
                s.states.push(h);
            }
            ("fmi2GetFMUstate", status)
        }
        18 => {
            let h = pick_state(rng, &s.states);
            let status = fmu.set_state(h);
            if status == OK {
                // Which state the snapshot was in is not tracked: a stepping one answers
                // fmi2GetRealStatus; otherwise leave the phase to the random calls.
                let (st, t) = fmu.last_successful_time();
                if st == OK {
                    s.time = t;
                    s.phase = Phase::Stepping;
                } else {
                    s.phase = Phase::Other;
                }
                fmu.clear_logs();
            }
            ("fmi2SetFMUstate", status)
        }
        19 => {
            let k = rng.random_range(0..s.states.len().max(1));
            let h = pick_state(rng, &s.states);
            let status = fmu.free_state(h);
            if status == OK && k < s.states.len() && s.states[k] == h {
                s.states.remove(k);
            }
            s.states.retain(|&x| x != h || status != OK);
            ("fmi2FreeFMUstate", status)
        }
        20 => {
            let h = pick_state(rng, &s.states);
            let (status, bytes) = fmu.serialize(h);
            if status == OK {
                s.buffers.push(bytes);
            }
            ("fmi2SerializeFMUstate", status)
        }
        21 => {
            let mut bytes = if s.buffers.is_empty() || rng.random_range(0..4) == 0 {
                (0..rng.random_range(0..200))
                    .map(|_| rng.random::<u8>())
                    .collect()
            } else {
                s.buffers[rng.random_range(0..s.buffers.len())].clone()
            };
            match rng.random_range(0..4) {
                0 if !bytes.is_empty() => {
                    let at = rng.random_range(0..bytes.len());
                    bytes[at] ^= 1 << rng.random_range(0..8);
                }
                1 => bytes.truncate(rng.random_range(0..bytes.len().max(1))),
                _ => {}
            }
            let (status, h) = fmu.deserialize(&bytes);
            if status == OK {
                s.states.push(h);
            }
            ("fmi2DeSerializeFMUstate", status)
        }
        22 => {
            let order = [1, 2, 0, 3, -1][rng.random_range(0..5)];
            let value = nasty_or_near(rng, 2e-3);
            let vr_ = any_vr(rng, &reals);
            let status = unsafe { fmi2SetRealInputDerivatives(fmu.c, &vr_, 1, &order, &value) };
            ("fmi2SetRealInputDerivatives", status)
        }
        _ => {
            let kind = rng.random_range(0..6);
            let mut st = OK;
            let mut x = 0.0;
            let mut i = 0;
            let mut sp = null();
            let cats = [c"logEvents".as_ptr(), c"logAll".as_ptr(), c"bogus".as_ptr()];
            unsafe {
                match rng.random_range(0..9) {
                    0 => ("fmi2GetStatus", fmi2GetStatus(fmu.c, kind, &mut st)),
                    1 => ("fmi2GetRealStatus", fmi2GetRealStatus(fmu.c, kind, &mut x)),
                    2 => (
                        "fmi2GetIntegerStatus",
                        fmi2GetIntegerStatus(fmu.c, kind, &mut i),
                    ),
                    3 => (
                        "fmi2GetBooleanStatus",
                        fmi2GetBooleanStatus(fmu.c, kind, &mut i),
                    ),
                    4 => (
                        "fmi2GetStringStatus",
                        fmi2GetStringStatus(fmu.c, kind, &mut sp),
                    ),
                    5 => ("fmi2CancelStep", fmi2CancelStep(fmu.c)),
                    6 => (
                        "fmi2SetDebugLogging",
                        fmi2SetDebugLogging(
                            fmu.c,
                            rng.random_range(0..2),
                            rng.random_range(0..4),
                            cats.as_ptr(),
                        ),
                    ),
                    7 => (
                        "fmi2GetDirectionalDerivative",
                        fmi2GetDirectionalDerivative(fmu.c, &u, 1, &u, 1, &1.0, &mut x),
                    ),
                    _ => (
                        "fmi2GetRealOutputDerivatives",
                        fmi2GetRealOutputDerivatives(fmu.c, &u, 1, &1, &mut x),
                    ),
                }
            }
        }
    }
}

fn pick_state(rng: &mut ChaCha8Rng, states: &[fmi2FMUstate]) -> fmi2FMUstate {
    if states.is_empty() || rng.random_range(0..5) == 0 {
        [
            null_mut(),
            0x1234 as fmi2FMUstate,
            usize::MAX as fmi2FMUstate,
        ][rng.random_range(0..3)]
    } else {
        states[rng.random_range(0..states.len())]
    }
}

#[test]
fn random_call_sequences_never_panic() {
    let sequences = 2_000 * scale();
    let calls_per_sequence = 30;
    let t0 = std::time::Instant::now();
    let mut histogram: BTreeMap<(&str, Status), usize> = BTreeMap::new();
    let mut by_status = [0usize; 5];
    let dir = temp_dir("fuzz_calls");
    let trace: Option<u64> = std::env::var("AGGLO_FUZZ_TRACE")
        .ok()
        .and_then(|s| s.parse().ok());
    let mut panics: Vec<String> = Vec::new();
    for seq in 0..sequences as u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seq);
        let fmu = Fmu::new(rng.random_range(0..2) == 1);
        if rng.random_range(0..50) > 0 {
            fmu.set_string(&[vr("structure")], &["doublet"]);
        }
        let mut session = Session {
            fmu,
            states: Vec::new(),
            buffers: Vec::new(),
            dir: dir.join(format!("seq_{seq}")),
            time: 0.0,
            phase: Phase::Instantiated,
        };
        for call in 0..calls_per_sequence {
            let (name, status) = random_call(&mut rng, &mut session);
            assert!(
                status <= FATAL,
                "sequence {seq}, call {call}: {name} returned {status}"
            );
            by_status[status as usize] += 1;
            *histogram.entry((name, status)).or_default() += 1;
            if trace == Some(seq) {
                eprintln!("call {call}: {name} -> {status}: {:?}", session.fmu.logs());
            }
            for m in session
                .fmu
                .logs()
                .iter()
                .filter(|m| m.2.contains("(panic)"))
            {
                panics.push(format!("sequence {seq}, call {call} ({name}): {}", m.2));
            }
            session.fmu.clear_logs();
        }
        drop(session);
        std::fs::remove_dir_all(dir.join(format!("seq_{seq}"))).ok();
    }
    std::fs::remove_dir_all(&dir).ok();
    eprintln!(
        "random FMI calls: {sequences} sequences x {calls_per_sequence} calls in {:.1} s; \
         OK {}, Warning {}, Discard {}, Error {}, Fatal {}",
        t0.elapsed().as_secs_f64(),
        by_status[0],
        by_status[1],
        by_status[2],
        by_status[3],
        by_status[4]
    );
    for ((name, status), n) in &histogram {
        eprintln!("  {name:32} status {status}: {n}");
    }
    assert!(
        panics.is_empty(),
        "{} calls panicked (caught): {panics:#?}",
        panics.len()
    );
    let ok_steps = histogram.get(&("fmi2DoStep", OK)).copied().unwrap_or(0);
    assert!(
        ok_steps > 1000,
        "only {ok_steps} successful steps: the fuzz is too shallow"
    );
    assert_eq!(by_status[4], 0, "no call may end in fmi2Fatal");
}

/// Pair searches over coordinates far beyond the cell size, and absurd scales, give
/// clean results or errors, never an integer overflow in the cell grids.
#[test]
fn pair_searches_survive_absurd_scales() {
    let far = parse_structure_csv("0,0,-2.1e-3\n0,0,2.1e23\n", "far.csv", 2e-3).unwrap();
    assert_eq!(far.check_no_overlap(), Ok(()));
    // No bond reaches the far particle: a structure without bonds (accepted with a warning)...
    // or one bond with an explicit list, which then simulates (the neighbour grid spans 1e26
    // cells).
    assert_eq!(far.bond_pairs(0.0), Ok(vec![]));
    let mut far_bonded = far.clone();
    far_bonded.bonds = Some(vec![(0, 1)]);
    let mut w = agglomerate_fmu::model::World::new(&Params::default(), &far_bonded).unwrap();
    w.advance(
        1e-4,
        &agglomerate_fmu::model::PlatenPath::LinearTo {
            displacement_m: 0.0,
        },
    )
    .unwrap();
    // Absurdly small particles are refused by the parameter check, naming the parameter.
    let tiny = doublet(1e-300, 0.25e-3);
    let e = agglomerate_fmu::model::World::new(
        &Params {
            particle_radius_m: 1e-300,
            ..Params::default()
        },
        &tiny,
    )
    .unwrap_err();
    assert!(e.to_string().contains("particle_radius"), "{e}");
    // Many coincident particles: the overlap check stops at the first pair.
    let same = parse_structure_csv(&"0,0,0\n".repeat(200_000), "same.csv", 2e-3).unwrap();
    let t0 = std::time::Instant::now();
    assert!(matches!(
        same.check_no_overlap(),
        Err(StructureError::Overlap { i: 0, j: 1, .. })
    ));
    assert!(t0.elapsed().as_secs_f64() < 30.0);
}
