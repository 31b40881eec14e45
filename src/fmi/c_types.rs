//! The C types of the FMI 2.0 interface, written by hand from the standard's headers
//! `fmi2TypesPlatform.h` (the "default" platform) and `fmi2FunctionTypes.h`.
//!
//! The names are those of the headers, with the enumerators prefixed by their type
//! (`fmi2Status_fmi2OK`), as C bindings conventionally spell them. C enums received from a
//! host are plain integers here, never Rust enums: a host can pass any value, and an
//! out-of-range Rust enum would be undefined behaviour. On the platforms FMI 2.0 targets
//! (Linux, Windows, macOS on x86_64 and aarch64) a C enum with these small non-negative
//! enumerators is a 32-bit unsigned int.

#![allow(non_camel_case_types, non_upper_case_globals, non_snake_case)]

use std::ffi::{c_char, c_int, c_uint, c_void};

/// `fmi2Component`: the instance handle (opaque to the host).
pub type fmi2Component = *mut c_void;
/// `fmi2ComponentEnvironment`: the host's pointer passed back to its callbacks.
pub type fmi2ComponentEnvironment = *mut c_void;
/// `fmi2FMUstate`: an FMU state handle (opaque to the host).
pub type fmi2FMUstate = *mut c_void;
/// `fmi2ValueReference`.
pub type fmi2ValueReference = c_uint;
/// `fmi2Real`.
pub type fmi2Real = f64;
/// `fmi2Integer`.
pub type fmi2Integer = c_int;
/// `fmi2Boolean` (an int: `fmi2True` = 1, `fmi2False` = 0).
pub type fmi2Boolean = c_int;
/// `fmi2Char`.
pub type fmi2Char = c_char;
/// `fmi2String`: a NUL-terminated string.
pub type fmi2String = *const fmi2Char;
/// `fmi2Byte`.
pub type fmi2Byte = c_char;

/// `fmi2True`.
pub const fmi2True: fmi2Boolean = 1;
/// `fmi2False`.
pub const fmi2False: fmi2Boolean = 0;

/// `fmi2TypesPlatform`, NUL-terminated.
pub const fmi2TypesPlatform: &[u8; 8] = b"default\0";
/// `fmi2Version`, NUL-terminated.
pub const fmi2Version: &[u8; 4] = b"2.0\0";

/// `fmi2Status`.
pub type fmi2Status = c_uint;
/// `fmi2OK`.
pub const fmi2Status_fmi2OK: fmi2Status = 0;
/// `fmi2Warning`.
pub const fmi2Status_fmi2Warning: fmi2Status = 1;
/// `fmi2Discard`.
pub const fmi2Status_fmi2Discard: fmi2Status = 2;
/// `fmi2Error`.
pub const fmi2Status_fmi2Error: fmi2Status = 3;
/// `fmi2Fatal`.
pub const fmi2Status_fmi2Fatal: fmi2Status = 4;
/// `fmi2Pending`.
pub const fmi2Status_fmi2Pending: fmi2Status = 5;

/// `fmi2Type`.
pub type fmi2Type = c_uint;
/// `fmi2ModelExchange`.
pub const fmi2Type_fmi2ModelExchange: fmi2Type = 0;
/// `fmi2CoSimulation`.
pub const fmi2Type_fmi2CoSimulation: fmi2Type = 1;

/// `fmi2StatusKind`.
pub type fmi2StatusKind = c_uint;
/// `fmi2DoStepStatus`.
pub const fmi2StatusKind_fmi2DoStepStatus: fmi2StatusKind = 0;
/// `fmi2PendingStatus`.
pub const fmi2StatusKind_fmi2PendingStatus: fmi2StatusKind = 1;
/// `fmi2LastSuccessfulTime`.
pub const fmi2StatusKind_fmi2LastSuccessfulTime: fmi2StatusKind = 2;
/// `fmi2Terminated`.
pub const fmi2StatusKind_fmi2Terminated: fmi2StatusKind = 3;

/// `fmi2CallbackLogger`: `void (*)(fmi2ComponentEnvironment, fmi2String instanceName,
/// fmi2Status, fmi2String category, fmi2String message, ...)` (printf-style).
pub type fmi2CallbackLogger = Option<
    unsafe extern "C" fn(
        componentEnvironment: fmi2ComponentEnvironment,
        instanceName: fmi2String,
        status: fmi2Status,
        category: fmi2String,
        message: fmi2String,
        ...
    ),
>;
/// `fmi2CallbackAllocateMemory`: `void* (*)(size_t nobj, size_t size)`.
pub type fmi2CallbackAllocateMemory =
    Option<unsafe extern "C" fn(nobj: usize, size: usize) -> *mut c_void>;
/// `fmi2CallbackFreeMemory`: `void (*)(void* obj)`.
pub type fmi2CallbackFreeMemory = Option<unsafe extern "C" fn(obj: *mut c_void)>;
/// `fmi2StepFinished`: `void (*)(fmi2ComponentEnvironment, fmi2Status)`.
pub type fmi2StepFinished = Option<
    unsafe extern "C" fn(componentEnvironment: fmi2ComponentEnvironment, status: fmi2Status),
>;

/// `fmi2CallbackFunctions` (field order and layout of the standard's struct; the headers
/// pack it to 8 bytes, the natural alignment of its pointer fields).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct fmi2CallbackFunctions {
    /// The host's logger (may be NULL).
    pub logger: fmi2CallbackLogger,
    /// The host's allocator (not used by this FMU).
    pub allocateMemory: fmi2CallbackAllocateMemory,
    /// The host's deallocator (not used by this FMU).
    pub freeMemory: fmi2CallbackFreeMemory,
    /// Completion callback of asynchronous steps (not used: steps are synchronous).
    pub stepFinished: fmi2StepFinished,
    /// Passed back to the callbacks.
    pub componentEnvironment: fmi2ComponentEnvironment,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_of_the_callback_struct() {
        // Five pointers (function pointers are pointer-sized, Option<fn> is nullable with
        // the same size), no padding: 5 x 8 bytes on a 64-bit platform.
        let p = std::mem::size_of::<*const c_void>();
        assert_eq!(std::mem::size_of::<fmi2CallbackFunctions>(), 5 * p);
        assert_eq!(std::mem::size_of::<fmi2CallbackLogger>(), p);
        assert_eq!(std::mem::align_of::<fmi2CallbackFunctions>(), p);
        assert_eq!(
            std::mem::offset_of!(fmi2CallbackFunctions, componentEnvironment),
            4 * p
        );
    }

    #[test]
    fn enumerator_values_of_the_standard() {
        // fmi2FunctionTypes.h: enumerators in declaration order from 0.
        assert_eq!(
            [
                fmi2Status_fmi2OK,
                fmi2Status_fmi2Warning,
                fmi2Status_fmi2Discard,
                fmi2Status_fmi2Error,
                fmi2Status_fmi2Fatal,
                fmi2Status_fmi2Pending
            ],
            [0, 1, 2, 3, 4, 5]
        );
        assert_eq!(
            [fmi2Type_fmi2ModelExchange, fmi2Type_fmi2CoSimulation],
            [0, 1]
        );
        assert_eq!(
            [
                fmi2StatusKind_fmi2DoStepStatus,
                fmi2StatusKind_fmi2PendingStatus,
                fmi2StatusKind_fmi2LastSuccessfulTime,
                fmi2StatusKind_fmi2Terminated
            ],
            [0, 1, 2, 3]
        );
    }
}
