//! The 34 FMI 2.0 co-simulation entry points (unprefixed names, standard C types).
//!
//! Every function checks its pointers, checks the call against the state table, and runs its
//! body under `catch_unwind`: a panic becomes fmi2Error (NULL from Instantiate), is logged, and
//! puts the instance into the error state. Nothing unwinds into the host.
#![allow(
    non_snake_case,
    clippy::missing_safety_doc,
    clippy::not_unsafe_ptr_arg_deref
)]

use super::instance::{
    Fail, INSTANCE_MAGIC, Instance, SNAPSHOT_MAGIC, Snapshot, deserialize, serialize,
};
use super::logging::{self, LogSink};
use super::state_machine::{Func, State, allowed, c_name};
use super::types::*;
use super::variables;
use std::ffi::CStr;
use std::panic::{AssertUnwindSafe, catch_unwind};

pub(super) fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic payload".into()
    }
}

/// Resolves the component pointer; None for NULL or a pointer that is not a live instance.
pub(super) unsafe fn instance<'a>(c: fmi2Component) -> Option<&'a mut Instance> {
    if c.is_null() {
        return None;
    }
    // SAFETY: the master passes back what fmi2Instantiate returned; the magic rejects
    // freed or foreign pointers in most cases.
    let inst = unsafe { &mut *(c as *mut Instance) };
    (inst.magic == INSTANCE_MAGIC).then_some(inst)
}

/// The guard around every function that takes a component.
fn guarded(
    c: fmi2Component,
    f: Func,
    body: impl FnOnce(&mut Instance) -> Result<fmi2Status, Fail>,
) -> fmi2Status {
    let Some(inst) = (unsafe { instance(c) }) else {
        return fmi2Error;
    };
    if inst.api != "fmi2" {
        inst.log.log(
            fmi2Error,
            logging::ERROR,
            &format!(
                "{}: the instance was made by fmi3InstantiateCoSimulation",
                c_name(f)
            ),
        );
        return fmi2Error;
    }
    if !allowed(f, inst.state) {
        inst.log.log(
            fmi2Error,
            logging::ERROR,
            &format!(
                "{}: Illegal call sequence (state {:?})",
                c_name(f),
                inst.state
            ),
        );
        return fmi2Error;
    }
    if inst.log.events_on() {
        inst.log.log(fmi2OK, logging::EVENTS, &c_name(f));
    }
    match catch_unwind(AssertUnwindSafe(|| body(&mut *inst))) {
        Ok(Ok(s)) => s,
        Ok(Err(Fail::Arg(msg))) => {
            inst.log
                .log(fmi2Error, logging::ERROR, &format!("{}: {msg}", c_name(f)));
            fmi2Error
        }
        Ok(Err(Fail::Error(msg))) => {
            inst.state = State::Error;
            inst.log
                .log(fmi2Error, logging::ERROR, &format!("{}: {msg}", c_name(f)));
            fmi2Error
        }
        Err(p) => {
            inst.state = State::Error;
            inst.log.log(
                fmi2Error,
                logging::ERROR,
                &format!("{}: internal error (panic): {}", c_name(f), panic_text(&*p)),
            );
            fmi2Error
        }
    }
}

/// A slice from a C array; a NULL array is accepted only when n = 0.
pub(super) unsafe fn slice<'a, T>(p: *const T, n: usize, what: &str) -> Result<&'a [T], Fail> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err(Fail::Arg(format!("{what} is NULL with n = {n}")));
    }
    // SAFETY: the master guarantees n valid elements.
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

pub(super) unsafe fn slice_mut<'a, T>(
    p: *mut T,
    n: usize,
    what: &str,
) -> Result<&'a mut [T], Fail> {
    if n == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err(Fail::Arg(format!("{what} is NULL with n = {n}")));
    }
    // SAFETY: the master guarantees n writable elements.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

pub(super) unsafe fn string(p: fmi2String, what: &str) -> Result<String, Fail> {
    if p.is_null() {
        return Err(Fail::Arg(format!("{what} is NULL")));
    }
    // SAFETY: a NUL-terminated string from the master.
    Ok(unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
}

pub(super) unsafe fn snapshot<'a>(p: fmi2FMUstate) -> Result<&'a mut Snapshot, Fail> {
    if p.is_null() {
        return Err(Fail::Arg("FMUstate is NULL".into()));
    }
    // SAFETY: created by fmi2GetFMUstate / fmi2DeSerializeFMUstate of this library.
    let s = unsafe { &mut *(p as *mut Snapshot) };
    if s.magic != SNAPSHOT_MAGIC {
        return Err(Fail::Arg("FMUstate is not a live state of this FMU".into()));
    }
    Ok(s)
}

// ---------------------------------------------------------------- common functions

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetTypesPlatform() -> *const fmi2Char {
    c"default".as_ptr()
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetVersion() -> *const fmi2Char {
    c"2.0".as_ptr()
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetDebugLogging(
    c: fmi2Component,
    loggingOn: fmi2Boolean,
    nCategories: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    guarded(c, Func::SetDebugLogging, |inst| {
        let cats = unsafe { slice(categories, nCategories, "categories")? };
        let names = cats
            .iter()
            .map(|&p| unsafe { string(p, "category") })
            .collect::<Result<Vec<_>, _>>()?;
        inst.log
            .set_debug(loggingOn != fmi2False, &names)
            .map_err(Fail::Arg)?;
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2Instantiate(
    instanceName: fmi2String,
    fmuType: fmi2Type,
    fmuGUID: fmi2String,
    fmuResourceLocation: fmi2String,
    functions: *const fmi2CallbackFunctions,
    visible: fmi2Boolean,
    loggingOn: fmi2Boolean,
) -> fmi2Component {
    let _ = visible;
    let r = catch_unwind(|| -> fmi2Component {
        if functions.is_null() {
            return std::ptr::null_mut();
        }
        // Copy the callbacks out: the struct is only valid during this call.
        let (logger, env) = unsafe { ((*functions).logger, (*functions).componentEnvironment) };
        if logger.is_none() {
            return std::ptr::null_mut();
        }
        let name = if instanceName.is_null() {
            String::new()
        } else {
            unsafe { CStr::from_ptr(instanceName) }
                .to_string_lossy()
                .into_owned()
        };
        let log = LogSink::new(logger, env, &name, loggingOn != fmi2False);
        if name.is_empty() {
            log.log(
                fmi2Error,
                logging::ERROR,
                "fmi2Instantiate: instanceName is NULL or empty",
            );
            return std::ptr::null_mut();
        }
        if fmuType != fmi2CoSimulation {
            log.log(
                fmi2Error,
                logging::ERROR,
                &format!(
                    "fmi2Instantiate: fmuType = {fmuType}: this FMU supports co-simulation only"
                ),
            );
            return std::ptr::null_mut();
        }
        let guid = variables::guid();
        let given = if fmuGUID.is_null() {
            "(NULL)".to_string()
        } else {
            unsafe { CStr::from_ptr(fmuGUID) }
                .to_string_lossy()
                .into_owned()
        };
        if given != guid {
            log.log(
                fmi2Error,
                logging::ERROR,
                &format!("fmi2Instantiate: Wrong GUID {given}, expected {guid}"),
            );
            return std::ptr::null_mut();
        }
        let loc = if fmuResourceLocation.is_null() {
            None
        } else {
            Some(
                unsafe { CStr::from_ptr(fmuResourceLocation) }
                    .to_string_lossy()
                    .into_owned(),
            )
        };
        let inst = Instance::new(log, loc.as_deref());
        if let Err(e) = inst.resources() {
            // Not fatal here: only a scene relative to the resources needs them.
            inst.log.log(
                fmi2Warning,
                logging::WARNING,
                &format!("fmi2Instantiate: {e}"),
            );
        }
        inst.log.log(fmi2OK, logging::EVENTS, "fmi2Instantiate");
        Box::into_raw(Box::new(inst)) as fmi2Component
    });
    r.unwrap_or(std::ptr::null_mut())
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2FreeInstance(c: fmi2Component) {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        let Some(inst) = (unsafe { instance(c) }) else {
            return;
        };
        if inst.api != "fmi2" || !allowed(Func::FreeInstance, inst.state) {
            inst.log.log(
                fmi2Error,
                logging::ERROR,
                &format!(
                    "fmi2FreeInstance: Illegal call sequence (state {:?})",
                    inst.state
                ),
            );
            return;
        }
        inst.log.log(fmi2OK, logging::EVENTS, "fmi2FreeInstance");
        inst.magic = 0;
        // SAFETY: created by Box::into_raw in fmi2Instantiate; the magic was cleared first.
        drop(unsafe { Box::from_raw(c as *mut Instance) });
    }));
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetupExperiment(
    c: fmi2Component,
    toleranceDefined: fmi2Boolean,
    tolerance: fmi2Real,
    startTime: fmi2Real,
    stopTimeDefined: fmi2Boolean,
    stopTime: fmi2Real,
) -> fmi2Status {
    guarded(c, Func::SetupExperiment, |inst| {
        if toleranceDefined != fmi2False {
            inst.log.log(
                fmi2OK,
                logging::EVENTS,
                &format!(
                    "tolerance {tolerance} ignored: the solver tolerance is the parameter tolerance"
                ),
            );
        }
        inst.setup_experiment(
            startTime,
            (stopTimeDefined != fmi2False).then_some(stopTime),
        )
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    guarded(c, Func::EnterInitializationMode, |inst| {
        inst.state = State::InitializationMode;
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
    guarded(c, Func::ExitInitializationMode, |inst| {
        inst.exit_initialization_mode()
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
    guarded(c, Func::Terminate, |inst| {
        inst.state = State::Terminated;
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
    guarded(c, Func::Reset, |inst| {
        inst.reset();
        Ok(fmi2OK)
    })
}

// ---------------------------------------------------------------- getters and setters

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Real,
) -> fmi2Status {
    guarded(c, Func::GetReal, |inst| {
        let vr = unsafe { slice(vr, nvr, "vr")? };
        let out = unsafe { slice_mut(value, nvr, "value")? };
        inst.get_real(vr, out)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Integer,
) -> fmi2Status {
    guarded(c, Func::GetInteger, |inst| {
        let vr = unsafe { slice(vr, nvr, "vr")? };
        let out = unsafe { slice_mut(value, nvr, "value")? };
        inst.get_integer(vr, out)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    guarded(c, Func::GetBoolean, |_| {
        let vr = unsafe { slice(vr, nvr, "vr")? };
        unsafe { slice_mut(value, nvr, "value")? };
        match vr.first() {
            Some(v) => Err(Fail::Arg(format!(
                "value reference {v} is not a Boolean variable of this FMU (it has none)"
            ))),
            None => Ok(fmi2OK),
        }
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2String,
) -> fmi2Status {
    guarded(c, Func::GetString, |inst| {
        let vr = unsafe { slice(vr, nvr, "vr")? };
        let out = unsafe { slice_mut(value, nvr, "value")? };
        let ptrs = inst.get_string(vr)?;
        out.copy_from_slice(&ptrs);
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Real,
) -> fmi2Status {
    guarded(c, Func::SetReal, |inst| {
        let vr = unsafe { slice(vr, nvr, "vr")? };
        let v = unsafe { slice(value, nvr, "value")? };
        inst.set_real(vr, v)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Integer,
) -> fmi2Status {
    guarded(c, Func::SetInteger, |inst| {
        let vr = unsafe { slice(vr, nvr, "vr")? };
        let v = unsafe { slice(value, nvr, "value")? };
        inst.set_integer(vr, v)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Boolean,
) -> fmi2Status {
    guarded(c, Func::SetBoolean, |_| {
        let vr = unsafe { slice(vr, nvr, "vr")? };
        unsafe { slice(value, nvr, "value")? };
        match vr.first() {
            Some(v) => Err(Fail::Arg(format!(
                "value reference {v} is not a Boolean variable of this FMU (it has none)"
            ))),
            None => Ok(fmi2OK),
        }
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2String,
) -> fmi2Status {
    guarded(c, Func::SetString, |inst| {
        let vr = unsafe { slice(vr, nvr, "vr")? };
        let v = unsafe { slice(value, nvr, "value")? };
        let v = v
            .iter()
            .map(|&p| unsafe { string(p, "string value") })
            .collect::<Result<Vec<_>, _>>()?;
        inst.set_string(vr, &v)
    })
}

// ---------------------------------------------------------------- FMU state

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetFMUstate(c: fmi2Component, FMUstate: *mut fmi2FMUstate) -> fmi2Status {
    guarded(c, Func::GetFMUstate, |inst| {
        if FMUstate.is_null() {
            return Err(Fail::Arg("FMUstate is NULL".into()));
        }
        let snap = inst.snapshot()?;
        let slot = unsafe { &mut *FMUstate };
        if slot.is_null() {
            *slot = Box::into_raw(Box::new(snap)) as fmi2FMUstate;
        } else {
            // Overwrite the previous state in place (spec §2.1.8).
            *unsafe { snapshot(*slot)? } = snap;
        }
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetFMUstate(c: fmi2Component, FMUstate: fmi2FMUstate) -> fmi2Status {
    guarded(c, Func::SetFMUstate, |inst| {
        let s = unsafe { snapshot(FMUstate)? };
        inst.restore(s)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2FreeFMUstate(c: fmi2Component, FMUstate: *mut fmi2FMUstate) -> fmi2Status {
    guarded(c, Func::FreeFMUstate, |_| {
        if FMUstate.is_null() {
            return Err(Fail::Arg("FMUstate is NULL".into()));
        }
        let slot = unsafe { &mut *FMUstate };
        if slot.is_null() {
            return Ok(fmi2OK);
        }
        let s = unsafe { snapshot(*slot)? };
        s.magic = 0;
        // SAFETY: created by Box::into_raw in GetFMUstate or DeSerializeFMUstate.
        drop(unsafe { Box::from_raw(*slot as *mut Snapshot) });
        *slot = std::ptr::null_mut();
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2SerializedFMUstateSize(
    c: fmi2Component,
    FMUstate: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    guarded(c, Func::SerializedFMUstateSize, |inst| {
        if size.is_null() {
            return Err(Fail::Arg("size is NULL".into()));
        }
        let s = unsafe { snapshot(FMUstate)? };
        let n = serialize(s, &inst.guid)?.len();
        unsafe { *size = n };
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2SerializeFMUstate(
    c: fmi2Component,
    FMUstate: fmi2FMUstate,
    serializedState: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    guarded(c, Func::SerializeFMUstate, |inst| {
        let s = unsafe { snapshot(FMUstate)? };
        let bytes = serialize(s, &inst.guid)?;
        if size != bytes.len() {
            return Err(Fail::Arg(format!(
                "size = {size}, but the serialized state has {} bytes (ask fmi2SerializedFMUstateSize)",
                bytes.len()
            )));
        }
        let out = unsafe { slice_mut(serializedState as *mut u8, size, "serializedState")? };
        out.copy_from_slice(&bytes);
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2DeSerializeFMUstate(
    c: fmi2Component,
    serializedState: *const fmi2Byte,
    size: usize,
    FMUstate: *mut fmi2FMUstate,
) -> fmi2Status {
    guarded(c, Func::DeSerializeFMUstate, |inst| {
        if FMUstate.is_null() {
            return Err(Fail::Arg("FMUstate is NULL".into()));
        }
        let b = unsafe { slice(serializedState as *const u8, size, "serializedState")? };
        let snap = deserialize(b, &inst.guid)?;
        let slot = unsafe { &mut *FMUstate };
        if slot.is_null() {
            *slot = Box::into_raw(Box::new(snap)) as fmi2FMUstate;
        } else {
            *unsafe { snapshot(*slot)? } = snap;
        }
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetDirectionalDerivative(
    c: fmi2Component,
    vUnknown_ref: *const fmi2ValueReference,
    nUnknown: usize,
    vKnown_ref: *const fmi2ValueReference,
    nKnown: usize,
    dvKnown: *const fmi2Real,
    dvUnknown: *mut fmi2Real,
) -> fmi2Status {
    let _ = (
        vUnknown_ref,
        nUnknown,
        vKnown_ref,
        nKnown,
        dvKnown,
        dvUnknown,
    );
    guarded(c, Func::GetDirectionalDerivative, |_| {
        Err(Fail::Arg(
            "not supported (providesDirectionalDerivative = false)".into(),
        ))
    })
}

// ---------------------------------------------------------------- co-simulation

#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetRealInputDerivatives(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    order: *const fmi2Integer,
    value: *const fmi2Real,
) -> fmi2Status {
    guarded(c, Func::SetRealInputDerivatives, |inst| {
        let vr = unsafe { slice(vr, nvr, "vr")? };
        let o = unsafe { slice(order, nvr, "order")? };
        let v = unsafe { slice(value, nvr, "value")? };
        inst.set_input_derivatives(vr, o, v)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetRealOutputDerivatives(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    order: *const fmi2Integer,
    value: *mut fmi2Real,
) -> fmi2Status {
    let _ = (vr, nvr, order, value);
    guarded(c, Func::GetRealOutputDerivatives, |_| {
        Err(Fail::Arg(
            "not supported (maxOutputDerivativeOrder = 0)".into(),
        ))
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2DoStep(
    c: fmi2Component,
    currentCommunicationPoint: fmi2Real,
    communicationStepSize: fmi2Real,
    noSetFMUStatePriorToCurrentPoint: fmi2Boolean,
) -> fmi2Status {
    let _ = noSetFMUStatePriorToCurrentPoint;
    guarded(c, Func::DoStep, |inst| {
        inst.do_step(currentCommunicationPoint, communicationStepSize)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
    // Reachable only in stepInProgress, which a synchronous FMU never enters.
    guarded(c, Func::CancelStep, |_| {
        Err(Fail::Arg("no asynchronous step to cancel".into()))
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Status,
) -> fmi2Status {
    guarded(c, Func::GetStatus, |inst| {
        if value.is_null() {
            return Err(Fail::Arg("value is NULL".into()));
        }
        inst.log.log(
            fmi2Discard,
            logging::DISCARD,
            &format!("fmi2GetStatus({s}): no asynchronous step, status not available"),
        );
        Ok(fmi2Discard)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetRealStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Real,
) -> fmi2Status {
    guarded(c, Func::GetRealStatus, |inst| {
        if value.is_null() {
            return Err(Fail::Arg("value is NULL".into()));
        }
        if s == fmi2LastSuccessfulTime {
            unsafe { *value = inst.last_successful_time };
            Ok(fmi2OK)
        } else {
            Err(Fail::Arg(format!(
                "status kind {s} has no real value (only fmi2LastSuccessfulTime)"
            )))
        }
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetIntegerStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Integer,
) -> fmi2Status {
    guarded(c, Func::GetIntegerStatus, |_| {
        if value.is_null() {
            return Err(Fail::Arg("value is NULL".into()));
        }
        Err(Fail::Arg(format!("status kind {s} has no integer value")))
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetBooleanStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    guarded(c, Func::GetBooleanStatus, |inst| {
        if value.is_null() {
            return Err(Fail::Arg("value is NULL".into()));
        }
        if s == fmi2Terminated {
            unsafe { *value = if inst.terminated { fmi2True } else { fmi2False } };
            Ok(fmi2OK)
        } else {
            Err(Fail::Arg(format!(
                "status kind {s} has no boolean value (only fmi2Terminated)"
            )))
        }
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetStringStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2String,
) -> fmi2Status {
    guarded(c, Func::GetStringStatus, |_| {
        if value.is_null() {
            return Err(Fail::Arg("value is NULL".into()));
        }
        Err(Fail::Arg(format!(
            "status kind {s} has no string value (no asynchronous step)"
        )))
    })
}
