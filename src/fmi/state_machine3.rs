//! The FMI 3.0 co-simulation call-sequence table (spec §4.2, the co-simulation state machine,
//! with the common states of §2.3) as data: for every exported function the set of states in
//! which it may be called. A call outside its set logs "Illegal call sequence" and returns
//! fmi3Error without changing anything.
//!
//! The instance keeps its state in the FMI 2 enum ([`State`]); [`State3::of`] names it in
//! FMI 3 terms (stepComplete is Step Mode, stepFailed is Step Discarded). States that only
//! capabilities this FMU does not declare lead to (Configuration and Reconfiguration Mode:
//! structural parameters; Event Mode: `hasEventMode`; Intermediate Update Mode:
//! `providesIntermediateUpdate`) are in the table for completeness and never entered: the
//! functions that would enter them return fmi3Error with a message. Model-exchange and
//! scheduled-execution functions are allowed in no state of a co-simulation instance.
//!
//! Rules this table does not encode (checked elsewhere): which variables a Set may touch in a
//! state (instance.rs), array sizes, `currentCommunicationPoint` and stop-time checks (DoStep).

use super::state_machine::State;

/// FMI 3 co-simulation states (and the Error and Fatal pseudo-states of §2.2.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State3 {
    StartEnd,
    Instantiated,
    ConfigurationMode,
    InitializationMode,
    EventMode,
    StepMode,
    IntermediateUpdateMode,
    ReconfigurationMode,
    StepDiscarded,
    Terminated,
    Error,
    Fatal,
}

pub const ALL_STATES3: [State3; 12] = [
    State3::StartEnd,
    State3::Instantiated,
    State3::ConfigurationMode,
    State3::InitializationMode,
    State3::EventMode,
    State3::StepMode,
    State3::IntermediateUpdateMode,
    State3::ReconfigurationMode,
    State3::StepDiscarded,
    State3::Terminated,
    State3::Error,
    State3::Fatal,
];

impl State3 {
    const fn bit(self) -> u16 {
        1 << (self as u16)
    }

    /// The FMI 3 name of the instance's state. StepInProgress and StepCanceled (FMI 2 only,
    /// asynchronous steps) are never entered; they read as Error.
    pub fn of(s: State) -> State3 {
        match s {
            State::StartEnd => State3::StartEnd,
            State::Instantiated => State3::Instantiated,
            State::InitializationMode => State3::InitializationMode,
            State::StepComplete => State3::StepMode,
            State::StepFailed => State3::StepDiscarded,
            State::Terminated => State3::Terminated,
            State::Error | State::StepInProgress | State::StepCanceled => State3::Error,
            State::Fatal => State3::Fatal,
        }
    }
}

/// Which interface a function belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interface {
    Common,
    CoSimulation,
    ModelExchange,
    ScheduledExecution,
}

macro_rules! funcs {
    ($($f:ident: $i:ident),* $(,)?) => {
        /// The exported FMI 3.0 functions (every function fmi3Functions.h declares).
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub enum Func3 { $($f),* }
        pub const ALL_FUNCS3: &[Func3] = &[$(Func3::$f),*];
        /// The interface of a function.
        pub const fn interface(f: Func3) -> Interface {
            match f { $(Func3::$f => Interface::$i),* }
        }
    };
}

funcs! {
    GetVersion: Common,
    SetDebugLogging: Common,
    InstantiateModelExchange: ModelExchange,
    InstantiateCoSimulation: CoSimulation,
    InstantiateScheduledExecution: ScheduledExecution,
    FreeInstance: Common,
    EnterInitializationMode: Common,
    ExitInitializationMode: Common,
    EnterEventMode: Common,
    Terminate: Common,
    Reset: Common,
    GetFloat32: Common,
    GetFloat64: Common,
    GetInt8: Common,
    GetUInt8: Common,
    GetInt16: Common,
    GetUInt16: Common,
    GetInt32: Common,
    GetUInt32: Common,
    GetInt64: Common,
    GetUInt64: Common,
    GetBoolean: Common,
    GetString: Common,
    GetBinary: Common,
    GetClock: Common,
    SetFloat32: Common,
    SetFloat64: Common,
    SetInt8: Common,
    SetUInt8: Common,
    SetInt16: Common,
    SetUInt16: Common,
    SetInt32: Common,
    SetUInt32: Common,
    SetInt64: Common,
    SetUInt64: Common,
    SetBoolean: Common,
    SetString: Common,
    SetBinary: Common,
    SetClock: Common,
    GetNumberOfVariableDependencies: Common,
    GetVariableDependencies: Common,
    GetFMUState: Common,
    SetFMUState: Common,
    FreeFMUState: Common,
    SerializedFMUStateSize: Common,
    SerializeFMUState: Common,
    DeserializeFMUState: Common,
    GetDirectionalDerivative: Common,
    GetAdjointDerivative: Common,
    EnterConfigurationMode: Common,
    ExitConfigurationMode: Common,
    GetIntervalDecimal: Common,
    GetIntervalFraction: Common,
    GetShiftDecimal: Common,
    GetShiftFraction: Common,
    SetIntervalDecimal: Common,
    SetIntervalFraction: Common,
    SetShiftDecimal: Common,
    SetShiftFraction: Common,
    EvaluateDiscreteStates: Common,
    UpdateDiscreteStates: Common,
    EnterContinuousTimeMode: ModelExchange,
    CompletedIntegratorStep: ModelExchange,
    SetTime: ModelExchange,
    SetContinuousStates: ModelExchange,
    GetContinuousStateDerivatives: ModelExchange,
    GetEventIndicators: ModelExchange,
    GetContinuousStates: ModelExchange,
    GetNominalsOfContinuousStates: ModelExchange,
    GetNumberOfEventIndicators: ModelExchange,
    GetNumberOfContinuousStates: ModelExchange,
    EnterStepMode: CoSimulation,
    GetOutputDerivatives: CoSimulation,
    DoStep: CoSimulation,
    ActivateModelPartition: ScheduledExecution,
}

use State3::*;

const fn mask(states: &[State3]) -> u16 {
    let mut m = 0;
    let mut i = 0;
    while i < states.len() {
        m |= states[i].bit();
        i += 1;
    }
    m
}

/// Every state with an instance, except Fatal and Intermediate Update Mode (in which only the
/// getters and setters of intermediate variables may be called, from the callback).
const LIVE: u16 = mask(&[
    Instantiated,
    ConfigurationMode,
    InitializationMode,
    EventMode,
    StepMode,
    ReconfigurationMode,
    StepDiscarded,
    Terminated,
    Error,
]);
const GETTERS: u16 = mask(&[
    InitializationMode,
    ConfigurationMode,
    ReconfigurationMode,
    EventMode,
    StepMode,
    IntermediateUpdateMode,
    StepDiscarded,
    Terminated,
    Error,
]);
const SETTERS: u16 = mask(&[
    Instantiated,
    ConfigurationMode,
    InitializationMode,
    EventMode,
    StepMode,
    IntermediateUpdateMode,
    ReconfigurationMode,
]);
const DERIVATIVES: u16 = mask(&[
    InitializationMode,
    EventMode,
    StepMode,
    StepDiscarded,
    Terminated,
    Error,
]);
const OUTPUT_DERIVATIVES: u16 = mask(&[StepMode, StepDiscarded, Terminated, Error]);
const CLOCK_GETTERS: u16 = mask(&[EventMode, ConfigurationMode, Error]);
const CLOCK_SETTERS: u16 = mask(&[EventMode, ConfigurationMode]);

/// The states in which `f` may be called (a bit per [`State3`]).
pub const fn allowed_mask(f: Func3) -> u16 {
    use Func3 as F;
    match interface(f) {
        Interface::ModelExchange | Interface::ScheduledExecution => return 0,
        Interface::Common | Interface::CoSimulation => {}
    }
    match f {
        F::GetVersion => u16::MAX,
        F::InstantiateCoSimulation => StartEnd.bit(),
        F::SetDebugLogging => LIVE | IntermediateUpdateMode.bit(),
        F::FreeInstance | F::Reset => LIVE,
        F::EnterInitializationMode => Instantiated.bit(),
        F::ExitInitializationMode => InitializationMode.bit(),
        F::EnterEventMode => StepMode.bit(),
        F::Terminate => mask(&[StepMode, StepDiscarded, EventMode, ReconfigurationMode]),
        F::GetFloat32
        | F::GetFloat64
        | F::GetInt8
        | F::GetUInt8
        | F::GetInt16
        | F::GetUInt16
        | F::GetInt32
        | F::GetUInt32
        | F::GetInt64
        | F::GetUInt64
        | F::GetBoolean
        | F::GetString
        | F::GetBinary => GETTERS,
        F::SetFloat32
        | F::SetFloat64
        | F::SetInt8
        | F::SetUInt8
        | F::SetInt16
        | F::SetUInt16
        | F::SetInt32
        | F::SetUInt32
        | F::SetInt64
        | F::SetUInt64
        | F::SetBoolean
        | F::SetString
        | F::SetBinary => SETTERS,
        F::GetClock => EventMode.bit() | Error.bit(),
        F::SetClock => EventMode.bit(),
        F::GetNumberOfVariableDependencies | F::GetVariableDependencies => GETTERS,
        F::GetFMUState
        | F::SetFMUState
        | F::FreeFMUState
        | F::SerializedFMUStateSize
        | F::SerializeFMUState
        | F::DeserializeFMUState => LIVE,
        F::GetDirectionalDerivative | F::GetAdjointDerivative => DERIVATIVES,
        F::EnterConfigurationMode => mask(&[Instantiated, StepMode]),
        F::ExitConfigurationMode => mask(&[ConfigurationMode, ReconfigurationMode]),
        F::GetIntervalDecimal
        | F::GetIntervalFraction
        | F::GetShiftDecimal
        | F::GetShiftFraction => CLOCK_GETTERS,
        F::SetIntervalDecimal
        | F::SetIntervalFraction
        | F::SetShiftDecimal
        | F::SetShiftFraction => CLOCK_SETTERS,
        F::EvaluateDiscreteStates | F::UpdateDiscreteStates => EventMode.bit(),
        F::EnterStepMode => EventMode.bit(),
        F::GetOutputDerivatives => OUTPUT_DERIVATIVES,
        F::DoStep => StepMode.bit(),
        _ => 0,
    }
}

pub fn allowed(f: Func3, s: State3) -> bool {
    allowed_mask(f) & s.bit() != 0
}

/// The C name of a function (for log messages).
pub fn c_name(f: Func3) -> String {
    format!("fmi3{f:?}")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The table transcribed the other way round: for each state, the functions that may be
    /// called in it (FMI 3.0 §2.3 and §4.2, co-simulation).
    fn spec_allowed_in(s: State3) -> Vec<&'static str> {
        let get = [
            "GetFloat32",
            "GetFloat64",
            "GetInt8",
            "GetUInt8",
            "GetInt16",
            "GetUInt16",
            "GetInt32",
            "GetUInt32",
            "GetInt64",
            "GetUInt64",
            "GetBoolean",
            "GetString",
            "GetBinary",
            "GetNumberOfVariableDependencies",
            "GetVariableDependencies",
        ];
        let set = [
            "SetFloat32",
            "SetFloat64",
            "SetInt8",
            "SetUInt8",
            "SetInt16",
            "SetUInt16",
            "SetInt32",
            "SetUInt32",
            "SetInt64",
            "SetUInt64",
            "SetBoolean",
            "SetString",
            "SetBinary",
        ];
        let st = [
            "GetFMUState",
            "SetFMUState",
            "FreeFMUState",
            "SerializedFMUStateSize",
            "SerializeFMUState",
            "DeserializeFMUState",
        ];
        let base = ["GetVersion", "SetDebugLogging", "FreeInstance", "Reset"];
        let clock_get = [
            "GetIntervalDecimal",
            "GetIntervalFraction",
            "GetShiftDecimal",
            "GetShiftFraction",
        ];
        let clock_set = [
            "SetIntervalDecimal",
            "SetIntervalFraction",
            "SetShiftDecimal",
            "SetShiftFraction",
        ];
        let deriv = ["GetDirectionalDerivative", "GetAdjointDerivative"];
        let mut v: Vec<&str> = Vec::new();
        match s {
            StartEnd => v.extend(["GetVersion", "InstantiateCoSimulation"]),
            Instantiated => {
                v.extend(base);
                v.extend(["EnterInitializationMode", "EnterConfigurationMode"]);
                v.extend(set);
                v.extend(st);
            }
            ConfigurationMode | ReconfigurationMode => {
                v.extend(base);
                v.push("ExitConfigurationMode");
                v.extend(get);
                v.extend(set);
                v.extend(st);
                if s == ConfigurationMode {
                    v.extend(clock_get);
                    v.extend(clock_set);
                } else {
                    v.push("Terminate");
                }
            }
            InitializationMode => {
                v.extend(base);
                v.push("ExitInitializationMode");
                v.extend(get);
                v.extend(set);
                v.extend(st);
                v.extend(deriv);
            }
            EventMode => {
                v.extend(base);
                v.extend([
                    "Terminate",
                    "EnterStepMode",
                    "EvaluateDiscreteStates",
                    "UpdateDiscreteStates",
                    "GetClock",
                    "SetClock",
                ]);
                v.extend(get);
                v.extend(set);
                v.extend(st);
                v.extend(deriv);
                v.extend(clock_get);
                v.extend(clock_set);
            }
            StepMode => {
                v.extend(base);
                v.extend([
                    "Terminate",
                    "DoStep",
                    "EnterEventMode",
                    "EnterConfigurationMode",
                    "GetOutputDerivatives",
                ]);
                v.extend(get);
                v.extend(set);
                v.extend(st);
                v.extend(deriv);
            }
            IntermediateUpdateMode => {
                v.push("GetVersion");
                v.push("SetDebugLogging");
                v.extend(get);
                v.extend(set);
            }
            StepDiscarded => {
                v.extend(base);
                v.extend(["Terminate", "GetOutputDerivatives"]);
                v.extend(get);
                v.extend(st);
                v.extend(deriv);
            }
            Terminated => {
                v.extend(base);
                v.push("GetOutputDerivatives");
                v.extend(get);
                v.extend(st);
                v.extend(deriv);
            }
            Error => {
                v.extend(base);
                v.extend(["GetOutputDerivatives", "GetClock"]);
                v.extend(get);
                v.extend(st);
                v.extend(deriv);
                v.extend(clock_get);
            }
            Fatal => v.push("GetVersion"),
        }
        v
    }

    #[test]
    fn every_function_in_every_state_matches_the_spec_table() {
        let mut checked = 0;
        for s in ALL_STATES3 {
            let expect = spec_allowed_in(s);
            for name in &expect {
                assert!(
                    ALL_FUNCS3.iter().any(|f| format!("{f:?}") == *name),
                    "unknown name {name}"
                );
            }
            for &f in ALL_FUNCS3 {
                let name = format!("{f:?}");
                assert_eq!(
                    allowed(f, s),
                    expect.contains(&name.as_str()),
                    "fmi3{name} in state {s:?}"
                );
                checked += 1;
            }
        }
        assert_eq!(ALL_FUNCS3.len(), 75);
        assert_eq!(checked, 75 * 12);
    }

    #[test]
    fn model_exchange_and_scheduled_execution_functions_are_never_allowed() {
        for &f in ALL_FUNCS3 {
            if matches!(
                interface(f),
                Interface::ModelExchange | Interface::ScheduledExecution
            ) {
                assert_eq!(allowed_mask(f), 0, "{f:?}");
            }
        }
        assert!(allowed(Func3::DoStep, State3::of(State::StepComplete)));
        assert!(!allowed(Func3::DoStep, State3::of(State::StepFailed)));
    }
}
