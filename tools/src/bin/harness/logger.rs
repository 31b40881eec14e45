//! Prints the FMU's log messages on stderr.
//!
//! The `fmi` crate passes its own `fmi2CallbackLogger` to `fmi2Instantiate`; that callback
//! formats the message and forwards it to the `log` facade with module path `logger`, the
//! instance name as target and a level from the status (OK = Info, Warning = Warn,
//! Discard = Trace, Error and Fatal = Error). This module is the `log` implementation that
//! prints those records.

use std::sync::atomic::{AtomicBool, Ordering};

use agglomerate_fmu::fmi::instance::SOLVER_SWITCH_PREFIX;
use log::{Level, LevelFilter, Log, Metadata, Record};

/// Module path the `fmi-sys` callback gives to records that come from the FMU.
const FMU_RECORD_MODULE: &str = "logger";

struct StderrLogger {
    verbose: AtomicBool,
}

static LOGGER: StderrLogger = StderrLogger {
    verbose: AtomicBool::new(false),
};

impl Log for StderrLogger {
    fn enabled(&self, _: &Metadata) -> bool {
        true
    }

    fn log(&self, record: &Record) {
        let verbose = self.verbose.load(Ordering::Relaxed);
        if record.module_path() == Some(FMU_RECORD_MODULE) {
            // Errors, warnings and discards always; the FMU's info messages with --verbose,
            // except the switch from quasi_static to explicit (fmi2OK in the FMU's warning
            // category, which the `fmi` crate does not pass on), shown like a warning.
            let switch = record.args().to_string().starts_with(SOLVER_SWITCH_PREFIX);
            let status = match record.level() {
                Level::Error => "error",
                Level::Warn => "warning",
                Level::Trace => "discard",
                Level::Info if switch => "info",
                Level::Info | Level::Debug if verbose => "info",
                Level::Info | Level::Debug => return,
            };
            eprintln!("[FMU {status}] {}", record.args());
        } else if verbose || record.level() <= Level::Warn {
            // The importer's own messages (the `fmi` crate).
            eprintln!("[{} {}] {}", record.target(), record.level(), record.args());
        }
    }

    fn flush(&self) {}
}

/// Installs the logger once; `verbose` also prints informational messages.
pub fn install(verbose: bool) {
    LOGGER.verbose.store(verbose, Ordering::Relaxed);
    if log::set_logger(&LOGGER).is_ok() {
        log::set_max_level(LevelFilter::Trace);
    }
}
