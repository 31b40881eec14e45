//! NULL pointers and zero lengths in every array and pointer argument of the C ABI (issue 4,
//! item 1): zero elements with NULL arrays are fine, NULL arrays with elements announced and
//! NULL out-pointers are refused with fmi2Error and a log message naming the argument; the
//! instance stays usable. NULL components are refused by every function.
//!
//! Every `unsafe` block in this file calls an exported function on a live instance
//! (`fmu.c`) or on NULL, with arrays holding at least the announced number of elements
//! unless the test passes NULL on purpose, which is the case under test.
#![allow(clippy::undocumented_unsafe_blocks)]

mod fmi_common;

use std::ffi::{c_char, c_void, CString};
use std::ptr::{null, null_mut};

use agglomerate_fmu::fmi::c_types::{
    fmi2CallbackFunctions, fmi2FMUstate, fmi2StatusKind_fmi2LastSuccessfulTime,
    fmi2StatusKind_fmi2Terminated, fmi2Type_fmi2CoSimulation,
};
use agglomerate_fmu::fmi::exports::*;
use agglomerate_fmu::fmi::variables;
use fmi_common::*;

/// Asserts an fmi2Error whose last log message names `what`.
fn refused(fmu: &Fmu, status: Status, what: &str) {
    assert_eq!(status, ERROR, "expected fmi2Error for {what}");
    let msg = fmu.last_message();
    assert!(msg.contains(what), "message `{msg}` should name {what}");
    fmu.clear_logs();
}

#[test]
fn zero_lengths_with_null_arrays_are_ok() {
    let fmu = Fmu::initialized(&[("structure", "doublet")]);
    unsafe {
        assert_eq!(fmi2GetReal(fmu.c, null(), 0, null_mut()), OK);
        assert_eq!(fmi2GetInteger(fmu.c, null(), 0, null_mut()), OK);
        assert_eq!(fmi2GetBoolean(fmu.c, null(), 0, null_mut()), OK);
        assert_eq!(fmi2GetString(fmu.c, null(), 0, null_mut()), OK);
        assert_eq!(fmi2SetReal(fmu.c, null(), 0, null()), OK);
        assert_eq!(fmi2SetInteger(fmu.c, null(), 0, null()), OK);
        assert_eq!(fmi2SetBoolean(fmu.c, null(), 0, null()), OK);
        assert_eq!(fmi2SetString(fmu.c, null(), 0, null()), OK);
        assert_eq!(
            fmi2SetRealInputDerivatives(fmu.c, null(), 0, null(), null()),
            OK
        );
        assert_eq!(fmi2SetDebugLogging(fmu.c, 0, 0, null()), OK);
        // Freeing NULL or a pointer to NULL is a no-op.
        assert_eq!(fmi2FreeFMUstate(fmu.c, null_mut()), OK);
        let mut none: fmi2FMUstate = null_mut();
        assert_eq!(fmi2FreeFMUstate(fmu.c, &mut none), OK);
        // Not supported at all (documented): fmi2Error even for zero elements.
        assert_eq!(
            fmi2GetRealOutputDerivatives(fmu.c, null(), 0, null(), null_mut()),
            ERROR
        );
        assert_eq!(
            fmi2GetDirectionalDerivative(fmu.c, null(), 0, null(), 0, null(), null_mut()),
            ERROR
        );
    }
    assert!(fmu.logs().iter().all(|m| m.2.contains("not provided")));
    fmu.ramp(2, 1e-3, 1e-3);
}

#[test]
fn null_arrays_with_elements_are_refused_and_named() {
    let fmu = Fmu::initialized(&[("structure", "doublet")]);
    let before = fmu.outputs();
    let u = vr("platen_displacement");
    let f = vr("reaction_force");
    let n = vr("intact_bonds");
    let s = vr("structure");
    let mut real = [0.0];
    let mut int = [0];
    let mut boolean = [0];
    let mut string = [null::<c_char>()];
    unsafe {
        refused(&fmu, fmi2GetReal(fmu.c, null(), 1, real.as_mut_ptr()), "vr");
        refused(&fmu, fmi2GetReal(fmu.c, &f, 1, null_mut()), "value");
        refused(
            &fmu,
            fmi2GetInteger(fmu.c, null(), 1, int.as_mut_ptr()),
            "vr",
        );
        refused(&fmu, fmi2GetInteger(fmu.c, &n, 1, null_mut()), "value");
        refused(
            &fmu,
            fmi2GetBoolean(fmu.c, null(), 1, boolean.as_mut_ptr()),
            "vr",
        );
        refused(&fmu, fmi2GetBoolean(fmu.c, &f, 1, null_mut()), "value");
        refused(
            &fmu,
            fmi2GetString(fmu.c, null(), 1, string.as_mut_ptr()),
            "vr",
        );
        refused(&fmu, fmi2GetString(fmu.c, &s, 1, null_mut()), "value");
        refused(&fmu, fmi2SetReal(fmu.c, null(), 1, &1e-6), "vr");
        refused(&fmu, fmi2SetReal(fmu.c, &u, 1, null()), "value");
        refused(&fmu, fmi2SetInteger(fmu.c, null(), 1, &1), "vr");
        refused(&fmu, fmi2SetInteger(fmu.c, &n, 1, null()), "value");
        refused(&fmu, fmi2SetBoolean(fmu.c, null(), 1, &1), "vr");
        refused(&fmu, fmi2SetBoolean(fmu.c, &f, 1, null()), "value");
        refused(&fmu, fmi2SetString(fmu.c, null(), 1, string.as_ptr()), "vr");
        refused(&fmu, fmi2SetString(fmu.c, &s, 1, null()), "value");
        // A NULL string inside the array.
        refused(
            &fmu,
            fmi2SetString(fmu.c, &s, 1, string.as_ptr()),
            "value[i]",
        );
        let order = 1;
        refused(
            &fmu,
            fmi2SetRealInputDerivatives(fmu.c, null(), 1, &order, &0.0),
            "vr",
        );
        refused(
            &fmu,
            fmi2SetRealInputDerivatives(fmu.c, &u, 1, null(), &0.0),
            "order",
        );
        refused(
            &fmu,
            fmi2SetRealInputDerivatives(fmu.c, &u, 1, &order, null()),
            "value",
        );
        refused(&fmu, fmi2SetDebugLogging(fmu.c, 1, 1, null()), "categories");
        let no_name = [null::<c_char>()];
        refused(
            &fmu,
            fmi2SetDebugLogging(fmu.c, 1, 1, no_name.as_ptr()),
            "categories[i]",
        );
        // Invalid UTF-8 in a string argument.
        let bad = [c"\xff\xfe".as_ptr()];
        refused(&fmu, fmi2SetString(fmu.c, &s, 1, bad.as_ptr()), "UTF-8");

        // FMU state functions.
        refused(&fmu, fmi2GetFMUstate(fmu.c, null_mut()), "FMUstate");
        let (status, state) = fmu.get_state();
        assert_eq!(status, OK);
        refused(
            &fmu,
            fmi2SerializedFMUstateSize(fmu.c, state, null_mut()),
            "size",
        );
        refused(
            &fmu,
            fmi2SerializeFMUstate(fmu.c, state, null_mut(), 16),
            "serializedState",
        );
        // Zero bytes cannot hold the state: the size is checked.
        refused(
            &fmu,
            fmi2SerializeFMUstate(fmu.c, state, null_mut(), 0),
            "fmi2SerializedFMUstateSize",
        );
        let mut out: fmi2FMUstate = null_mut();
        refused(
            &fmu,
            fmi2DeSerializeFMUstate(fmu.c, null(), 16, &mut out),
            "serializedState",
        );
        refused(
            &fmu,
            fmi2DeSerializeFMUstate(fmu.c, null(), 0, &mut out),
            "truncated",
        );
        let (_, bytes) = fmu.serialize(state);
        refused(
            &fmu,
            fmi2DeSerializeFMUstate(fmu.c, bytes.as_ptr().cast(), bytes.len(), null_mut()),
            "FMUstate",
        );
        refused(&fmu, fmi2SetFMUstate(fmu.c, null_mut()), "not an FMU state");
        // Status functions without a place for the answer.
        refused(
            &fmu,
            fmi2GetRealStatus(fmu.c, fmi2StatusKind_fmi2LastSuccessfulTime, null_mut()),
            "value",
        );
        refused(
            &fmu,
            fmi2GetBooleanStatus(fmu.c, fmi2StatusKind_fmi2Terminated, null_mut()),
            "value",
        );
        refused(&fmu, fmi2GetRealStatus(fmu.c, 99, &mut real[0]), "99");
        assert_eq!(fmu.free_state(state), OK);
    }
    // Nothing changed, and the instance works.
    assert_eq!(fmu.outputs(), before);
    fmu.ramp(3, 1e-3, 1e-3);
    assert!(fmu.real("reaction_force") > 0.0);
}

#[test]
fn null_component_is_refused_everywhere() {
    let c = null_mut::<c_void>();
    let mut x = 0.0;
    let mut i = 0;
    let mut state: fmi2FMUstate = null_mut();
    let mut size = 0usize;
    let mut st: Status = OK;
    unsafe {
        let statuses = [
            fmi2SetDebugLogging(c, 1, 0, null()),
            fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0),
            fmi2EnterInitializationMode(c),
            fmi2ExitInitializationMode(c),
            fmi2Terminate(c),
            fmi2Reset(c),
            fmi2GetReal(c, null(), 0, null_mut()),
            fmi2GetInteger(c, null(), 0, null_mut()),
            fmi2GetBoolean(c, null(), 0, null_mut()),
            fmi2GetString(c, null(), 0, null_mut()),
            fmi2SetReal(c, null(), 0, null()),
            fmi2SetInteger(c, null(), 0, null()),
            fmi2SetBoolean(c, null(), 0, null()),
            fmi2SetString(c, null(), 0, null()),
            fmi2GetFMUstate(c, &mut state),
            fmi2SetFMUstate(c, state),
            fmi2FreeFMUstate(c, &mut state),
            fmi2SerializedFMUstateSize(c, state, &mut size),
            fmi2SerializeFMUstate(c, state, null_mut(), 0),
            fmi2DeSerializeFMUstate(c, null(), 0, &mut state),
            fmi2GetDirectionalDerivative(c, null(), 0, null(), 0, null(), null_mut()),
            fmi2SetRealInputDerivatives(c, null(), 0, null(), null()),
            fmi2GetRealOutputDerivatives(c, null(), 0, null(), null_mut()),
            fmi2DoStep(c, 0.0, 1e-3, 0),
            fmi2CancelStep(c),
            fmi2GetStatus(c, 0, &mut st),
            fmi2GetRealStatus(c, 2, &mut x),
            fmi2GetIntegerStatus(c, 0, &mut i),
            fmi2GetBooleanStatus(c, 3, &mut i),
            fmi2GetStringStatus(c, 1, &mut null()),
        ];
        assert!(statuses.iter().all(|&s| s == ERROR), "{statuses:?}");
        fmi2FreeInstance(c);
    }
}

#[test]
fn instantiate_refuses_null_arguments() {
    let guid = CString::new(variables::guid()).unwrap();
    let callbacks = fmi2CallbackFunctions {
        logger: None,
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: null_mut(),
    };
    let uri = c"file:///tmp";
    let co = fmi2Type_fmi2CoSimulation;
    unsafe {
        // No callbacks, no GUID, no instance name: refused (NULL), never a crash.
        assert!(
            fmi2Instantiate(c"a".as_ptr(), co, guid.as_ptr(), uri.as_ptr(), null(), 0, 0).is_null()
        );
        assert!(
            fmi2Instantiate(c"a".as_ptr(), co, null(), uri.as_ptr(), &callbacks, 0, 1).is_null()
        );
        assert!(
            fmi2Instantiate(null(), co, guid.as_ptr(), uri.as_ptr(), &callbacks, 0, 1).is_null()
        );
        // No resource location: accepted (built-in structures need no resources), and a
        // NULL logger is simply not called.
        let c = fmi2Instantiate(c"a".as_ptr(), co, guid.as_ptr(), null(), &callbacks, 0, 1);
        assert!(!c.is_null());
        assert_eq!(fmi2DoStep(c, 0.0, 1e-3, 0), ERROR);
        fmi2FreeInstance(c);
    }
}
