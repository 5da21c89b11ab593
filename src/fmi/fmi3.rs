//! The FMI 3.0 entry points: every function `fmi3Functions.h` declares (unprefixed names,
//! standard C types), for a co-simulation FMU over the same [`Instance`], model, variable
//! table and FMU-state serialization as FMI 2.0.
//!
//! Every function checks its pointers, checks the call against the 3.0 state table
//! ([`super::state_machine3`]), and runs its body under `catch_unwind`: a panic becomes
//! fmi3Error (NULL from an instantiate function), is logged, and puts the instance into the
//! error state. Nothing unwinds into the host.
//!
//! Variables: the scalars of [`variables::VARIABLES`] under their 2.0 names and value
//! references (Real is Float64, Integer is Int32), and the arrays of [`variables::ARRAYS`]
//! beside them. In Get/Set, `nValues` must be the sum of the sizes of the variables (1 for a
//! scalar, 3 for an array). Not supported, each returning fmi3Error with a message: model
//! exchange and scheduled execution, Event Mode, configuration mode (no structural
//! parameters), clocks, intermediate update, dependencies, directional/adjoint and output
//! derivatives; the FMU has no Float32, Int8..Int64 (but Int32), UInt*, Boolean, Binary or
//! Clock variables.
#![allow(
    non_snake_case,
    clippy::missing_safety_doc,
    clippy::not_unsafe_ptr_arg_deref,
    clippy::too_many_arguments
)]

use super::fmi2::{instance, panic_text, slice, slice_mut, snapshot, string};
use super::instance::{Fail, Instance, Snapshot, deserialize, serialize};
use super::logging::{self, LogSink};
use super::state_machine::State;
use super::state_machine3::{Func3, Interface, State3, allowed, allowed_mask, c_name, interface};
use super::types3::*;
use super::variables::{self, Type};
use std::ffi::CStr;
use std::panic::{AssertUnwindSafe, catch_unwind};

/// The guard around every function that takes an instance.
fn guarded(
    c: fmi3Instance,
    f: Func3,
    body: impl FnOnce(&mut Instance) -> Result<fmi3Status, Fail>,
) -> fmi3Status {
    let Some(inst) = (unsafe { instance(c) }) else {
        return fmi3Error;
    };
    if inst.api != "fmi3" {
        inst.log.log(
            fmi3Error,
            logging::ERROR,
            &format!("{}: the instance was made by fmi2Instantiate", c_name(f)),
        );
        return fmi3Error;
    }
    let state = State3::of(inst.state);
    if allowed_mask(f) == 0 {
        let what = match interface(f) {
            Interface::ModelExchange => "a model exchange function",
            _ => "a scheduled execution function",
        };
        inst.log.log(
            fmi3Error,
            logging::ERROR,
            &format!(
                "{}: {what}; this FMU supports co-simulation only (state {state:?})",
                c_name(f)
            ),
        );
        return fmi3Error;
    }
    if !allowed(f, state) {
        inst.log.log(
            fmi3Error,
            logging::ERROR,
            &format!("{}: Illegal call sequence (state {state:?})", c_name(f)),
        );
        return fmi3Error;
    }
    if inst.log.events_on() {
        inst.log.log(fmi3OK, logging::EVENTS, &c_name(f));
    }
    match catch_unwind(AssertUnwindSafe(|| body(&mut *inst))) {
        Ok(Ok(s)) => s,
        Ok(Err(Fail::Arg(msg))) => {
            inst.log
                .log(fmi3Error, logging::ERROR, &format!("{}: {msg}", c_name(f)));
            fmi3Error
        }
        Ok(Err(Fail::Error(msg))) => {
            inst.state = State::Error;
            inst.log
                .log(fmi3Error, logging::ERROR, &format!("{}: {msg}", c_name(f)));
            fmi3Error
        }
        Err(p) => {
            inst.state = State::Error;
            inst.log.log(
                fmi3Error,
                logging::ERROR,
                &format!("{}: internal error (panic): {}", c_name(f), panic_text(&*p)),
            );
            fmi3Error
        }
    }
}

/// The FMI 3 type name of a value reference, if it names a variable.
fn type_of(vr: fmi3ValueReference) -> Option<(&'static str, &'static str)> {
    if vr == variables::TIME_VR {
        return Some(("time", "Float64"));
    }
    if let Some(a) = variables::lookup_array(vr) {
        return Some((a.name, "Float64"));
    }
    let v = variables::VARIABLES.get(vr as usize)?;
    let t = match v.ty {
        Type::Real => "Float64",
        Type::Integer => "Int32",
        Type::String => "String",
    };
    Some((v.name, t))
}

/// "value reference 7 is not a Float32 variable of this FMU (it is young, a Float64)".
fn not_of_type(vr: fmi3ValueReference, ty: &str) -> Fail {
    Fail::Arg(match type_of(vr) {
        Some((name, t)) => format!(
            "value reference {vr} is not a {ty} variable of this FMU (it is {name}, a {t}: use fmi3Get{t}/fmi3Set{t})"
        ),
        None => format!("value reference {vr} is not a variable of this FMU"),
    })
}

/// The size check of every Get/Set: `nValues` must be the sum of the variables' sizes.
fn check_sizes(names: &[(String, usize)], n_values: usize) -> Result<(), Fail> {
    let need: usize = names.iter().map(|n| n.1).sum();
    if need == n_values {
        return Ok(());
    }
    let list: Vec<String> = names
        .iter()
        .map(|(n, k)| {
            if *k == 1 {
                n.clone()
            } else {
                format!("{n}[{k}]")
            }
        })
        .collect();
    let (what, verb) = if list.len() == 1 {
        ("the variable", "holds")
    } else {
        ("the variables", "hold")
    };
    let plural = if need == 1 { "" } else { "s" };
    Err(Fail::Arg(format!(
        "nValues = {n_values} does not match the value references: {what} {} {verb} {need} value{plural}",
        list.join(", ")
    )))
}

/// Expands the value references of a Float64 or Int32 call into the scalar value references
/// of the instance (an array into its elements), checking the types and `nValues`. For a Set,
/// arrays (outputs) are refused here with their own name.
fn expand(
    vrs: &[fmi3ValueReference],
    n_values: usize,
    ty: Type,
    set: bool,
    test_hooks: bool,
) -> Result<Vec<fmi3ValueReference>, Fail> {
    let tname = if ty == Type::Real { "Float64" } else { "Int32" };
    let mut out = Vec::with_capacity(n_values);
    let mut names = Vec::with_capacity(vrs.len());
    for &vr in vrs {
        if ty == Type::Real {
            if let Some(a) = variables::lookup_array(vr) {
                if set {
                    return Err(Fail::Arg(format!(
                        "variable {} (value reference {vr}) is an output and cannot be set",
                        a.name
                    )));
                }
                out.extend(a.element_vrs());
                names.push((a.name.to_string(), 3));
                continue;
            }
        }
        if ty == Type::Real && vr == variables::TIME_VR {
            if set {
                return Err(Fail::Arg(format!(
                    "variable time (value reference {vr}) is the independent variable and cannot be set"
                )));
            }
            out.push(vr);
            names.push(("time".to_string(), 1));
            continue;
        }
        if set && test_hooks && ty == Type::Integer && vr == variables::TEST_PANIC_VR {
            out.push(vr);
            names.push(("test hook".to_string(), 1));
            continue;
        }
        let v = variables::lookup(vr, ty).ok_or_else(|| not_of_type(vr, tname))?;
        out.push(vr);
        names.push((v.name.to_string(), 1));
    }
    check_sizes(&names, n_values)?;
    Ok(out)
}

/// Get/Set of a type the FMU has no variables of: any value reference is an error.
fn none_of_type(vrs: &[fmi3ValueReference], n_values: usize, ty: &str) -> Result<(), Fail> {
    if let Some(&vr) = vrs.first() {
        return Err(not_of_type(vr, ty));
    }
    check_sizes(&[], n_values)
}

/// The body of a Get/Set of a type without variables: pointer checks, then the refusal.
fn no_values<T>(
    vrs: *const fmi3ValueReference,
    n_vrs: usize,
    values: *const T,
    n_values: usize,
    ty: &str,
) -> Result<fmi3Status, Fail> {
    let vr = unsafe { slice(vrs, n_vrs, "valueReferences")? };
    unsafe { slice(values, n_values, "values")? };
    none_of_type(vr, n_values, ty)?;
    Ok(fmi3OK)
}

/// Refuses NaN and infinite values naming the variable (before anything is stored).
fn check_finite(vrs: &[fmi3ValueReference], vals: &[f64]) -> Result<(), Fail> {
    for (&vr, &x) in vrs.iter().zip(vals) {
        if !x.is_finite() {
            let name = type_of(vr).map_or("?", |t| t.0);
            return Err(Fail::Arg(format!(
                "variable {name} (value reference {vr}): value {x} is not finite"
            )));
        }
    }
    Ok(())
}

// ---------------------------------------------------------------- common functions

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetVersion() -> *const fmi3Char {
    c"3.0".as_ptr()
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetDebugLogging(
    instance: fmi3Instance,
    loggingOn: fmi3Boolean,
    nCategories: usize,
    categories: *const fmi3String,
) -> fmi3Status {
    guarded(instance, Func3::SetDebugLogging, |inst| {
        let cats = unsafe { slice(categories, nCategories, "categories")? };
        let names = cats
            .iter()
            .map(|&p| unsafe { string(p, "category") })
            .collect::<Result<Vec<_>, _>>()?;
        inst.log.set_debug(loggingOn, &names).map_err(Fail::Arg)?;
        Ok(fmi3OK)
    })
}

fn c_text(p: fmi3String) -> Option<String> {
    if p.is_null() {
        None
    } else {
        Some(unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
    }
}

/// Logs the refusal of an instantiate function through the master's callback, if any.
fn refuse(
    logMessage: fmi3LogMessageCallback,
    env: fmi3InstanceEnvironment,
    name: &str,
    msg: &str,
) -> fmi3Instance {
    LogSink::new3(logMessage, env, name, true).log(fmi3Error, logging::ERROR, msg);
    std::ptr::null_mut()
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3InstantiateModelExchange(
    instanceName: fmi3String,
    instantiationToken: fmi3String,
    resourcePath: fmi3String,
    visible: fmi3Boolean,
    loggingOn: fmi3Boolean,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
) -> fmi3Instance {
    let _ = (instantiationToken, resourcePath, visible, loggingOn);
    catch_unwind(|| {
        let name = c_text(instanceName).unwrap_or_default();
        refuse(
            logMessage,
            instanceEnvironment,
            &name,
            "fmi3InstantiateModelExchange: this FMU supports co-simulation only (no <ModelExchange> in modelDescription.xml)",
        )
    })
    .unwrap_or(std::ptr::null_mut())
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3InstantiateScheduledExecution(
    instanceName: fmi3String,
    instantiationToken: fmi3String,
    resourcePath: fmi3String,
    visible: fmi3Boolean,
    loggingOn: fmi3Boolean,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
    clockUpdate: fmi3ClockUpdateCallback,
    lockPreemption: fmi3LockPreemptionCallback,
    unlockPreemption: fmi3UnlockPreemptionCallback,
) -> fmi3Instance {
    let _ = (
        instantiationToken,
        resourcePath,
        visible,
        loggingOn,
        clockUpdate,
        lockPreemption,
        unlockPreemption,
    );
    catch_unwind(|| {
        let name = c_text(instanceName).unwrap_or_default();
        refuse(
            logMessage,
            instanceEnvironment,
            &name,
            "fmi3InstantiateScheduledExecution: this FMU supports co-simulation only (no <ScheduledExecution> in modelDescription.xml)",
        )
    })
    .unwrap_or(std::ptr::null_mut())
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3InstantiateCoSimulation(
    instanceName: fmi3String,
    instantiationToken: fmi3String,
    resourcePath: fmi3String,
    visible: fmi3Boolean,
    loggingOn: fmi3Boolean,
    eventModeUsed: fmi3Boolean,
    earlyReturnAllowed: fmi3Boolean,
    requiredIntermediateVariables: *const fmi3ValueReference,
    nRequiredIntermediateVariables: usize,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
    intermediateUpdate: fmi3IntermediateUpdateCallback,
) -> fmi3Instance {
    // The FMU never returns early (mightReturnEarlyFromDoStep = false) and never calls
    // intermediateUpdate (providesIntermediateUpdate = false).
    let _ = (
        visible,
        earlyReturnAllowed,
        requiredIntermediateVariables,
        intermediateUpdate,
    );
    let r = catch_unwind(|| -> fmi3Instance {
        let name = c_text(instanceName).unwrap_or_default();
        let env = instanceEnvironment;
        let fail = |msg: String| {
            refuse(
                logMessage,
                env,
                &name,
                &format!("fmi3InstantiateCoSimulation: {msg}"),
            )
        };
        if name.trim().is_empty() {
            return fail("instanceName is NULL or empty".into());
        }
        let token = variables::instantiation_token();
        let given = c_text(instantiationToken).unwrap_or_else(|| "(NULL)".into());
        if given != token {
            return fail(format!(
                "Wrong instantiationToken {given}, expected {token}"
            ));
        }
        if eventModeUsed {
            return fail(
                "eventModeUsed = true, but this FMU has no Event Mode (hasEventMode = false)"
                    .into(),
            );
        }
        if nRequiredIntermediateVariables > 0 {
            return fail(format!(
                "nRequiredIntermediateVariables = {nRequiredIntermediateVariables}, but this FMU has no intermediate update (providesIntermediateUpdate = false)"
            ));
        }
        let log = LogSink::new3(logMessage, env, &name, loggingOn);
        let path = c_text(resourcePath);
        let inst = Instance::new3(log, path.as_deref());
        if let Err(e) = inst.resources() {
            // Not fatal here: only a scene relative to the resources needs them.
            inst.log.log(
                fmi3Warning,
                logging::WARNING,
                &format!("fmi3InstantiateCoSimulation: {e}"),
            );
        }
        inst.log
            .log(fmi3OK, logging::EVENTS, "fmi3InstantiateCoSimulation");
        Box::into_raw(Box::new(inst)) as fmi3Instance
    });
    r.unwrap_or(std::ptr::null_mut())
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3FreeInstance(instance: fmi3Instance) {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        let Some(inst) = (unsafe { super::fmi2::instance(instance) }) else {
            return;
        };
        let state = State3::of(inst.state);
        if inst.api != "fmi3" || !allowed(Func3::FreeInstance, state) {
            inst.log.log(
                fmi3Error,
                logging::ERROR,
                &format!("fmi3FreeInstance: Illegal call sequence (state {state:?})"),
            );
            return;
        }
        inst.log.log(fmi3OK, logging::EVENTS, "fmi3FreeInstance");
        inst.magic = 0;
        // SAFETY: created by Box::into_raw in fmi3InstantiateCoSimulation; the magic was
        // cleared first.
        drop(unsafe { Box::from_raw(instance as *mut Instance) });
    }));
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3EnterInitializationMode(
    instance: fmi3Instance,
    toleranceDefined: fmi3Boolean,
    tolerance: fmi3Float64,
    startTime: fmi3Float64,
    stopTimeDefined: fmi3Boolean,
    stopTime: fmi3Float64,
) -> fmi3Status {
    guarded(instance, Func3::EnterInitializationMode, |inst| {
        if toleranceDefined {
            inst.log.log(
                fmi3OK,
                logging::EVENTS,
                &format!(
                    "tolerance {tolerance} ignored: the solver tolerance is the parameter tolerance"
                ),
            );
        }
        inst.setup_experiment(startTime, stopTimeDefined.then_some(stopTime))?;
        inst.state = State::InitializationMode;
        Ok(fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3ExitInitializationMode(instance: fmi3Instance) -> fmi3Status {
    guarded(instance, Func3::ExitInitializationMode, |inst| {
        inst.exit_initialization_mode()
    })
}

const NO_EVENT_MODE: &str =
    "this FMU has no Event Mode (hasEventMode = false; instantiated with eventModeUsed = false)";

#[unsafe(no_mangle)]
pub extern "C" fn fmi3EnterEventMode(instance: fmi3Instance) -> fmi3Status {
    guarded(instance, Func3::EnterEventMode, |_| {
        Err(Fail::Arg(NO_EVENT_MODE.into()))
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3Terminate(instance: fmi3Instance) -> fmi3Status {
    guarded(instance, Func3::Terminate, |inst| {
        inst.state = State::Terminated;
        Ok(fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3Reset(instance: fmi3Instance) -> fmi3Status {
    guarded(instance, Func3::Reset, |inst| {
        inst.reset();
        Ok(fmi3OK)
    })
}

// ---------------------------------------------------------------- getters and setters

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetFloat64(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Float64,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::GetFloat64, |inst| {
        let vr = unsafe { slice(valueReferences, nValueReferences, "valueReferences")? };
        let scalars = expand(vr, nValues, Type::Real, false, false)?;
        let out = unsafe { slice_mut(values, nValues, "values")? };
        if !scalars.contains(&variables::TIME_VR) {
            return inst.get_real(&scalars, out);
        }
        let rest: Vec<_> = scalars
            .iter()
            .copied()
            .filter(|&v| v != variables::TIME_VR)
            .collect();
        let mut got = vec![0.0; rest.len()];
        inst.get_real(&rest, &mut got)?;
        let mut got = got.into_iter();
        for (o, &v) in out.iter_mut().zip(&scalars) {
            *o = if v == variables::TIME_VR {
                inst.time
            } else {
                got.next().expect("one value per non-time reference")
            };
        }
        Ok(fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetFloat64(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Float64,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::SetFloat64, |inst| {
        let vr = unsafe { slice(valueReferences, nValueReferences, "valueReferences")? };
        let scalars = expand(vr, nValues, Type::Real, true, false)?;
        let v = unsafe { slice(values, nValues, "values")? };
        check_finite(&scalars, v)?;
        inst.set_real(&scalars, v)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetInt32(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Int32,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::GetInt32, |inst| {
        let vr = unsafe { slice(valueReferences, nValueReferences, "valueReferences")? };
        let scalars = expand(vr, nValues, Type::Integer, false, false)?;
        let out = unsafe { slice_mut(values, nValues, "values")? };
        inst.get_integer(&scalars, out)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetInt32(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Int32,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::SetInt32, |inst| {
        let vr = unsafe { slice(valueReferences, nValueReferences, "valueReferences")? };
        let hooks = std::env::var(variables::TEST_PANIC_ENV).as_deref() == Ok("1");
        let scalars = expand(vr, nValues, Type::Integer, true, hooks)?;
        let v = unsafe { slice(values, nValues, "values")? };
        inst.set_integer(&scalars, v)
    })
}

/// The String value references (one value each), checked.
fn string_vrs(vrs: &[fmi3ValueReference], n_values: usize) -> Result<(), Fail> {
    let mut names = Vec::new();
    for &vr in vrs {
        let v = variables::lookup(vr, Type::String).ok_or_else(|| not_of_type(vr, "String"))?;
        names.push((v.name.to_string(), 1));
    }
    check_sizes(&names, n_values)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetString(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3String,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::GetString, |inst| {
        let vr = unsafe { slice(valueReferences, nValueReferences, "valueReferences")? };
        string_vrs(vr, nValues)?;
        let out = unsafe { slice_mut(values, nValues, "values")? };
        let ptrs = inst.get_string(vr)?;
        out.copy_from_slice(&ptrs);
        Ok(fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetString(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3String,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::SetString, |inst| {
        let vr = unsafe { slice(valueReferences, nValueReferences, "valueReferences")? };
        string_vrs(vr, nValues)?;
        let v = unsafe { slice(values, nValues, "values")? };
        let v = v
            .iter()
            .map(|&p| unsafe { string(p, "string value") })
            .collect::<Result<Vec<_>, _>>()?;
        inst.set_string(vr, &v)
    })
}

// Getters and setters of the types the FMU has no variables of (written out, not generated
// by a macro, so that cbindgen sees them): any value reference is an error naming it.

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetFloat32(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Float32,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::GetFloat32, |_| {
        no_values(
            valueReferences,
            nValueReferences,
            values,
            nValues,
            "Float32",
        )
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetFloat32(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Float32,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::SetFloat32, |_| {
        no_values(
            valueReferences,
            nValueReferences,
            values,
            nValues,
            "Float32",
        )
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetInt8(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Int8,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::GetInt8, |_| {
        no_values(valueReferences, nValueReferences, values, nValues, "Int8")
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetInt8(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Int8,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::SetInt8, |_| {
        no_values(valueReferences, nValueReferences, values, nValues, "Int8")
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetUInt8(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3UInt8,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::GetUInt8, |_| {
        no_values(valueReferences, nValueReferences, values, nValues, "UInt8")
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetUInt8(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3UInt8,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::SetUInt8, |_| {
        no_values(valueReferences, nValueReferences, values, nValues, "UInt8")
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetInt16(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Int16,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::GetInt16, |_| {
        no_values(valueReferences, nValueReferences, values, nValues, "Int16")
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetInt16(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Int16,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::SetInt16, |_| {
        no_values(valueReferences, nValueReferences, values, nValues, "Int16")
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetUInt16(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3UInt16,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::GetUInt16, |_| {
        no_values(valueReferences, nValueReferences, values, nValues, "UInt16")
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetUInt16(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3UInt16,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::SetUInt16, |_| {
        no_values(valueReferences, nValueReferences, values, nValues, "UInt16")
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetUInt32(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3UInt32,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::GetUInt32, |_| {
        no_values(valueReferences, nValueReferences, values, nValues, "UInt32")
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetUInt32(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3UInt32,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::SetUInt32, |_| {
        no_values(valueReferences, nValueReferences, values, nValues, "UInt32")
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetInt64(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Int64,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::GetInt64, |_| {
        no_values(valueReferences, nValueReferences, values, nValues, "Int64")
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetInt64(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Int64,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::SetInt64, |_| {
        no_values(valueReferences, nValueReferences, values, nValues, "Int64")
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetUInt64(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3UInt64,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::GetUInt64, |_| {
        no_values(valueReferences, nValueReferences, values, nValues, "UInt64")
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetUInt64(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3UInt64,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::SetUInt64, |_| {
        no_values(valueReferences, nValueReferences, values, nValues, "UInt64")
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetBoolean(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Boolean,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::GetBoolean, |_| {
        no_values(
            valueReferences,
            nValueReferences,
            values,
            nValues,
            "Boolean",
        )
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetBoolean(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Boolean,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::SetBoolean, |_| {
        no_values(
            valueReferences,
            nValueReferences,
            values,
            nValues,
            "Boolean",
        )
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetBinary(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    valueSizes: *mut usize,
    values: *mut fmi3Binary,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::GetBinary, |_| {
        let vr = unsafe { slice(valueReferences, nValueReferences, "valueReferences")? };
        unsafe { slice_mut(valueSizes, nValues, "valueSizes")? };
        unsafe { slice_mut(values, nValues, "values")? };
        none_of_type(vr, nValues, "Binary")?;
        Ok(fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetBinary(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    valueSizes: *const usize,
    values: *const fmi3Binary,
    nValues: usize,
) -> fmi3Status {
    guarded(instance, Func3::SetBinary, |_| {
        let vr = unsafe { slice(valueReferences, nValueReferences, "valueReferences")? };
        unsafe { slice(valueSizes, nValues, "valueSizes")? };
        unsafe { slice(values, nValues, "values")? };
        none_of_type(vr, nValues, "Binary")?;
        Ok(fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetClock(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Clock,
) -> fmi3Status {
    guarded(instance, Func3::GetClock, |_| {
        let vr = unsafe { slice(valueReferences, nValueReferences, "valueReferences")? };
        unsafe { slice_mut(values, nValueReferences, "values")? };
        none_of_type(vr, 0, "Clock")?;
        Ok(fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetClock(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Clock,
) -> fmi3Status {
    guarded(instance, Func3::SetClock, |_| {
        let vr = unsafe { slice(valueReferences, nValueReferences, "valueReferences")? };
        unsafe { slice(values, nValueReferences, "values")? };
        none_of_type(vr, 0, "Clock")?;
        Ok(fmi3OK)
    })
}

// ---------------------------------------------------------------- dependencies

const NO_DEPENDENCIES: &str = "not supported (providesPerElementDependencies = false; modelDescription.xml declares no dependencies, so every output depends on every input)";

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetNumberOfVariableDependencies(
    instance: fmi3Instance,
    valueReference: fmi3ValueReference,
    nDependencies: *mut usize,
) -> fmi3Status {
    let _ = nDependencies;
    guarded(instance, Func3::GetNumberOfVariableDependencies, |_| {
        Err(Fail::Arg(format!(
            "value reference {valueReference}: {NO_DEPENDENCIES}"
        )))
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetVariableDependencies(
    instance: fmi3Instance,
    dependent: fmi3ValueReference,
    elementIndicesOfDependent: *mut usize,
    independents: *mut fmi3ValueReference,
    elementIndicesOfIndependents: *mut usize,
    dependencyKinds: *mut fmi3DependencyKind,
    nDependencies: usize,
) -> fmi3Status {
    let _ = (
        elementIndicesOfDependent,
        independents,
        elementIndicesOfIndependents,
        dependencyKinds,
        nDependencies,
    );
    guarded(instance, Func3::GetVariableDependencies, |_| {
        Err(Fail::Arg(format!(
            "value reference {dependent}: {NO_DEPENDENCIES}"
        )))
    })
}

// ---------------------------------------------------------------- FMU state

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetFMUState(
    instance: fmi3Instance,
    FMUState: *mut fmi3FMUState,
) -> fmi3Status {
    guarded(instance, Func3::GetFMUState, |inst| {
        if FMUState.is_null() {
            return Err(Fail::Arg("FMUState is NULL".into()));
        }
        let snap = inst.snapshot()?;
        let slot = unsafe { &mut *FMUState };
        if slot.is_null() {
            *slot = Box::into_raw(Box::new(snap)) as fmi3FMUState;
        } else {
            // Overwrite the previous state in place.
            *unsafe { snapshot(*slot)? } = snap;
        }
        Ok(fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetFMUState(instance: fmi3Instance, FMUState: fmi3FMUState) -> fmi3Status {
    guarded(instance, Func3::SetFMUState, |inst| {
        let s = unsafe { snapshot(FMUState)? };
        inst.restore(s)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3FreeFMUState(
    instance: fmi3Instance,
    FMUState: *mut fmi3FMUState,
) -> fmi3Status {
    guarded(instance, Func3::FreeFMUState, |_| {
        if FMUState.is_null() {
            return Err(Fail::Arg("FMUState is NULL".into()));
        }
        let slot = unsafe { &mut *FMUState };
        if slot.is_null() {
            return Ok(fmi3OK);
        }
        let s = unsafe { snapshot(*slot)? };
        s.magic = 0;
        // SAFETY: created by Box::into_raw in GetFMUState or DeserializeFMUState.
        drop(unsafe { Box::from_raw(*slot as *mut Snapshot) });
        *slot = std::ptr::null_mut();
        Ok(fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SerializedFMUStateSize(
    instance: fmi3Instance,
    FMUState: fmi3FMUState,
    size: *mut usize,
) -> fmi3Status {
    guarded(instance, Func3::SerializedFMUStateSize, |inst| {
        if size.is_null() {
            return Err(Fail::Arg("size is NULL".into()));
        }
        let s = unsafe { snapshot(FMUState)? };
        let n = serialize(s, &inst.guid)?.len();
        unsafe { *size = n };
        Ok(fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SerializeFMUState(
    instance: fmi3Instance,
    FMUState: fmi3FMUState,
    serializedState: *mut fmi3Byte,
    size: usize,
) -> fmi3Status {
    guarded(instance, Func3::SerializeFMUState, |inst| {
        let s = unsafe { snapshot(FMUState)? };
        let bytes = serialize(s, &inst.guid)?;
        if size != bytes.len() {
            return Err(Fail::Arg(format!(
                "size = {size}, but the serialized state has {} bytes (ask fmi3SerializedFMUStateSize)",
                bytes.len()
            )));
        }
        let out = unsafe { slice_mut(serializedState, size, "serializedState")? };
        out.copy_from_slice(&bytes);
        Ok(fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3DeserializeFMUState(
    instance: fmi3Instance,
    serializedState: *const fmi3Byte,
    size: usize,
    FMUState: *mut fmi3FMUState,
) -> fmi3Status {
    guarded(instance, Func3::DeserializeFMUState, |inst| {
        if FMUState.is_null() {
            return Err(Fail::Arg("FMUState is NULL".into()));
        }
        let b = unsafe { slice(serializedState, size, "serializedState")? };
        let snap = deserialize(b, &inst.guid)?;
        let slot = unsafe { &mut *FMUState };
        if slot.is_null() {
            *slot = Box::into_raw(Box::new(snap)) as fmi3FMUState;
        } else {
            *unsafe { snapshot(*slot)? } = snap;
        }
        Ok(fmi3OK)
    })
}

// ---------------------------------------------------------------- derivatives

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetDirectionalDerivative(
    instance: fmi3Instance,
    unknowns: *const fmi3ValueReference,
    nUnknowns: usize,
    knowns: *const fmi3ValueReference,
    nKnowns: usize,
    seed: *const fmi3Float64,
    nSeed: usize,
    sensitivity: *mut fmi3Float64,
    nSensitivity: usize,
) -> fmi3Status {
    let _ = (
        unknowns,
        nUnknowns,
        knowns,
        nKnowns,
        seed,
        nSeed,
        sensitivity,
        nSensitivity,
    );
    guarded(instance, Func3::GetDirectionalDerivative, |_| {
        Err(Fail::Arg(
            "not supported (providesDirectionalDerivatives = false)".into(),
        ))
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetAdjointDerivative(
    instance: fmi3Instance,
    unknowns: *const fmi3ValueReference,
    nUnknowns: usize,
    knowns: *const fmi3ValueReference,
    nKnowns: usize,
    seed: *const fmi3Float64,
    nSeed: usize,
    sensitivity: *mut fmi3Float64,
    nSensitivity: usize,
) -> fmi3Status {
    let _ = (
        unknowns,
        nUnknowns,
        knowns,
        nKnowns,
        seed,
        nSeed,
        sensitivity,
        nSensitivity,
    );
    guarded(instance, Func3::GetAdjointDerivative, |_| {
        Err(Fail::Arg(
            "not supported (providesAdjointDerivatives = false)".into(),
        ))
    })
}

// ---------------------------------------------------------------- configuration mode

const NO_STRUCTURAL: &str =
    "this FMU has no structural parameters (no causality = \"structuralParameter\")";

#[unsafe(no_mangle)]
pub extern "C" fn fmi3EnterConfigurationMode(instance: fmi3Instance) -> fmi3Status {
    guarded(instance, Func3::EnterConfigurationMode, |_| {
        Err(Fail::Arg(NO_STRUCTURAL.into()))
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3ExitConfigurationMode(instance: fmi3Instance) -> fmi3Status {
    guarded(instance, Func3::ExitConfigurationMode, |_| {
        Err(Fail::Arg(NO_STRUCTURAL.into()))
    })
}

// ---------------------------------------------------------------- clocks

fn no_clocks(vrs: *const fmi3ValueReference, n: usize) -> Result<fmi3Status, Fail> {
    let vr = unsafe { slice(vrs, n, "valueReferences")? };
    Err(match vr.first() {
        Some(&v) => not_of_type(v, "Clock"),
        None => Fail::Arg("this FMU has no clocks".into()),
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetIntervalDecimal(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    intervals: *mut fmi3Float64,
    qualifiers: *mut fmi3IntervalQualifier,
) -> fmi3Status {
    let _ = (intervals, qualifiers);
    guarded(instance, Func3::GetIntervalDecimal, |_| {
        no_clocks(valueReferences, nValueReferences)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetIntervalFraction(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    counters: *mut fmi3UInt64,
    resolutions: *mut fmi3UInt64,
    qualifiers: *mut fmi3IntervalQualifier,
) -> fmi3Status {
    let _ = (counters, resolutions, qualifiers);
    guarded(instance, Func3::GetIntervalFraction, |_| {
        no_clocks(valueReferences, nValueReferences)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetShiftDecimal(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    shifts: *mut fmi3Float64,
) -> fmi3Status {
    let _ = shifts;
    guarded(instance, Func3::GetShiftDecimal, |_| {
        no_clocks(valueReferences, nValueReferences)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetShiftFraction(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    counters: *mut fmi3UInt64,
    resolutions: *mut fmi3UInt64,
) -> fmi3Status {
    let _ = (counters, resolutions);
    guarded(instance, Func3::GetShiftFraction, |_| {
        no_clocks(valueReferences, nValueReferences)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetIntervalDecimal(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    intervals: *const fmi3Float64,
) -> fmi3Status {
    let _ = intervals;
    guarded(instance, Func3::SetIntervalDecimal, |_| {
        no_clocks(valueReferences, nValueReferences)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetIntervalFraction(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    counters: *const fmi3UInt64,
    resolutions: *const fmi3UInt64,
) -> fmi3Status {
    let _ = (counters, resolutions);
    guarded(instance, Func3::SetIntervalFraction, |_| {
        no_clocks(valueReferences, nValueReferences)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetShiftDecimal(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    shifts: *const fmi3Float64,
) -> fmi3Status {
    let _ = shifts;
    guarded(instance, Func3::SetShiftDecimal, |_| {
        no_clocks(valueReferences, nValueReferences)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetShiftFraction(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    counters: *const fmi3UInt64,
    resolutions: *const fmi3UInt64,
) -> fmi3Status {
    let _ = (counters, resolutions);
    guarded(instance, Func3::SetShiftFraction, |_| {
        no_clocks(valueReferences, nValueReferences)
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3EvaluateDiscreteStates(instance: fmi3Instance) -> fmi3Status {
    guarded(instance, Func3::EvaluateDiscreteStates, |_| {
        Err(Fail::Arg(NO_EVENT_MODE.into()))
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3UpdateDiscreteStates(
    instance: fmi3Instance,
    discreteStatesNeedUpdate: *mut fmi3Boolean,
    terminateSimulation: *mut fmi3Boolean,
    nominalsOfContinuousStatesChanged: *mut fmi3Boolean,
    valuesOfContinuousStatesChanged: *mut fmi3Boolean,
    nextEventTimeDefined: *mut fmi3Boolean,
    nextEventTime: *mut fmi3Float64,
) -> fmi3Status {
    let _ = (
        discreteStatesNeedUpdate,
        terminateSimulation,
        nominalsOfContinuousStatesChanged,
        valuesOfContinuousStatesChanged,
        nextEventTimeDefined,
        nextEventTime,
    );
    guarded(instance, Func3::UpdateDiscreteStates, |_| {
        Err(Fail::Arg(NO_EVENT_MODE.into()))
    })
}

// ---------------------------------------------------------------- model exchange (refused)

/// A model-exchange or scheduled-execution function: the table allows it in no state, so the
/// guard refuses it with a message before the body could run.
fn not_co_simulation(instance: fmi3Instance, f: Func3) -> fmi3Status {
    guarded(instance, f, |_| {
        Err(Fail::Arg("not a co-simulation function".into()))
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3EnterContinuousTimeMode(instance: fmi3Instance) -> fmi3Status {
    not_co_simulation(instance, Func3::EnterContinuousTimeMode)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3CompletedIntegratorStep(
    instance: fmi3Instance,
    noSetFMUStatePriorToCurrentPoint: fmi3Boolean,
    enterEventMode: *mut fmi3Boolean,
    terminateSimulation: *mut fmi3Boolean,
) -> fmi3Status {
    let _ = (
        noSetFMUStatePriorToCurrentPoint,
        enterEventMode,
        terminateSimulation,
    );
    not_co_simulation(instance, Func3::CompletedIntegratorStep)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetTime(instance: fmi3Instance, time: fmi3Float64) -> fmi3Status {
    let _ = time;
    not_co_simulation(instance, Func3::SetTime)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetContinuousStates(
    instance: fmi3Instance,
    continuousStates: *const fmi3Float64,
    nContinuousStates: usize,
) -> fmi3Status {
    let _ = (continuousStates, nContinuousStates);
    not_co_simulation(instance, Func3::SetContinuousStates)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetContinuousStateDerivatives(
    instance: fmi3Instance,
    derivatives: *mut fmi3Float64,
    nContinuousStates: usize,
) -> fmi3Status {
    let _ = (derivatives, nContinuousStates);
    not_co_simulation(instance, Func3::GetContinuousStateDerivatives)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetEventIndicators(
    instance: fmi3Instance,
    eventIndicators: *mut fmi3Float64,
    nEventIndicators: usize,
) -> fmi3Status {
    let _ = (eventIndicators, nEventIndicators);
    not_co_simulation(instance, Func3::GetEventIndicators)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetContinuousStates(
    instance: fmi3Instance,
    continuousStates: *mut fmi3Float64,
    nContinuousStates: usize,
) -> fmi3Status {
    let _ = (continuousStates, nContinuousStates);
    not_co_simulation(instance, Func3::GetContinuousStates)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetNominalsOfContinuousStates(
    instance: fmi3Instance,
    nominals: *mut fmi3Float64,
    nContinuousStates: usize,
) -> fmi3Status {
    let _ = (nominals, nContinuousStates);
    not_co_simulation(instance, Func3::GetNominalsOfContinuousStates)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetNumberOfEventIndicators(
    instance: fmi3Instance,
    nEventIndicators: *mut usize,
) -> fmi3Status {
    let _ = nEventIndicators;
    not_co_simulation(instance, Func3::GetNumberOfEventIndicators)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetNumberOfContinuousStates(
    instance: fmi3Instance,
    nContinuousStates: *mut usize,
) -> fmi3Status {
    let _ = nContinuousStates;
    not_co_simulation(instance, Func3::GetNumberOfContinuousStates)
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3ActivateModelPartition(
    instance: fmi3Instance,
    clockReference: fmi3ValueReference,
    activationTime: fmi3Float64,
) -> fmi3Status {
    let _ = (clockReference, activationTime);
    not_co_simulation(instance, Func3::ActivateModelPartition)
}

// ---------------------------------------------------------------- co-simulation

#[unsafe(no_mangle)]
pub extern "C" fn fmi3EnterStepMode(instance: fmi3Instance) -> fmi3Status {
    guarded(instance, Func3::EnterStepMode, |_| {
        Err(Fail::Arg(NO_EVENT_MODE.into()))
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetOutputDerivatives(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    orders: *const fmi3Int32,
    values: *mut fmi3Float64,
    nValues: usize,
) -> fmi3Status {
    let _ = (valueReferences, nValueReferences, orders, values, nValues);
    guarded(instance, Func3::GetOutputDerivatives, |_| {
        Err(Fail::Arg(
            "not supported (maxOutputDerivativeOrder = 0)".into(),
        ))
    })
}

/// `fmi3DoStep`: the same step as `fmi2DoStep`. Outputs: `eventHandlingNeeded` and
/// `earlyReturn` are always false (no Event Mode, no early return). On fmi3Discard the model
/// could not complete the step, its state is kept at the communication point, and
/// `terminateSimulation` is true. `lastSuccessfulTime` is the FMU time after the call.
#[unsafe(no_mangle)]
pub extern "C" fn fmi3DoStep(
    instance: fmi3Instance,
    currentCommunicationPoint: fmi3Float64,
    communicationStepSize: fmi3Float64,
    noSetFMUStatePriorToCurrentPoint: fmi3Boolean,
    eventHandlingNeeded: *mut fmi3Boolean,
    terminateSimulation: *mut fmi3Boolean,
    earlyReturn: *mut fmi3Boolean,
    lastSuccessfulTime: *mut fmi3Float64,
) -> fmi3Status {
    let _ = noSetFMUStatePriorToCurrentPoint;
    guarded(instance, Func3::DoStep, |inst| {
        for (p, name) in [
            (eventHandlingNeeded.is_null(), "eventHandlingNeeded"),
            (terminateSimulation.is_null(), "terminateSimulation"),
            (earlyReturn.is_null(), "earlyReturn"),
            (lastSuccessfulTime.is_null(), "lastSuccessfulTime"),
        ] {
            if p {
                return Err(Fail::Arg(format!("{name} is NULL")));
            }
        }
        // SAFETY: checked non-NULL above; the master provides writable outputs.
        unsafe {
            *eventHandlingNeeded = false;
            *earlyReturn = false;
            *terminateSimulation = false;
            *lastSuccessfulTime = inst.time;
        }
        let r = inst.do_step(currentCommunicationPoint, communicationStepSize);
        unsafe {
            *lastSuccessfulTime = inst.time;
            *terminateSimulation = r.as_ref().is_ok_and(|s| *s == fmi3Discard);
        }
        r
    })
}
