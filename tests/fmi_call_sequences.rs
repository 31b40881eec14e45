//! Every FMI function called in every state of the Co-Simulation state machine (issue 4,
//! item 4): refused with fmi2Error and an "illegal call sequence" message where the FMI 2.0
//! standard forbids it (section 4.2.4, the table of the CS state machine), accepted where it
//! allows it; the state does not change on a refusal. Plus fmi2FreeInstance(NULL), double
//! terminate and reset after an error.
//!
//! The table of allowed states is written here from the standard, independently of
//! `FmiFunction::is_allowed_in`, and the two are compared as well.
//!
//! Every `unsafe` block in this file calls an exported function on a live instance
//! (`fmu.c`, freed only by `Fmu::free`) with arrays holding the announced number of elements
//! and writable out-pointers, which is the whole safety contract of the FMI functions.
#![allow(clippy::undocumented_unsafe_blocks)]

mod fmi_common;

use std::ffi::c_char;

use agglomerate_fmu::fmi::c_types::{
    fmi2FMUstate, fmi2Integer, fmi2Real, fmi2StatusKind_fmi2DoStepStatus,
    fmi2StatusKind_fmi2LastSuccessfulTime, fmi2StatusKind_fmi2PendingStatus,
    fmi2StatusKind_fmi2Terminated,
};
use agglomerate_fmu::fmi::exports::*;
use agglomerate_fmu::fmi::{FmiFunction, State};
use fmi_common::*;

/// The states an instance can be brought to through the C ABI.
const STATES: [State; 5] = [
    State::Instantiated,
    State::InitializationMode,
    State::StepComplete,
    State::Terminated,
    State::Error,
];

/// The allowed states of each function, from the FMI 2.0 CS state machine table (states
/// start/end, stepInProgress, stepFailed, stepCanceled and fatal do not occur here).
fn allowed_by_the_standard(f: FmiFunction) -> &'static [State] {
    use FmiFunction::*;
    use State::*;
    const ALL: &[State] = &[
        Instantiated,
        InitializationMode,
        StepComplete,
        Terminated,
        Error,
    ];
    match f {
        GetTypesPlatform
        | GetVersion
        | SetDebugLogging
        | FreeInstance
        | Reset
        | GetFMUstate
        | SetFMUstate
        | FreeFMUstate
        | SerializedFMUstateSize
        | SerializeFMUstate
        | DeSerializeFMUstate => ALL,
        Instantiate => &[],
        SetupExperiment | EnterInitializationMode => &[Instantiated],
        ExitInitializationMode => &[InitializationMode],
        Terminate | DoStep => &[StepComplete],
        GetReal | GetInteger | GetBoolean | GetString | GetDirectionalDerivative => {
            &[InitializationMode, StepComplete, Terminated, Error]
        }
        SetReal | SetInteger | SetBoolean | SetString | SetRealInputDerivatives => {
            &[Instantiated, InitializationMode, StepComplete]
        }
        GetRealOutputDerivatives => &[StepComplete, Terminated, Error],
        CancelStep => &[], // only in stepInProgress, which a synchronous FMU never enters
        GetStatus | GetRealStatus | GetIntegerStatus | GetBooleanStatus | GetStringStatus => {
            &[StepComplete, Terminated]
        }
    }
}

/// A fresh doublet instance brought to `state`. The Error state is reached the way a user
/// would meet it: the VTK output folder is replaced by a file after initialization, so the
/// export after the next (computed) step fails.
fn instance_in(state: State) -> Fmu {
    let fmu = Fmu::new(false);
    fmu.set_params(&[("structure", "doublet")]);
    let dir = std::env::temp_dir().join(format!(
        "agglo_seq_{}_{:?}",
        std::process::id(),
        std::thread::current().id()
    ));
    if state == State::Error {
        std::fs::create_dir_all(&dir).unwrap();
        fmu.set_params(&[("vtk_output_dir", path_str(&dir))]);
    }
    if state == State::Instantiated {
        return fmu;
    }
    assert_eq!(fmu.enter_init(), OK);
    if state == State::InitializationMode {
        return fmu;
    }
    assert_eq!(fmu.exit_init(), OK, "{}", fmu.last_message());
    match state {
        State::StepComplete => {}
        State::Terminated => {
            fmu.ramp(1, 1e-3, 1e-3);
            assert_eq!(fmu.terminate(), OK);
        }
        State::Error => {
            std::fs::remove_dir_all(&dir).unwrap();
            std::fs::write(&dir, "not a folder").unwrap();
            assert_eq!(fmu.do_step(0.0, 1e-3), ERROR);
            let msg = fmu.last_message();
            assert!(
                msg.contains(path_str(&dir)) && msg.contains("Error state"),
                "{msg}"
            );
            std::fs::remove_file(&dir).ok();
        }
        _ => unreachable!(),
    }
    std::fs::remove_dir_all(&dir).ok();
    fmu.clear_logs();
    fmu
}

/// Which state the instance is in, from three calls that change nothing: GetReal and
/// SetReal with zero elements and GetRealStatus (the pattern of legal / illegal differs for
/// each of the five states).
fn probe(fmu: &Fmu) -> State {
    let get = fmu.get_real(&[]).0 == OK;
    let set = fmu.set_real(&[], &[]) == OK;
    let status = fmu.last_successful_time().0 == OK;
    fmu.clear_logs();
    match (get, set, status) {
        (false, true, false) => State::Instantiated,
        (true, true, false) => State::InitializationMode,
        (true, true, true) => State::StepComplete,
        (true, false, true) => State::Terminated,
        (true, false, false) => State::Error,
        other => panic!("unexpected probe pattern {other:?}"),
    }
}

/// Calls `f` on `fmu` with valid arguments; returns the status and the state expected after
/// an accepted call made in `state`, and a substring of the message expected when the call
/// is accepted but not OK.
fn call(fmu: &mut Fmu, f: FmiFunction, state: State) -> (Status, State) {
    use FmiFunction::*;
    let u = vr("platen_displacement");
    match f {
        SetDebugLogging => (
            unsafe { fmi2SetDebugLogging(fmu.c, 1, 0, std::ptr::null()) },
            state,
        ),
        SetupExperiment => (fmu.setup(Some(1.0)), state),
        EnterInitializationMode => (fmu.enter_init(), State::InitializationMode),
        ExitInitializationMode => (fmu.exit_init(), State::StepComplete),
        Terminate => (fmu.terminate(), State::Terminated),
        Reset => (fmu.reset(), State::Instantiated),
        GetReal => (fmu.get_real(&[vr("reaction_force")]).0, state),
        GetInteger => (fmu.get_integer(&[vr("intact_bonds")]).0, state),
        GetBoolean => (
            unsafe { fmi2GetBoolean(fmu.c, std::ptr::null(), 0, std::ptr::null_mut()) },
            state,
        ),
        GetString => (fmu.get_string(&[vr("structure")]).0, state),
        SetReal => (fmu.set_real(&[u], &[0.0]), state),
        SetInteger => (fmu.set_integer(&[], &[]), state),
        SetBoolean => (
            unsafe { fmi2SetBoolean(fmu.c, std::ptr::null(), 0, std::ptr::null()) },
            state,
        ),
        SetString => (fmu.set_string(&[], &[]), state),
        GetFMUstate => (fmu.get_state().0, state),
        SetFMUstate => {
            let (s, h) = fmu.get_state();
            assert_eq!(s, OK);
            (fmu.set_state(h), state)
        }
        FreeFMUstate => {
            let (s, h) = fmu.get_state();
            assert_eq!(s, OK);
            (fmu.free_state(h), state)
        }
        SerializedFMUstateSize => {
            let (s, h) = fmu.get_state();
            assert_eq!(s, OK);
            let mut n = 0usize;
            (
                unsafe { fmi2SerializedFMUstateSize(fmu.c, h, &mut n) },
                state,
            )
        }
        SerializeFMUstate => {
            let (s, h) = fmu.get_state();
            assert_eq!(s, OK);
            let mut n = 0usize;
            assert_eq!(unsafe { fmi2SerializedFMUstateSize(fmu.c, h, &mut n) }, OK);
            let mut buf = vec![0 as c_char; n];
            (
                unsafe { fmi2SerializeFMUstate(fmu.c, h, buf.as_mut_ptr(), n) },
                state,
            )
        }
        DeSerializeFMUstate => {
            let (s, h) = fmu.get_state();
            assert_eq!(s, OK);
            let (s, bytes) = fmu.serialize(h);
            assert_eq!(s, OK);
            (fmu.deserialize(&bytes).0, state)
        }
        GetDirectionalDerivative => {
            let mut dv = [0.0 as fmi2Real];
            let (unknown, known) = (vr("reaction_force"), u);
            (
                unsafe {
                    fmi2GetDirectionalDerivative(
                        fmu.c,
                        &unknown,
                        1,
                        &known,
                        1,
                        &1.0,
                        dv.as_mut_ptr(),
                    )
                },
                state,
            )
        }
        SetRealInputDerivatives => {
            let order: fmi2Integer = 1;
            (
                unsafe { fmi2SetRealInputDerivatives(fmu.c, &u, 1, &order, &0.0) },
                state,
            )
        }
        GetRealOutputDerivatives => {
            let order: fmi2Integer = 1;
            let mut v = 0.0;
            let f_vr = vr("reaction_force");
            (
                unsafe { fmi2GetRealOutputDerivatives(fmu.c, &f_vr, 1, &order, &mut v) },
                state,
            )
        }
        DoStep => (fmu.do_step(0.0, 1e-3), state),
        CancelStep => (unsafe { fmi2CancelStep(fmu.c) }, state),
        GetStatus => {
            let mut v = OK;
            (
                unsafe { fmi2GetStatus(fmu.c, fmi2StatusKind_fmi2DoStepStatus, &mut v) },
                state,
            )
        }
        GetRealStatus => {
            let mut v = 0.0;
            (
                unsafe { fmi2GetRealStatus(fmu.c, fmi2StatusKind_fmi2LastSuccessfulTime, &mut v) },
                state,
            )
        }
        GetIntegerStatus => {
            let mut v = 0;
            (
                unsafe { fmi2GetIntegerStatus(fmu.c, fmi2StatusKind_fmi2PendingStatus, &mut v) },
                state,
            )
        }
        GetBooleanStatus => {
            let mut v = 0;
            (
                unsafe { fmi2GetBooleanStatus(fmu.c, fmi2StatusKind_fmi2Terminated, &mut v) },
                state,
            )
        }
        GetStringStatus => {
            let mut v = std::ptr::null();
            (
                unsafe { fmi2GetStringStatus(fmu.c, fmi2StatusKind_fmi2PendingStatus, &mut v) },
                state,
            )
        }
        FreeInstance => {
            fmu.free();
            (OK, state)
        }
        GetTypesPlatform | GetVersion | Instantiate => unreachable!("no component argument"),
    }
}

/// The status of an accepted call when it is not OK, and a substring of its message.
fn accepted_but_not_ok(f: FmiFunction) -> Option<(Status, &'static str)> {
    use FmiFunction::*;
    match f {
        GetDirectionalDerivative => Some((ERROR, "directional derivatives are not provided")),
        GetRealOutputDerivatives => Some((ERROR, "output derivatives are not provided")),
        GetStatus | GetIntegerStatus | GetStringStatus => Some((DISCARD, "is not available")),
        _ => None,
    }
}

#[test]
fn every_function_in_every_state() {
    let mut checked = 0;
    let mut refused = 0;
    for f in FmiFunction::ALL {
        if matches!(
            f,
            FmiFunction::GetTypesPlatform | FmiFunction::GetVersion | FmiFunction::Instantiate
        ) {
            continue;
        }
        for state in STATES {
            let allowed = allowed_by_the_standard(f).contains(&state);
            assert_eq!(
                f.is_allowed_in(state),
                allowed,
                "the crate's table disagrees with the standard for {} in {state:?}",
                f.name()
            );
            let mut fmu = instance_in(state);
            assert_eq!(probe(&fmu), state, "setup of {state:?}");
            let (status, next) = call(&mut fmu, f, state);
            let logs = fmu.logs();
            let context = format!("{} in {state:?}: status {status}, log {logs:?}", f.name());
            checked += 1;
            if !allowed {
                refused += 1;
                assert_eq!(status, ERROR, "{context}");
                assert_eq!(logs.len(), 1, "{context}");
                assert_eq!(logs[0].1, "logStatusError", "{context}");
                let expected = format!("{}: illegal call sequence", f.name());
                assert!(logs[0].2.starts_with(&expected), "{context}");
                assert!(logs[0].2.contains(&format!("{state:?}")), "{context}");
                assert_eq!(
                    probe(&fmu),
                    state,
                    "a refused call changes nothing: {context}"
                );
                continue;
            }
            if f == FmiFunction::FreeInstance {
                continue;
            }
            assert!(
                !logs.iter().any(|m| m.2.contains("illegal call sequence")),
                "{context}"
            );
            match accepted_but_not_ok(f) {
                Some((expected, text)) => {
                    assert_eq!(status, expected, "{context}");
                    assert!(logs.iter().any(|m| m.2.contains(text)), "{context}");
                }
                None => assert_eq!(status, OK, "{context}"),
            }
            assert_eq!(probe(&fmu), next, "state after {context}");
        }
    }
    // 31 functions with a component x 5 states.
    assert_eq!(checked, 155);
    eprintln!("{checked} (function, state) pairs, {refused} refused as illegal call sequences");
}

#[test]
fn free_instance_null_double_terminate_and_reset_after_error() {
    // SAFETY: NULL is explicitly a no-op; NULL components are refused without dereferencing.
    unsafe {
        fmi2FreeInstance(std::ptr::null_mut());
        assert_eq!(fmi2DoStep(std::ptr::null_mut(), 0.0, 1e-3, 0), ERROR);
        assert_eq!(fmi2Terminate(std::ptr::null_mut()), ERROR);
        let mut state: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(fmi2GetFMUstate(std::ptr::null_mut(), &mut state), ERROR);
    }

    // Double terminate: the second is an illegal call sequence, the first result stays.
    let fmu = instance_in(State::StepComplete);
    fmu.ramp(3, 1e-3, 1e-3);
    let before = fmu.outputs();
    assert_eq!(fmu.terminate(), OK);
    assert_eq!(fmu.terminate(), ERROR);
    assert!(fmu.last_message().contains("illegal call sequence"));
    assert_eq!(probe(&fmu), State::Terminated);
    assert_eq!(fmu.outputs(), before);

    // Reset after an error: back to Instantiated, and a full run gives the results of a
    // fresh instance.
    let fresh = instance_in(State::StepComplete);
    fresh.ramp(5, 1e-3, 1e-3);
    let expected = fresh.outputs();
    let fmu = instance_in(State::Error);
    assert_eq!(fmu.do_step(1e-3, 1e-3), ERROR);
    assert!(fmu.last_message().contains("illegal call sequence"));
    assert_eq!(fmu.reset(), OK);
    assert_eq!(probe(&fmu), State::Instantiated);
    assert_eq!(fmu.enter_init(), OK);
    let (status, s) = fmu.get_string(&[vr("structure"), vr("vtk_output_dir")]);
    assert_eq!(status, OK);
    assert_eq!(
        s,
        ["cubic_tetrahedral", ""],
        "reset restores the start values"
    );
    fmu.set_params(&[("structure", "doublet")]);
    assert_eq!(fmu.exit_init(), OK);
    fmu.ramp(5, 1e-3, 1e-3);
    assert_eq!(fmu.outputs(), expected);

    // Double free is not detectable in general, but freeing after reset and in every state
    // is fine (checked in `every_function_in_every_state`); GetVersion needs no instance.
    // SAFETY: static strings.
    unsafe {
        assert_eq!(
            std::ffi::CStr::from_ptr(fmi2GetVersion()).to_str().unwrap(),
            "2.0"
        );
        assert_eq!(
            std::ffi::CStr::from_ptr(fmi2GetTypesPlatform())
                .to_str()
                .unwrap(),
            "default"
        );
    }
}
