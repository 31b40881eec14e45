//! The 34 `extern "C"` functions of the FMI 2.0 Co-Simulation interface.
//!
//! Owns: the `fmi2Component` allocation (a boxed `Component`: the copied callback struct,
//! the instance name as a C string, the [`Instance`] and the buffers of returned strings),
//! the conversion of C arguments, the `catch_unwind` around every entry point and the calls
//! of the host's logger. All model behaviour is in [`Instance`]; this file only converts and
//! forwards. No mutable statics: all state lives behind the `fmi2Component` pointer.
//!
//! Every entry point follows the FMI contract on its pointer arguments: `c` is NULL or a
//! live pointer returned by [`fmi2Instantiate`], not used by two threads at once; array
//! arguments point to `nvr` valid elements (NULL is accepted only for zero elements). NULL or
//! misaligned arrays are refused with `fmi2Error`.

#![allow(non_snake_case)]

use std::any::Any;
use std::ffi::{c_char, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use super::c_types::{
    fmi2Boolean, fmi2Byte, fmi2CallbackFunctions, fmi2Component, fmi2FMUstate, fmi2Integer,
    fmi2Real, fmi2Status, fmi2StatusKind, fmi2StatusKind_fmi2DoStepStatus,
    fmi2StatusKind_fmi2LastSuccessfulTime, fmi2StatusKind_fmi2PendingStatus,
    fmi2StatusKind_fmi2Terminated, fmi2Status_fmi2Discard, fmi2Status_fmi2Error,
    fmi2Status_fmi2Fatal, fmi2Status_fmi2OK, fmi2Status_fmi2Warning, fmi2String, fmi2Type,
    fmi2Type_fmi2CoSimulation, fmi2TypesPlatform, fmi2ValueReference, fmi2Version,
};

use super::instance::{FmiError, FmiFunction, FmiResult, Instance, State, StatusKind};
use super::logging::{escape_for_printf, Status};
use super::uri::file_uri_to_path;
use super::variables;

/// Marks a live [`Component`] (best-effort detection of foreign or freed pointers).
const COMPONENT_MAGIC: u64 = 0x4147_474c_4f4d_4552;

/// What an `fmi2Component` points to.
struct Component {
    magic: u64,
    callbacks: fmi2CallbackFunctions,
    instance_name: CString,
    instance: Instance,
    /// Strings returned by the last `fmi2GetString` (valid until the next call of it).
    strings: Vec<CString>,
}

impl Component {
    /// Passes the instance's queued messages to the host's logger.
    fn flush_logs(&mut self) {
        let records = self.instance.take_log_records();
        let Some(logger) = self.callbacks.logger else {
            return;
        };
        for r in records {
            let message = CString::new(escape_for_printf(&r.message))
                .expect("escape_for_printf removes NUL bytes");
            // SAFETY: `logger` is the host's callback, copied from the struct given to
            // fmi2Instantiate (whose function pointers stay valid for the instance's life).
            // All string arguments are NUL-terminated and outlive the call; the category is
            // a declared one, never NULL, the status never fmi2Pending. No variadic
            // arguments are passed and every '%' of the message is escaped, so the
            // printf-style formatting of the host reads none.
            unsafe {
                logger(
                    self.callbacks.componentEnvironment,
                    self.instance_name.as_ptr(),
                    to_c_status(r.status),
                    r.category.c_name().as_ptr(),
                    message.as_ptr(),
                );
            }
        }
    }
}

fn to_c_status(s: Status) -> fmi2Status {
    match s {
        Status::Ok => fmi2Status_fmi2OK,
        Status::Warning => fmi2Status_fmi2Warning,
        Status::Discard => fmi2Status_fmi2Discard,
        Status::Error => fmi2Status_fmi2Error,
        Status::Fatal => fmi2Status_fmi2Fatal,
    }
}

fn status_kind(s: fmi2StatusKind) -> FmiResult<StatusKind> {
    #[allow(non_upper_case_globals)]
    match s {
        fmi2StatusKind_fmi2DoStepStatus => Ok(StatusKind::DoStepStatus),
        fmi2StatusKind_fmi2PendingStatus => Ok(StatusKind::PendingStatus),
        fmi2StatusKind_fmi2LastSuccessfulTime => Ok(StatusKind::LastSuccessfulTime),
        fmi2StatusKind_fmi2Terminated => Ok(StatusKind::Terminated),
        other => Err(FmiError::refused(format!("unknown fmi2StatusKind {other}"))),
    }
}

fn panic_message(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic payload".to_string()
    }
}

/// The component behind `c`, or `None` for NULL or a pointer that is not a live component.
///
/// # Safety
/// `c` is NULL or a pointer returned by [`fmi2Instantiate`] and not yet passed to
/// [`fmi2FreeInstance`], and no other call on the same instance runs concurrently.
unsafe fn component<'a>(c: fmi2Component) -> Option<&'a mut Component> {
    if c.is_null() || !c.cast::<Component>().is_aligned() {
        return None;
    }
    // SAFETY: by the contract above `c` points to a live `Component` allocated with `Box` in
    // fmi2Instantiate; the FMI standard forbids concurrent calls on one instance, so this is
    // the only reference to it for the duration of the call.
    let comp = unsafe { &mut *c.cast::<Component>() };
    (comp.magic == COMPONENT_MAGIC).then_some(comp)
}

/// Runs `body` on the component behind `c` inside `catch_unwind`, then flushes the log.
///
/// # Safety
/// As for [`component`].
unsafe fn run(
    c: fmi2Component,
    f: FmiFunction,
    body: impl FnOnce(&mut Component) -> FmiResult<()>,
) -> fmi2Status {
    // SAFETY: forwarded contract of this function.
    let Some(comp) = (unsafe { component(c) }) else {
        return fmi2Status_fmi2Error;
    };
    let status = match catch_unwind(AssertUnwindSafe(|| body(&mut *comp))) {
        Ok(Ok(())) => fmi2Status_fmi2OK,
        Ok(Err(e)) => {
            // Errors of the argument conversion here (NULL arrays, bad strings) have not
            // been through `Instance`, which logs its own.
            if !e.logged {
                comp.instance
                    .log(e.status, format!("{}: {}", f.name(), e.message));
            }
            to_c_status(e.status)
        }
        Err(payload) => {
            let message = panic_message(payload.as_ref());
            let recorded =
                catch_unwind(AssertUnwindSafe(|| comp.instance.record_panic(f, &message)));
            if recorded.is_err() || comp.instance.state() == State::Fatal {
                fmi2Status_fmi2Fatal
            } else {
                fmi2Status_fmi2Error
            }
        }
    };
    // A panicking logger callback must not unwind into the host either.
    let _ = catch_unwind(AssertUnwindSafe(|| comp.flush_logs()));
    status
}

/// A read-only view of a C array argument.
///
/// # Safety
/// If `n > 0` and `p` is not NULL, `p` points to `n` initialised elements that stay valid
/// and unmodified during the call.
unsafe fn slice_in<'a, T>(p: *const T, n: usize, what: &str) -> FmiResult<&'a [T]> {
    if n == 0 {
        return Ok(&[]);
    }
    check_array(p, n, what)?;
    // SAFETY: non-NULL, aligned, at most isize::MAX bytes (checked above), and `n` valid
    // elements by the contract of this function.
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

/// A writable view of a C array argument.
///
/// # Safety
/// If `n > 0` and `p` is not NULL, `p` points to `n` writable elements, not aliased by any
/// other argument, valid during the call.
unsafe fn slice_out<'a, T>(p: *mut T, n: usize, what: &str) -> FmiResult<&'a mut [T]> {
    if n == 0 {
        return Ok(&mut []);
    }
    check_array(p.cast_const(), n, what)?;
    // SAFETY: non-NULL, aligned, at most isize::MAX bytes (checked above), and `n` writable,
    // unaliased elements by the contract of this function.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

fn check_array<T>(p: *const T, n: usize, what: &str) -> FmiResult<()> {
    if p.is_null() {
        return Err(FmiError::refused(format!(
            "argument {what} is NULL but {n} elements were announced"
        )));
    }
    if !p.is_aligned() {
        return Err(FmiError::refused(format!("argument {what} is misaligned")));
    }
    if n > isize::MAX as usize / std::mem::size_of::<T>().max(1) {
        return Err(FmiError::refused(format!(
            "argument {what}: {n} elements is too many"
        )));
    }
    Ok(())
}

/// A C string argument as UTF-8.
///
/// # Safety
/// `p` is NULL or points to a NUL-terminated string valid during the call.
unsafe fn string_in(p: fmi2String, what: &str) -> FmiResult<String> {
    if p.is_null() {
        return Err(FmiError::refused(format!("argument {what} is NULL")));
    }
    // SAFETY: non-NULL and NUL-terminated by the contract of this function.
    let s = unsafe { CStr::from_ptr(p) };
    s.to_str()
        .map(str::to_string)
        .map_err(|_| FmiError::refused(format!("argument {what} is not valid UTF-8")))
}

/// Writes `value` through an out-pointer argument.
///
/// # Safety
/// `p` is NULL or points to a writable `T`.
unsafe fn write_out<T>(p: *mut T, value: T, what: &str) -> FmiResult<()> {
    if p.is_null() || !p.is_aligned() {
        return Err(FmiError::refused(format!(
            "argument {what} is NULL or misaligned"
        )));
    }
    // SAFETY: non-NULL, aligned and writable by the contract of this function.
    unsafe { p.write(value) };
    Ok(())
}

// ------------------------------------------------------------------------------------------
// Common functions
// ------------------------------------------------------------------------------------------

/// `fmi2GetTypesPlatform`: `"default"`.
///
/// # Safety
/// None (no arguments); `unsafe` only for the uniform FMI signature.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    fmi2TypesPlatform.as_ptr().cast()
}

/// `fmi2GetVersion`: `"2.0"`.
///
/// # Safety
/// None (no arguments); `unsafe` only for the uniform FMI signature.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetVersion() -> *const c_char {
    fmi2Version.as_ptr().cast()
}

/// `fmi2SetDebugLogging`.
///
/// # Safety
/// The FMI contract (see the module docs); `categories` holds `nCategories` C strings.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: fmi2Component,
    loggingOn: fmi2Boolean,
    nCategories: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c` and `categories`.
    unsafe {
        run(c, FmiFunction::SetDebugLogging, |comp| {
            let ptrs = slice_in(categories, nCategories, "categories")?;
            let names = ptrs
                .iter()
                .map(|&p| string_in(p, "categories[i]"))
                .collect::<FmiResult<Vec<String>>>()?;
            let refs: Vec<&str> = names.iter().map(String::as_str).collect();
            comp.instance.set_debug_logging(loggingOn != 0, &refs)
        })
    }
}

/// The body of [`fmi2Instantiate`]; `None` = refused (the reason was logged).
///
/// # Safety
/// As for [`fmi2Instantiate`].
unsafe fn instantiate(
    instance_name: fmi2String,
    fmu_type: fmi2Type,
    fmu_guid: fmi2String,
    resource_location: fmi2String,
    functions: *const fmi2CallbackFunctions,
    logging_on: fmi2Boolean,
) -> Option<Box<Component>> {
    if functions.is_null() || !functions.is_aligned() {
        return None;
    }
    // SAFETY: non-NULL, aligned, and valid during this call by the FMI contract; the struct
    // is copied because the pointer is only valid during fmi2Instantiate.
    let callbacks = unsafe { functions.read() };
    // SAFETY: NULL or a NUL-terminated string valid during this call (FMI contract).
    let name = unsafe { string_in(instance_name, "instanceName") };
    let display_name = name.clone().unwrap_or_default();
    let mut comp = Box::new(Component {
        magic: COMPONENT_MAGIC,
        callbacks,
        instance_name: CString::new(display_name.clone()).unwrap_or_default(),
        instance: Instance::new(&display_name, None, logging_on != 0),
        strings: Vec::new(),
    });
    let mut problems = Vec::new();
    if let Err(e) = name {
        problems.push(e.message);
    }
    if fmu_type != fmi2Type_fmi2CoSimulation {
        problems.push(format!(
            "fmuType = {fmu_type}: this FMU supports Co-Simulation (fmi2CoSimulation = \
             {fmi2Type_fmi2CoSimulation}) only"
        ));
    }
    // SAFETY: NULL or a NUL-terminated string valid during this call (FMI contract).
    match unsafe { string_in(fmu_guid, "fmuGUID") } {
        Ok(g) if g == variables::guid() => {}
        Ok(g) => problems.push(format!(
            "fmuGUID {g} does not match the GUID of this FMU, {} (modelDescription.xml and \
             binary are from different builds)",
            variables::guid()
        )),
        Err(e) => problems.push(e.message),
    }
    // SAFETY: NULL or a NUL-terminated string valid during this call (FMI contract).
    match unsafe { string_in(resource_location, "fmuResourceLocation") } {
        Ok(uri) => match file_uri_to_path(&uri) {
            Ok(path) => comp.instance.set_resource_dir(Some(path)),
            Err(e) => comp.instance.log(
                Status::Warning,
                format!(
                    "fmi2Instantiate: fmuResourceLocation not usable ({e}); relative structure \
                     file paths are resolved against the working directory"
                ),
            ),
        },
        Err(_) => comp.instance.log(
            Status::Warning,
            "fmi2Instantiate: no fmuResourceLocation; relative structure file paths are \
             resolved against the working directory",
        ),
    }
    for p in &problems {
        comp.instance
            .log(Status::Error, format!("fmi2Instantiate: {p}"));
    }
    if problems.is_empty() {
        comp.instance.log(
            Status::Ok,
            format!(
                "fmi2Instantiate: instance `{display_name}`, resources {}",
                comp.instance
                    .resource_dir()
                    .map_or("unknown".to_string(), |p| p.display().to_string())
            ),
        );
    }
    comp.flush_logs();
    problems.is_empty().then_some(comp)
}

/// `fmi2Instantiate`: Co-Simulation only; checks the GUID; decodes `fmuResourceLocation`.
/// Returns NULL (with the reason logged) on any mismatch.
///
/// # Safety
/// String arguments are NULL or NUL-terminated; `functions` is NULL or points to a valid
/// callback struct during the call; its function pointers stay valid for the instance's life.
#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instanceName: fmi2String,
    fmuType: fmi2Type,
    fmuGUID: fmi2String,
    fmuResourceLocation: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    loggingOn: fmi2Boolean,
) -> fmi2Component {
    let result = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: forwarded contract of this function.
        unsafe {
            instantiate(
                instanceName,
                fmuType,
                fmuGUID,
                fmuResourceLocation,
                functions,
                loggingOn,
            )
        }
    }));
    match result {
        Ok(Some(comp)) => Box::into_raw(comp).cast(),
        _ => std::ptr::null_mut(),
    }
}

/// `fmi2FreeInstance`: NULL is a no-op. Frees the instance and its FMU states.
///
/// # Safety
/// `c` is NULL or a live pointer from [`fmi2Instantiate`]; it must not be used afterwards.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: fmi2Component) {
    // SAFETY: the FMI contract on `c`.
    let Some(comp) = (unsafe { component(c) }) else {
        return;
    };
    comp.magic = 0;
    // SAFETY: `c` was created by `Box::into_raw` in fmi2Instantiate and is freed once (the
    // magic was cleared, so a second call is most likely caught by `component`).
    let boxed = unsafe { Box::from_raw(c.cast::<Component>()) };
    let _ = catch_unwind(AssertUnwindSafe(move || drop(boxed)));
}

/// `fmi2SetupExperiment`.
///
/// # Safety
/// The FMI contract on `c`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: fmi2Component,
    toleranceDefined: fmi2Boolean,
    tolerance: fmi2Real,
    startTime: fmi2Real,
    stopTimeDefined: fmi2Boolean,
    stopTime: fmi2Real,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c`.
    unsafe {
        run(c, FmiFunction::SetupExperiment, |comp| {
            comp.instance.setup_experiment(
                (toleranceDefined != 0).then_some(tolerance),
                startTime,
                (stopTimeDefined != 0).then_some(stopTime),
            )
        })
    }
}

/// `fmi2EnterInitializationMode`.
///
/// # Safety
/// The FMI contract on `c`.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    // SAFETY: the FMI contract on `c`.
    unsafe {
        run(c, FmiFunction::EnterInitializationMode, |comp| {
            comp.instance.enter_initialization_mode()
        })
    }
}

/// `fmi2ExitInitializationMode`: builds the world.
///
/// # Safety
/// The FMI contract on `c`.
#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
    // SAFETY: the FMI contract on `c`.
    unsafe {
        run(c, FmiFunction::ExitInitializationMode, |comp| {
            comp.instance.exit_initialization_mode()
        })
    }
}

/// `fmi2Terminate`.
///
/// # Safety
/// The FMI contract on `c`.
#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
    // SAFETY: the FMI contract on `c`.
    unsafe { run(c, FmiFunction::Terminate, |comp| comp.instance.terminate()) }
}

/// `fmi2Reset`.
///
/// # Safety
/// The FMI contract on `c`.
#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
    // SAFETY: the FMI contract on `c`.
    unsafe { run(c, FmiFunction::Reset, |comp| comp.instance.reset()) }
}

// ------------------------------------------------------------------------------------------
// Getting and setting variable values
// ------------------------------------------------------------------------------------------

/// `fmi2GetReal`.
///
/// # Safety
/// The FMI contract on `c`; `vr` and `value` hold `nvr` elements.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Real,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c`, `vr` and `value`.
    unsafe {
        run(c, FmiFunction::GetReal, |comp| {
            let vrs = slice_in(vr, nvr, "vr")?;
            let out = slice_out(value, nvr, "value")?;
            comp.instance.get_real(vrs, out)
        })
    }
}

/// `fmi2GetInteger`.
///
/// # Safety
/// The FMI contract on `c`; `vr` and `value` hold `nvr` elements.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Integer,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c`, `vr` and `value`.
    unsafe {
        run(c, FmiFunction::GetInteger, |comp| {
            let vrs = slice_in(vr, nvr, "vr")?;
            let out = slice_out(value, nvr, "value")?;
            comp.instance.get_integer(vrs, out)
        })
    }
}

/// `fmi2GetBoolean`.
///
/// # Safety
/// The FMI contract on `c`; `vr` and `value` hold `nvr` elements.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c`, `vr` and `value`.
    unsafe {
        run(c, FmiFunction::GetBoolean, |comp| {
            let vrs = slice_in(vr, nvr, "vr")?;
            let out = slice_out(value, nvr, "value")?;
            let mut values = vec![false; nvr];
            comp.instance.get_boolean(vrs, &mut values)?;
            for (o, v) in out.iter_mut().zip(values) {
                *o = fmi2Boolean::from(v);
            }
            Ok(())
        })
    }
}

/// `fmi2GetString`: the returned strings stay valid until the next `fmi2GetString` call on
/// this instance or `fmi2FreeInstance`.
///
/// # Safety
/// The FMI contract on `c`; `vr` and `value` hold `nvr` elements.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2String,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c`, `vr` and `value`.
    unsafe {
        run(c, FmiFunction::GetString, |comp| {
            let vrs = slice_in(vr, nvr, "vr")?;
            let out = slice_out(value, nvr, "value")?;
            let strings = comp.instance.get_string(vrs)?;
            comp.strings = strings
                .into_iter()
                .map(|s| CString::new(s.replace('\0', "")).unwrap_or_default())
                .collect();
            for (o, s) in out.iter_mut().zip(&comp.strings) {
                *o = s.as_ptr();
            }
            Ok(())
        })
    }
}

/// `fmi2SetReal`.
///
/// # Safety
/// The FMI contract on `c`; `vr` and `value` hold `nvr` elements.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Real,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c`, `vr` and `value`.
    unsafe {
        run(c, FmiFunction::SetReal, |comp| {
            let vrs = slice_in(vr, nvr, "vr")?;
            let values = slice_in(value, nvr, "value")?;
            comp.instance.set_real(vrs, values)
        })
    }
}

/// `fmi2SetInteger`.
///
/// # Safety
/// The FMI contract on `c`; `vr` and `value` hold `nvr` elements.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Integer,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c`, `vr` and `value`.
    unsafe {
        run(c, FmiFunction::SetInteger, |comp| {
            let vrs = slice_in(vr, nvr, "vr")?;
            let values = slice_in(value, nvr, "value")?;
            comp.instance.set_integer(vrs, values)
        })
    }
}

/// `fmi2SetBoolean`.
///
/// # Safety
/// The FMI contract on `c`; `vr` and `value` hold `nvr` elements.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Boolean,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c`, `vr` and `value`.
    unsafe {
        run(c, FmiFunction::SetBoolean, |comp| {
            let vrs = slice_in(vr, nvr, "vr")?;
            let values: Vec<bool> = slice_in(value, nvr, "value")?
                .iter()
                .map(|&b| b != 0)
                .collect();
            comp.instance.set_boolean(vrs, &values)
        })
    }
}

/// `fmi2SetString`.
///
/// # Safety
/// The FMI contract on `c`; `vr` and `value` hold `nvr` elements, each string NUL-terminated.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2String,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c`, `vr` and `value`.
    unsafe {
        run(c, FmiFunction::SetString, |comp| {
            let vrs = slice_in(vr, nvr, "vr")?;
            let values = slice_in(value, nvr, "value")?
                .iter()
                .map(|&p| string_in(p, "value[i]"))
                .collect::<FmiResult<Vec<String>>>()?;
            comp.instance.set_string(vrs, &values)
        })
    }
}

// ------------------------------------------------------------------------------------------
// FMU state
// ------------------------------------------------------------------------------------------

/// `fmi2GetFMUstate`: a new snapshot if `*FMUstate` is NULL, else that one is overwritten.
///
/// # Safety
/// The FMI contract on `c`; `FMUstate` points to a writable `fmi2FMUstate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(
    c: fmi2Component,
    FMUstate: *mut fmi2FMUstate,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c` and `FMUstate`.
    unsafe {
        run(c, FmiFunction::GetFMUstate, |comp| {
            if FMUstate.is_null() || !FMUstate.is_aligned() {
                return Err(FmiError::refused("argument FMUstate is NULL or misaligned"));
            }
            let existing = FMUstate.read();
            let existing = (!existing.is_null()).then_some(existing as usize);
            let handle = comp.instance.get_fmu_state(existing)?;
            write_out(FMUstate, handle as fmi2FMUstate, "FMUstate")
        })
    }
}

/// `fmi2SetFMUstate`.
///
/// # Safety
/// The FMI contract on `c`; `FMUstate` is an opaque handle (checked, never dereferenced).
#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: fmi2Component, FMUstate: fmi2FMUstate) -> fmi2Status {
    // SAFETY: the FMI contract on `c`.
    unsafe {
        run(c, FmiFunction::SetFMUstate, |comp| {
            comp.instance.set_fmu_state(FMUstate as usize)
        })
    }
}

/// `fmi2FreeFMUstate`: NULL (or a pointer to NULL) is ignored; `*FMUstate` is set to NULL.
///
/// # Safety
/// The FMI contract on `c`; `FMUstate` is NULL or points to a writable `fmi2FMUstate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(
    c: fmi2Component,
    FMUstate: *mut fmi2FMUstate,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c` and `FMUstate`.
    unsafe {
        run(c, FmiFunction::FreeFMUstate, |comp| {
            if FMUstate.is_null() || !FMUstate.is_aligned() {
                return Ok(());
            }
            let handle = FMUstate.read();
            if handle.is_null() {
                return Ok(());
            }
            comp.instance.free_fmu_state(handle as usize)?;
            FMUstate.write(std::ptr::null_mut());
            Ok(())
        })
    }
}

/// `fmi2SerializedFMUstateSize`.
///
/// # Safety
/// The FMI contract on `c`; `size` points to a writable `usize`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: fmi2Component,
    FMUstate: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c` and `size`.
    unsafe {
        run(c, FmiFunction::SerializedFMUstateSize, |comp| {
            let n = comp.instance.serialized_fmu_state_size(FMUstate as usize)?;
            write_out(size, n, "size")
        })
    }
}

/// `fmi2SerializeFMUstate`: `serializedState` holds `size` bytes (the reported size).
///
/// # Safety
/// The FMI contract on `c`; `serializedState` points to `size` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: fmi2Component,
    FMUstate: fmi2FMUstate,
    serializedState: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c` and `serializedState`.
    unsafe {
        run(c, FmiFunction::SerializeFMUstate, |comp| {
            let out = slice_out(serializedState.cast::<u8>(), size, "serializedState")?;
            comp.instance.serialize_fmu_state(FMUstate as usize, out)
        })
    }
}

/// `fmi2DeSerializeFMUstate`: refuses buffers that were not written by this FMU version.
///
/// # Safety
/// The FMI contract on `c`; `serializedState` holds `size` bytes; `FMUstate` points to a
/// writable `fmi2FMUstate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: fmi2Component,
    serializedState: *const fmi2Byte,
    size: usize,
    FMUstate: *mut fmi2FMUstate,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c`, `serializedState` and `FMUstate`.
    unsafe {
        run(c, FmiFunction::DeSerializeFMUstate, |comp| {
            if FMUstate.is_null() || !FMUstate.is_aligned() {
                return Err(FmiError::refused("argument FMUstate is NULL or misaligned"));
            }
            let bytes = slice_in(serializedState.cast::<u8>(), size, "serializedState")?;
            let handle = comp.instance.deserialize_fmu_state(bytes)?;
            write_out(FMUstate, handle as fmi2FMUstate, "FMUstate")
        })
    }
}

/// `fmi2GetDirectionalDerivative`: not supported (logs, `fmi2Error`).
///
/// # Safety
/// The FMI contract on `c` (the other arguments are not read).
#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: fmi2Component,
    _vUnknown_ref: *const fmi2ValueReference,
    _nUnknown: usize,
    _vKnown_ref: *const fmi2ValueReference,
    _nKnown: usize,
    _dvKnown: *const fmi2Real,
    _dvUnknown: *mut fmi2Real,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c`.
    unsafe {
        run(c, FmiFunction::GetDirectionalDerivative, |comp| {
            comp.instance.get_directional_derivative()
        })
    }
}

// ------------------------------------------------------------------------------------------
// Co-Simulation
// ------------------------------------------------------------------------------------------

/// `fmi2SetRealInputDerivatives`: orders 1 and 2 of `platen_displacement`, for the next step.
///
/// # Safety
/// The FMI contract on `c`; `vr`, `order` and `value` hold `nvr` elements.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    order: *const fmi2Integer,
    value: *const fmi2Real,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c`, `vr`, `order` and `value`.
    unsafe {
        run(c, FmiFunction::SetRealInputDerivatives, |comp| {
            let vrs = slice_in(vr, nvr, "vr")?;
            let orders = slice_in(order, nvr, "order")?;
            let values = slice_in(value, nvr, "value")?;
            comp.instance
                .set_real_input_derivatives(vrs, orders, values)
        })
    }
}

/// `fmi2GetRealOutputDerivatives`: not supported (maxOutputDerivativeOrder = 0).
///
/// # Safety
/// The FMI contract on `c` (the other arguments are not read).
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *mut fmi2Real,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c`.
    unsafe {
        run(c, FmiFunction::GetRealOutputDerivatives, |comp| {
            comp.instance.get_real_output_derivatives()
        })
    }
}

/// `fmi2DoStep`: synchronous; integrates exactly to `currentCommunicationPoint +
/// communicationStepSize`.
///
/// # Safety
/// The FMI contract on `c`.
#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(
    c: fmi2Component,
    currentCommunicationPoint: fmi2Real,
    communicationStepSize: fmi2Real,
    _noSetFMUStatePriorToCurrentPoint: fmi2Boolean,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c`.
    unsafe {
        run(c, FmiFunction::DoStep, |comp| {
            comp.instance
                .do_step(currentCommunicationPoint, communicationStepSize)
        })
    }
}

/// `fmi2CancelStep`: steps are synchronous, so this is always an illegal call.
///
/// # Safety
/// The FMI contract on `c`.
#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
    // SAFETY: the FMI contract on `c`.
    unsafe {
        run(c, FmiFunction::CancelStep, |comp| {
            comp.instance.cancel_step()
        })
    }
}

/// `fmi2GetStatus`: no status kind is available (`fmi2Discard`).
///
/// # Safety
/// The FMI contract on `c`; `value` points to a writable `fmi2Status`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Status,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c` and `value`.
    unsafe {
        run(c, FmiFunction::GetStatus, |comp| {
            let v = comp.instance.get_status(status_kind(s)?)?;
            write_out(value, to_c_status(v), "value")
        })
    }
}

/// `fmi2GetRealStatus`: `fmi2LastSuccessfulTime` = the current communication point.
///
/// # Safety
/// The FMI contract on `c`; `value` points to a writable `fmi2Real`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Real,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c` and `value`.
    unsafe {
        run(c, FmiFunction::GetRealStatus, |comp| {
            let v = comp.instance.get_real_status(status_kind(s)?)?;
            write_out(value, v, "value")
        })
    }
}

/// `fmi2GetIntegerStatus`: no status kind is available (`fmi2Discard`).
///
/// # Safety
/// The FMI contract on `c`; `value` points to a writable `fmi2Integer`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Integer,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c` and `value`.
    unsafe {
        run(c, FmiFunction::GetIntegerStatus, |comp| {
            let v = comp.instance.get_integer_status(status_kind(s)?)?;
            write_out(value, v, "value")
        })
    }
}

/// `fmi2GetBooleanStatus`: `fmi2Terminated` is `fmi2False`.
///
/// # Safety
/// The FMI contract on `c`; `value` points to a writable `fmi2Boolean`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c` and `value`.
    unsafe {
        run(c, FmiFunction::GetBooleanStatus, |comp| {
            let v = comp.instance.get_boolean_status(status_kind(s)?)?;
            write_out(value, fmi2Boolean::from(v), "value")
        })
    }
}

/// `fmi2GetStringStatus`: no status kind is available (`fmi2Discard`).
///
/// # Safety
/// The FMI contract on `c`; `value` points to a writable `fmi2String`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2String,
) -> fmi2Status {
    // SAFETY: the FMI contract on `c` and `value`.
    unsafe {
        run(c, FmiFunction::GetStringStatus, |comp| {
            let v = comp.instance.get_string_status(status_kind(s)?)?;
            comp.strings = vec![CString::new(v).unwrap_or_default()];
            write_out(value, comp.strings[0].as_ptr(), "value")
        })
    }
}

#[cfg(test)]
mod tests {
    //! Drives the C ABI from Rust, with a logger that records messages.

    use super::*;
    use std::ffi::c_void;
    use std::sync::Mutex;

    /// Messages received by [`test_logger`]; the component environment points to one.
    type Log = Mutex<Vec<(fmi2Status, String, String)>>;

    /// A logger without variadic parameters (Rust cannot define C-variadic functions on
    /// stable); the FMU passes none, so calling it through the variadic pointer type reads
    /// exactly the five fixed arguments, as the ctypes loggers of Python importers do.
    unsafe extern "C" fn test_logger(
        env: *mut c_void,
        _name: fmi2String,
        status: fmi2Status,
        category: fmi2String,
        message: fmi2String,
    ) {
        // SAFETY: `env` is the `Log` passed in `callbacks`, alive during the test; the
        // strings are valid NUL-terminated strings from `flush_logs`.
        unsafe {
            let log = &*(env as *const Log);
            let category = CStr::from_ptr(category).to_string_lossy().into_owned();
            let message = CStr::from_ptr(message).to_string_lossy().into_owned();
            log.lock().unwrap().push((status, category, message));
        }
    }

    fn callbacks(log: &Log) -> fmi2CallbackFunctions {
        type Fixed =
            unsafe extern "C" fn(*mut c_void, fmi2String, fmi2Status, fmi2String, fmi2String);
        // SAFETY: same ABI for the five fixed arguments, and the FMU never passes variadic
        // ones (see `test_logger`); test-only.
        let logger = unsafe {
            std::mem::transmute::<Fixed, crate::fmi::c_types::fmi2CallbackLogger>(test_logger)
        };
        fmi2CallbackFunctions {
            logger,
            allocateMemory: None,
            freeMemory: None,
            stepFinished: None,
            componentEnvironment: log as *const Log as *mut c_void,
        }
    }

    fn instantiate(log: &Log, guid: &str, fmu_type: fmi2Type, uri: &CStr) -> fmi2Component {
        let cb = callbacks(log);
        let guid = CString::new(guid).unwrap();
        // SAFETY: valid strings and callback struct for the duration of the call.
        unsafe {
            fmi2Instantiate(
                c"inst".as_ptr(),
                fmu_type,
                guid.as_ptr(),
                uri.as_ptr(),
                &cb,
                0,
                0,
            )
        }
    }

    #[test]
    fn instantiate_checks_type_and_guid() {
        let log = Log::default();
        let uri = c"file:///tmp/a%20b";
        let c = instantiate(&log, "{wrong}", fmi2Type_fmi2CoSimulation, uri);
        assert!(c.is_null());
        let c = instantiate(&log, variables::guid(), 0, uri);
        assert!(c.is_null());
        let msgs = log.lock().unwrap().clone();
        assert!(msgs.iter().any(|m| m.2.contains("fmuGUID")), "{msgs:?}");
        assert!(
            msgs.iter().any(|m| m.2.contains("Co-Simulation")),
            "{msgs:?}"
        );
        assert!(msgs
            .iter()
            .all(|m| m.1 == "logStatusError" || m.1 == "logStatusWarning"));
        // SAFETY: NULL is explicitly allowed.
        unsafe { fmi2FreeInstance(std::ptr::null_mut()) };
        // SAFETY: NULL component: refused without dereferencing.
        let status = unsafe { fmi2Reset(std::ptr::null_mut()) };
        assert_eq!(status, fmi2Status_fmi2Error);
    }

    #[test]
    fn a_short_run_through_the_c_abi() {
        let log = Log::default();
        let c = instantiate(
            &log,
            variables::guid(),
            fmi2Type_fmi2CoSimulation,
            c"file:///tmp/r%C3%A9s%20dir",
        );
        assert!(!c.is_null());
        // SAFETY: `c` is live until fmi2FreeInstance; all arrays have the announced lengths.
        unsafe {
            {
                let comp = component(c).unwrap();
                assert_eq!(
                    comp.instance.resource_dir(),
                    Some(std::path::Path::new("/tmp/rés dir"))
                );
            }
            // Illegal call sequence, logged with a declared category and '%' escaped.
            assert_eq!(fmi2DoStep(c, 0.0, 1e-3, 0), fmi2Status_fmi2Error);
            {
                let msgs = log.lock().unwrap();
                let last = msgs.last().unwrap();
                assert_eq!(last.0, fmi2Status_fmi2Error);
                assert_eq!(last.1, "logStatusError");
                assert!(last.2.contains("illegal call sequence"), "{last:?}");
            }
            assert_eq!(
                fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0),
                fmi2Status_fmi2OK
            );
            assert_eq!(fmi2EnterInitializationMode(c), fmi2Status_fmi2OK);
            let structure_vr = variables::by_name("structure").unwrap().value_reference;
            let s = c"doublet";
            let values = [s.as_ptr()];
            assert_eq!(
                fmi2SetString(c, &structure_vr, 1, values.as_ptr()),
                fmi2Status_fmi2OK
            );
            let bad = [c"100%".as_ptr()];
            assert_eq!(
                fmi2SetString(c, &structure_vr, 1, bad.as_ptr()),
                fmi2Status_fmi2Error
            );
            assert!(log.lock().unwrap().last().unwrap().2.contains("100%%"));
            assert_eq!(fmi2ExitInitializationMode(c), fmi2Status_fmi2OK);
            let u_vr = 1;
            let f_vr = variables::by_name("reaction_force")
                .unwrap()
                .value_reference;
            for k in 0..10 {
                let t = k as f64 * 1e-3;
                let u = 2e-3 * (t + 1e-3);
                assert_eq!(fmi2SetReal(c, &u_vr, 1, &u), fmi2Status_fmi2OK);
                assert_eq!(fmi2DoStep(c, t, 1e-3, 1), fmi2Status_fmi2OK);
            }
            let mut f = [0.0];
            assert_eq!(fmi2GetReal(c, &f_vr, 1, f.as_mut_ptr()), fmi2Status_fmi2OK);
            let mut out = [std::ptr::null::<c_char>()];
            assert_eq!(
                fmi2GetString(c, &structure_vr, 1, out.as_mut_ptr()),
                fmi2Status_fmi2OK
            );
            assert_eq!(CStr::from_ptr(out[0]).to_str().unwrap(), "doublet");
            // NULL array with elements announced.
            assert_eq!(
                fmi2GetReal(c, std::ptr::null(), 1, f.as_mut_ptr()),
                fmi2Status_fmi2Error
            );
            // Unknown value reference.
            assert_eq!(
                fmi2GetReal(c, &4242, 1, f.as_mut_ptr()),
                fmi2Status_fmi2Error
            );

            // FMU state round trip through the C ABI.
            let mut state: fmi2FMUstate = std::ptr::null_mut();
            assert_eq!(fmi2GetFMUstate(c, &mut state), fmi2Status_fmi2OK);
            let mut size = 0usize;
            assert_eq!(
                fmi2SerializedFMUstateSize(c, state, &mut size),
                fmi2Status_fmi2OK
            );
            let mut buf = vec![0 as fmi2Byte; size];
            assert_eq!(
                fmi2SerializeFMUstate(c, state, buf.as_mut_ptr(), size),
                fmi2Status_fmi2OK
            );
            let mut restored: fmi2FMUstate = std::ptr::null_mut();
            assert_eq!(
                fmi2DeSerializeFMUstate(c, buf.as_ptr(), size, &mut restored),
                fmi2Status_fmi2OK
            );
            let garbage = [7 as fmi2Byte; 64];
            let mut g: fmi2FMUstate = std::ptr::null_mut();
            assert_eq!(
                fmi2DeSerializeFMUstate(c, garbage.as_ptr(), 64, &mut g),
                fmi2Status_fmi2Error
            );
            assert_eq!(fmi2SetFMUstate(c, restored), fmi2Status_fmi2OK);
            assert_eq!(
                fmi2SetFMUstate(c, 0x1234 as fmi2FMUstate),
                fmi2Status_fmi2Error
            );
            assert_eq!(fmi2FreeFMUstate(c, &mut state), fmi2Status_fmi2OK);
            assert!(state.is_null());
            let mut t = 0.0;
            assert_eq!(
                fmi2GetRealStatus(c, fmi2StatusKind_fmi2LastSuccessfulTime, &mut t),
                fmi2Status_fmi2OK
            );
            assert!((t - 10e-3).abs() < 1e-15);
            assert_eq!(
                fmi2GetDirectionalDerivative(
                    c,
                    std::ptr::null(),
                    0,
                    std::ptr::null(),
                    0,
                    std::ptr::null(),
                    std::ptr::null_mut()
                ),
                fmi2Status_fmi2Error
            );
            assert_eq!(fmi2Terminate(c), fmi2Status_fmi2OK);
            // `restored` is freed with the instance.
            fmi2FreeInstance(c);
            assert_eq!(CStr::from_ptr(fmi2GetVersion()).to_str().unwrap(), "2.0");
            assert_eq!(
                CStr::from_ptr(fmi2GetTypesPlatform()).to_str().unwrap(),
                "default"
            );
        }
    }

    /// A panic inside an entry point becomes fmi2Error with a logged message; the instance
    /// is in the Error state and fmi2Reset recovers it.
    #[test]
    fn panics_are_caught_and_logged() {
        let log = Log::default();
        let c = instantiate(
            &log,
            variables::guid(),
            fmi2Type_fmi2CoSimulation,
            c"file:///tmp",
        );
        assert!(!c.is_null());
        // SAFETY: `c` is live until fmi2FreeInstance.
        unsafe {
            let status = run(c, FmiFunction::DoStep, |_| panic!("boom at 100%"));
            assert_eq!(status, fmi2Status_fmi2Error);
            {
                let msgs = log.lock().unwrap();
                let last = msgs.last().unwrap();
                assert_eq!(last.1, "logStatusError");
                assert!(last.2.contains("(panic): boom at 100%%"), "{last:?}");
            }
            assert_eq!(component(c).unwrap().instance.state(), State::Error);
            assert_eq!(fmi2DoStep(c, 0.0, 1e-3, 0), fmi2Status_fmi2Error);
            assert_eq!(fmi2Reset(c), fmi2Status_fmi2OK);
            assert_eq!(fmi2EnterInitializationMode(c), fmi2Status_fmi2OK);
            let status = run(c, FmiFunction::Reset, |_| panic!("again"));
            assert_eq!(status, fmi2Status_fmi2Fatal);
            assert_eq!(fmi2Reset(c), fmi2Status_fmi2Error);
            fmi2FreeInstance(c);
        }
    }

    /// Instances in several threads give the results of a single run (no shared state).
    #[test]
    fn instances_in_threads_are_independent() {
        fn run_one() -> Vec<f64> {
            let log = Log::default();
            let c = instantiate(
                &log,
                variables::guid(),
                fmi2Type_fmi2CoSimulation,
                c"file:///tmp",
            );
            assert!(!c.is_null());
            let structure_vr = variables::by_name("structure").unwrap().value_reference;
            let vrs: Vec<u32> = variables::VARIABLES
                .iter()
                .filter(|v| v.var_type == variables::VarType::Real)
                .map(|v| v.value_reference)
                .collect();
            let mut out = vec![0.0; vrs.len()];
            // SAFETY: `c` is live until fmi2FreeInstance; arrays have the announced lengths.
            unsafe {
                fmi2EnterInitializationMode(c);
                let s = [c"doublet".as_ptr()];
                fmi2SetString(c, &structure_vr, 1, s.as_ptr());
                assert_eq!(fmi2ExitInitializationMode(c), fmi2Status_fmi2OK);
                for k in 0..20 {
                    let t = k as f64 * 1e-3;
                    let u = 2e-3 * (t + 1e-3);
                    fmi2SetReal(c, &1, 1, &u);
                    assert_eq!(fmi2DoStep(c, t, 1e-3, 1), fmi2Status_fmi2OK);
                }
                fmi2GetReal(c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr());
                fmi2FreeInstance(c);
            }
            out
        }
        let single = run_one();
        let handles: Vec<_> = (0..3).map(|_| std::thread::spawn(run_one)).collect();
        for h in handles {
            assert_eq!(h.join().unwrap(), single);
        }
    }
}
