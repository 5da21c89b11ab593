//! The FMI 2.0 co-simulation call-sequence table (spec §4.2.4) as data: for every function the
//! set of states in which it may be called. A call outside its set logs "Illegal call sequence"
//! and returns fmi2Error without changing anything.
//!
//! Rules this table does not encode (checked elsewhere): which variables a Set may touch in a
//! state (instance.rs), `currentCommunicationPoint` and stop-time checks (DoStep).

use serde::{Deserialize, Serialize};

/// FMI 2 co-simulation states. This FMU steps synchronously, so `StepInProgress` and
/// `StepCanceled` are never entered, and no error is shared between instances, so `Fatal` is
/// never entered either; they are in the table for completeness.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum State {
    StartEnd,
    Instantiated,
    InitializationMode,
    StepComplete,
    StepInProgress,
    StepFailed,
    StepCanceled,
    Terminated,
    Error,
    Fatal,
}

pub const ALL_STATES: [State; 10] = [
    State::StartEnd,
    State::Instantiated,
    State::InitializationMode,
    State::StepComplete,
    State::StepInProgress,
    State::StepFailed,
    State::StepCanceled,
    State::Terminated,
    State::Error,
    State::Fatal,
];

impl State {
    const fn bit(self) -> u16 {
        1 << (self as u16)
    }
}

/// The 34 exported functions of a co-simulation FMU.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Func {
    GetTypesPlatform,
    GetVersion,
    SetDebugLogging,
    Instantiate,
    FreeInstance,
    SetupExperiment,
    EnterInitializationMode,
    ExitInitializationMode,
    Terminate,
    Reset,
    GetReal,
    GetInteger,
    GetBoolean,
    GetString,
    SetReal,
    SetInteger,
    SetBoolean,
    SetString,
    GetFMUstate,
    SetFMUstate,
    FreeFMUstate,
    SerializedFMUstateSize,
    SerializeFMUstate,
    DeSerializeFMUstate,
    GetDirectionalDerivative,
    SetRealInputDerivatives,
    GetRealOutputDerivatives,
    DoStep,
    CancelStep,
    GetStatus,
    GetRealStatus,
    GetIntegerStatus,
    GetBooleanStatus,
    GetStringStatus,
}

pub const ALL_FUNCS: [Func; 34] = [
    Func::GetTypesPlatform,
    Func::GetVersion,
    Func::SetDebugLogging,
    Func::Instantiate,
    Func::FreeInstance,
    Func::SetupExperiment,
    Func::EnterInitializationMode,
    Func::ExitInitializationMode,
    Func::Terminate,
    Func::Reset,
    Func::GetReal,
    Func::GetInteger,
    Func::GetBoolean,
    Func::GetString,
    Func::SetReal,
    Func::SetInteger,
    Func::SetBoolean,
    Func::SetString,
    Func::GetFMUstate,
    Func::SetFMUstate,
    Func::FreeFMUstate,
    Func::SerializedFMUstateSize,
    Func::SerializeFMUstate,
    Func::DeSerializeFMUstate,
    Func::GetDirectionalDerivative,
    Func::SetRealInputDerivatives,
    Func::GetRealOutputDerivatives,
    Func::DoStep,
    Func::CancelStep,
    Func::GetStatus,
    Func::GetRealStatus,
    Func::GetIntegerStatus,
    Func::GetBooleanStatus,
    Func::GetStringStatus,
];

use State::*;

const fn mask(states: &[State]) -> u16 {
    let mut m = 0;
    let mut i = 0;
    while i < states.len() {
        m |= states[i].bit();
        i += 1;
    }
    m
}

const ALL_BUT_FATAL: u16 = mask(&[
    StartEnd,
    Instantiated,
    InitializationMode,
    StepComplete,
    StepInProgress,
    StepFailed,
    StepCanceled,
    Terminated,
    Error,
]);
const ALL_BUT_START_FATAL: u16 = ALL_BUT_FATAL & !StartEnd.bit();
const FREE_RESET: u16 = mask(&[
    Instantiated,
    InitializationMode,
    StepComplete,
    StepFailed,
    StepCanceled,
    Terminated,
    Error,
]);
const GETTERS: u16 = mask(&[
    InitializationMode,
    StepComplete,
    StepFailed,
    StepCanceled,
    Terminated,
    Error,
]);
const SETTERS: u16 = mask(&[Instantiated, InitializationMode, StepComplete]);
const GET_STATE: u16 = FREE_RESET;
const STATE_OPS: u16 = ALL_BUT_START_FATAL & !StepInProgress.bit();
const OUTPUT_DERIVATIVES: u16 = mask(&[StepComplete, StepFailed, StepCanceled, Terminated, Error]);
const STATUS: u16 = mask(&[StepComplete, StepInProgress, StepFailed, Terminated]);

/// The states in which `f` may be called (a bit per [`State`]).
pub const fn allowed_mask(f: Func) -> u16 {
    match f {
        Func::GetTypesPlatform | Func::GetVersion => ALL_BUT_FATAL,
        Func::SetDebugLogging => ALL_BUT_START_FATAL,
        Func::Instantiate => StartEnd.bit(),
        Func::FreeInstance | Func::Reset => FREE_RESET,
        Func::SetupExperiment | Func::EnterInitializationMode => Instantiated.bit(),
        Func::ExitInitializationMode => InitializationMode.bit(),
        Func::Terminate => mask(&[StepComplete, StepFailed]),
        Func::GetReal | Func::GetInteger | Func::GetBoolean | Func::GetString => GETTERS,
        Func::SetReal | Func::SetInteger | Func::SetBoolean | Func::SetString => SETTERS,
        Func::GetFMUstate => GET_STATE,
        Func::SetFMUstate
        | Func::FreeFMUstate
        | Func::SerializedFMUstateSize
        | Func::SerializeFMUstate
        | Func::DeSerializeFMUstate => STATE_OPS,
        Func::GetDirectionalDerivative => GETTERS,
        Func::SetRealInputDerivatives => SETTERS,
        Func::GetRealOutputDerivatives => OUTPUT_DERIVATIVES,
        Func::DoStep => StepComplete.bit(),
        Func::CancelStep => StepInProgress.bit(),
        Func::GetStatus
        | Func::GetRealStatus
        | Func::GetIntegerStatus
        | Func::GetBooleanStatus
        | Func::GetStringStatus => STATUS,
    }
}

pub fn allowed(f: Func, s: State) -> bool {
    allowed_mask(f) & s.bit() != 0
}

/// The C name of a function (for log messages).
pub fn c_name(f: Func) -> String {
    format!("fmi2{f:?}")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The spec table transcribed the other way round: for each state, the functions that may
    /// be called in it (FMI 2.0.4 §4.2.4, "calling sequence" table columns).
    fn spec_allowed_in(s: State) -> Vec<&'static str> {
        let status = [
            "GetStatus",
            "GetRealStatus",
            "GetIntegerStatus",
            "GetBooleanStatus",
            "GetStringStatus",
        ];
        let get = ["GetReal", "GetInteger", "GetBoolean", "GetString"];
        let set = ["SetReal", "SetInteger", "SetBoolean", "SetString"];
        let st = [
            "SetFMUstate",
            "FreeFMUstate",
            "SerializedFMUstateSize",
            "SerializeFMUstate",
            "DeSerializeFMUstate",
        ];
        let mut v: Vec<&str> = Vec::new();
        match s {
            StartEnd => v.extend(["GetTypesPlatform", "GetVersion", "Instantiate"]),
            Instantiated => {
                v.extend([
                    "GetTypesPlatform",
                    "GetVersion",
                    "SetDebugLogging",
                    "FreeInstance",
                    "Reset",
                ]);
                v.extend([
                    "SetupExperiment",
                    "EnterInitializationMode",
                    "GetFMUstate",
                    "SetRealInputDerivatives",
                ]);
                v.extend(set);
                v.extend(st);
            }
            InitializationMode => {
                v.extend([
                    "GetTypesPlatform",
                    "GetVersion",
                    "SetDebugLogging",
                    "FreeInstance",
                    "Reset",
                ]);
                v.extend([
                    "ExitInitializationMode",
                    "GetFMUstate",
                    "GetDirectionalDerivative",
                    "SetRealInputDerivatives",
                ]);
                v.extend(get);
                v.extend(set);
                v.extend(st);
            }
            StepComplete => {
                v.extend([
                    "GetTypesPlatform",
                    "GetVersion",
                    "SetDebugLogging",
                    "FreeInstance",
                    "Reset",
                    "Terminate",
                ]);
                v.extend([
                    "GetFMUstate",
                    "GetDirectionalDerivative",
                    "SetRealInputDerivatives",
                    "GetRealOutputDerivatives",
                    "DoStep",
                ]);
                v.extend(get);
                v.extend(set);
                v.extend(st);
                v.extend(status);
            }
            StepInProgress => {
                v.extend([
                    "GetTypesPlatform",
                    "GetVersion",
                    "SetDebugLogging",
                    "CancelStep",
                ]);
                v.extend(status);
            }
            StepFailed => {
                v.extend([
                    "GetTypesPlatform",
                    "GetVersion",
                    "SetDebugLogging",
                    "FreeInstance",
                    "Reset",
                    "Terminate",
                ]);
                v.extend([
                    "GetFMUstate",
                    "GetDirectionalDerivative",
                    "GetRealOutputDerivatives",
                ]);
                v.extend(get);
                v.extend(st);
                v.extend(status);
            }
            StepCanceled => {
                v.extend([
                    "GetTypesPlatform",
                    "GetVersion",
                    "SetDebugLogging",
                    "FreeInstance",
                    "Reset",
                ]);
                v.extend([
                    "GetFMUstate",
                    "GetDirectionalDerivative",
                    "GetRealOutputDerivatives",
                ]);
                v.extend(get);
                v.extend(st);
            }
            Terminated => {
                v.extend([
                    "GetTypesPlatform",
                    "GetVersion",
                    "SetDebugLogging",
                    "FreeInstance",
                    "Reset",
                ]);
                v.extend([
                    "GetFMUstate",
                    "GetDirectionalDerivative",
                    "GetRealOutputDerivatives",
                ]);
                v.extend(get);
                v.extend(st);
                v.extend(status);
            }
            Error => {
                v.extend([
                    "GetTypesPlatform",
                    "GetVersion",
                    "SetDebugLogging",
                    "FreeInstance",
                    "Reset",
                ]);
                v.extend([
                    "GetFMUstate",
                    "GetDirectionalDerivative",
                    "GetRealOutputDerivatives",
                ]);
                v.extend(get);
                v.extend(st);
            }
            Fatal => {}
        }
        v
    }

    #[test]
    fn every_function_in_every_state_matches_the_spec_table() {
        let mut checked = 0;
        for s in ALL_STATES {
            let expect = spec_allowed_in(s);
            for name in &expect {
                assert!(
                    ALL_FUNCS.iter().any(|f| format!("{f:?}") == *name),
                    "unknown name {name}"
                );
            }
            for f in ALL_FUNCS {
                let name = format!("{f:?}");
                assert_eq!(
                    allowed(f, s),
                    expect.contains(&name.as_str()),
                    "fmi2{name} in state {s:?}"
                );
                checked += 1;
            }
        }
        assert_eq!(checked, 340);
    }
}
