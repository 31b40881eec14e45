//! Shared by the `tests/fmi_*.rs` integration tests: one FMU instance driven through the
//! exported `extern "C"` functions of the library (as a C importer would), with a logger
//! callback that records every message.
#![allow(dead_code)]

use std::ffi::{c_char, c_void, CStr, CString};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use agglomerate_fmu::fmi::c_types::{
    fmi2Byte, fmi2CallbackFunctions, fmi2CallbackLogger, fmi2Component, fmi2FMUstate, fmi2Status,
    fmi2StatusKind_fmi2LastSuccessfulTime, fmi2Status_fmi2Discard, fmi2Status_fmi2Error,
    fmi2Status_fmi2Fatal, fmi2Status_fmi2OK, fmi2Status_fmi2Warning, fmi2String,
    fmi2Type_fmi2CoSimulation,
};
use agglomerate_fmu::fmi::exports::*;
use agglomerate_fmu::fmi::variables::{self, Causality, VarType, VARIABLES};

pub type Status = fmi2Status;
pub const OK: fmi2Status = fmi2Status_fmi2OK;
pub const WARNING: fmi2Status = fmi2Status_fmi2Warning;
pub const DISCARD: fmi2Status = fmi2Status_fmi2Discard;
pub const ERROR: fmi2Status = fmi2Status_fmi2Error;
pub const FATAL: fmi2Status = fmi2Status_fmi2Fatal;

/// Messages received by the logger: (status, category, message).
pub type Log = Mutex<Vec<(fmi2Status, String, String)>>;

/// The logger, without the variadic tail (Rust cannot define C-variadic functions on
/// stable; the FMU never passes variadic arguments and escapes every `%`).
unsafe extern "C" fn record_logger(
    env: *mut c_void,
    _name: fmi2String,
    status: fmi2Status,
    category: fmi2String,
    message: fmi2String,
) {
    // SAFETY: `env` is the boxed `Log` of a live `Fmu` (set in `Fmu::with_uri`); the
    // strings are NUL-terminated and valid during the call (FMI contract).
    unsafe {
        let log = &*(env as *const Log);
        assert!(!category.is_null(), "NULL log category");
        let category = CStr::from_ptr(category).to_string_lossy().into_owned();
        let message = CStr::from_ptr(message).to_string_lossy().into_owned();
        log.lock().unwrap().push((status, category, message));
    }
}

fn logger() -> fmi2CallbackLogger {
    type Fixed = unsafe extern "C" fn(*mut c_void, fmi2String, fmi2Status, fmi2String, fmi2String);
    // SAFETY: the five fixed arguments have the same ABI, and no variadic ones are passed.
    unsafe { std::mem::transmute::<Fixed, fmi2CallbackLogger>(record_logger) }
}

/// Value reference of a variable by name.
pub fn vr(name: &str) -> u32 {
    variables::by_name(name)
        .unwrap_or_else(|| panic!("no variable {name}"))
        .value_reference
}

/// Value references of the Real outputs and of the Integer outputs.
pub fn output_vrs() -> (Vec<u32>, Vec<u32>) {
    let pick = |ty| {
        VARIABLES
            .iter()
            .filter(|v| v.causality == Causality::Output && v.var_type == ty)
            .map(|v| v.value_reference)
            .collect()
    };
    (pick(VarType::Real), pick(VarType::Integer))
}

/// A fresh, unique temporary folder (removed by the caller or left in the temp dir).
pub fn temp_dir(tag: &str) -> PathBuf {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let k = COUNTER.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!(
        "agglo_{tag}_{}_{k}_{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0)
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Every output of the instance, as bits, for bitwise comparisons.
pub type OutputBits = (Vec<u64>, Vec<i32>);

/// One instance behind the C ABI. Freed on drop.
pub struct Fmu {
    pub c: fmi2Component,
    log: Box<Log>,
}

impl Fmu {
    /// `fmi2Instantiate` with the resources folder of the FMU source tree (the built-in
    /// structures do not need it).
    pub fn new(logging_on: bool) -> Fmu {
        Fmu::with_uri("file:///tmp", logging_on)
    }

    pub fn with_uri(uri: &str, logging_on: bool) -> Fmu {
        let log: Box<Log> = Box::default();
        let callbacks = fmi2CallbackFunctions {
            logger: logger(),
            allocateMemory: None,
            freeMemory: None,
            stepFinished: None,
            componentEnvironment: &*log as *const Log as *mut c_void,
        };
        let guid = CString::new(variables::guid()).unwrap();
        let uri = CString::new(uri).unwrap();
        // SAFETY: valid NUL-terminated strings and callback struct during the call; the
        // logger's environment (the boxed log) lives as long as the instance.
        let c = unsafe {
            fmi2Instantiate(
                c"test".as_ptr(),
                fmi2Type_fmi2CoSimulation,
                guid.as_ptr(),
                uri.as_ptr(),
                &callbacks,
                0,
                i32::from(logging_on),
            )
        };
        assert!(!c.is_null(), "fmi2Instantiate failed: {:?}", log.lock());
        Fmu { c, log }
    }

    pub fn logs(&self) -> Vec<(fmi2Status, String, String)> {
        self.log.lock().unwrap().clone()
    }

    pub fn last_message(&self) -> String {
        self.log
            .lock()
            .unwrap()
            .last()
            .map(|m| m.2.clone())
            .unwrap_or_default()
    }

    pub fn clear_logs(&self) {
        self.log.lock().unwrap().clear();
    }

    /// Frees the instance now (`fmi2FreeInstance`); drop does nothing afterwards.
    pub fn free(&mut self) {
        if !self.c.is_null() {
            // SAFETY: `c` is live and not used afterwards (set to NULL).
            unsafe { fmi2FreeInstance(self.c) };
            self.c = std::ptr::null_mut();
        }
    }

    pub fn setup(&self, stop_time: Option<f64>) -> fmi2Status {
        // SAFETY: `c` is live.
        unsafe {
            fmi2SetupExperiment(
                self.c,
                0,
                0.0,
                0.0,
                i32::from(stop_time.is_some()),
                stop_time.unwrap_or(0.0),
            )
        }
    }

    pub fn enter_init(&self) -> fmi2Status {
        // SAFETY: `c` is live.
        unsafe { fmi2EnterInitializationMode(self.c) }
    }

    pub fn exit_init(&self) -> fmi2Status {
        // SAFETY: `c` is live.
        unsafe { fmi2ExitInitializationMode(self.c) }
    }

    pub fn terminate(&self) -> fmi2Status {
        // SAFETY: `c` is live.
        unsafe { fmi2Terminate(self.c) }
    }

    pub fn reset(&self) -> fmi2Status {
        // SAFETY: `c` is live.
        unsafe { fmi2Reset(self.c) }
    }

    pub fn set_real(&self, vrs: &[u32], values: &[f64]) -> fmi2Status {
        assert_eq!(vrs.len(), values.len());
        // SAFETY: `c` is live; both arrays hold `vrs.len()` elements.
        unsafe { fmi2SetReal(self.c, vrs.as_ptr(), vrs.len(), values.as_ptr()) }
    }

    pub fn set_integer(&self, vrs: &[u32], values: &[i32]) -> fmi2Status {
        assert_eq!(vrs.len(), values.len());
        // SAFETY: `c` is live; both arrays hold `vrs.len()` elements.
        unsafe { fmi2SetInteger(self.c, vrs.as_ptr(), vrs.len(), values.as_ptr()) }
    }

    pub fn set_string(&self, vrs: &[u32], values: &[&str]) -> fmi2Status {
        assert_eq!(vrs.len(), values.len());
        let owned: Vec<CString> = values.iter().map(|s| CString::new(*s).unwrap()).collect();
        let ptrs: Vec<*const c_char> = owned.iter().map(|s| s.as_ptr()).collect();
        // SAFETY: `c` is live; both arrays hold `vrs.len()` elements, strings NUL-terminated.
        unsafe { fmi2SetString(self.c, vrs.as_ptr(), vrs.len(), ptrs.as_ptr()) }
    }

    pub fn get_real(&self, vrs: &[u32]) -> (fmi2Status, Vec<f64>) {
        let mut out = vec![f64::NAN; vrs.len()];
        // SAFETY: `c` is live; both arrays hold `vrs.len()` elements.
        let s = unsafe { fmi2GetReal(self.c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr()) };
        (s, out)
    }

    pub fn get_integer(&self, vrs: &[u32]) -> (fmi2Status, Vec<i32>) {
        let mut out = vec![-1; vrs.len()];
        // SAFETY: `c` is live; both arrays hold `vrs.len()` elements.
        let s = unsafe { fmi2GetInteger(self.c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr()) };
        (s, out)
    }

    pub fn get_string(&self, vrs: &[u32]) -> (fmi2Status, Vec<String>) {
        let mut out = vec![std::ptr::null::<c_char>(); vrs.len()];
        // SAFETY: `c` is live; both arrays hold `vrs.len()` elements; the returned strings
        // are valid until the next fmi2GetString and copied at once.
        unsafe {
            let s = fmi2GetString(self.c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr());
            let strings = out
                .iter()
                .map(|&p| {
                    if p.is_null() {
                        String::new()
                    } else {
                        CStr::from_ptr(p).to_string_lossy().into_owned()
                    }
                })
                .collect();
            (s, strings)
        }
    }

    pub fn do_step(&self, t: f64, h: f64) -> fmi2Status {
        // SAFETY: `c` is live.
        unsafe { fmi2DoStep(self.c, t, h, 0) }
    }

    pub fn last_successful_time(&self) -> (fmi2Status, f64) {
        let mut t = f64::NAN;
        // SAFETY: `c` is live; `t` is writable.
        let s = unsafe { fmi2GetRealStatus(self.c, fmi2StatusKind_fmi2LastSuccessfulTime, &mut t) };
        (s, t)
    }

    pub fn get_state(&self) -> (fmi2Status, fmi2FMUstate) {
        let mut state: fmi2FMUstate = std::ptr::null_mut();
        // SAFETY: `c` is live; `state` is writable and NULL (a new snapshot).
        let s = unsafe { fmi2GetFMUstate(self.c, &mut state) };
        (s, state)
    }

    pub fn set_state(&self, state: fmi2FMUstate) -> fmi2Status {
        // SAFETY: `c` is live; the handle is opaque (checked by the FMU).
        unsafe { fmi2SetFMUstate(self.c, state) }
    }

    pub fn free_state(&self, mut state: fmi2FMUstate) -> fmi2Status {
        // SAFETY: `c` is live; `state` is writable.
        unsafe { fmi2FreeFMUstate(self.c, &mut state) }
    }

    pub fn serialize(&self, state: fmi2FMUstate) -> (fmi2Status, Vec<u8>) {
        let mut size = 0usize;
        // SAFETY: `c` is live; `size` is writable; the buffer holds `size` bytes.
        unsafe {
            let s = fmi2SerializedFMUstateSize(self.c, state, &mut size);
            if s != OK {
                return (s, Vec::new());
            }
            let mut buf = vec![0u8; size];
            let s = fmi2SerializeFMUstate(self.c, state, buf.as_mut_ptr().cast::<fmi2Byte>(), size);
            (s, buf)
        }
    }

    pub fn deserialize(&self, bytes: &[u8]) -> (fmi2Status, fmi2FMUstate) {
        let mut state: fmi2FMUstate = std::ptr::null_mut();
        // SAFETY: `c` is live; `bytes` holds `bytes.len()` bytes; `state` is writable.
        let s = unsafe {
            fmi2DeSerializeFMUstate(
                self.c,
                bytes.as_ptr().cast::<fmi2Byte>(),
                bytes.len(),
                &mut state,
            )
        };
        (s, state)
    }

    /// Every output, as bits.
    pub fn outputs(&self) -> OutputBits {
        let (reals, ints) = output_vrs();
        let (s, r) = self.get_real(&reals);
        assert_eq!(s, OK, "{}", self.last_message());
        let (s, i) = self.get_integer(&ints);
        assert_eq!(s, OK, "{}", self.last_message());
        (r.iter().map(|x| x.to_bits()).collect(), i)
    }

    /// The value of one Real output.
    pub fn real(&self, name: &str) -> f64 {
        let (s, v) = self.get_real(&[vr(name)]);
        assert_eq!(s, OK, "{}", self.last_message());
        v[0]
    }

    /// Sets parameters (String, Integer or Real by the variable's type), from name / text.
    pub fn set_params(&self, params: &[(&str, &str)]) {
        for &(name, value) in params {
            let v = variables::by_name(name).unwrap_or_else(|| panic!("no variable {name}"));
            let s = match v.var_type {
                VarType::Real => self.set_real(&[v.value_reference], &[value.parse().unwrap()]),
                VarType::Integer => {
                    self.set_integer(&[v.value_reference], &[value.parse().unwrap()])
                }
                VarType::String => self.set_string(&[v.value_reference], &[value]),
                VarType::Boolean => unreachable!("no Boolean variables"),
            };
            assert_eq!(s, OK, "{name} = {value}: {}", self.last_message());
        }
    }

    /// Instantiated -> StepComplete with the given parameters.
    pub fn initialized(params: &[(&str, &str)]) -> Fmu {
        let fmu = Fmu::new(false);
        assert_eq!(fmu.setup(None), OK);
        fmu.set_params(params);
        assert_eq!(fmu.enter_init(), OK);
        assert_eq!(fmu.exit_init(), OK, "{}", fmu.last_message());
        fmu
    }

    /// `steps` communication steps of `h` with the platen on a ramp at `speed` (m/s) from
    /// the current time; panics on a non-OK status.
    pub fn ramp(&self, steps: usize, h: f64, speed: f64) {
        for _ in 0..steps {
            let (s, t) = self.last_successful_time();
            assert_eq!(s, OK);
            assert_eq!(
                self.set_real(&[vr("platen_displacement")], &[speed * (t + h)]),
                OK
            );
            assert_eq!(self.do_step(t, h), OK, "{}", self.last_message());
        }
    }
}

impl Drop for Fmu {
    fn drop(&mut self) {
        self.free();
    }
}

/// A path as text (the tests' temporary paths are UTF-8).
pub fn path_str(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}
