//! One FMU instance: variable values, the model, the state machine and the FMU-state snapshots.
//! All state lives here (behind the `fmi2Component` pointer); there is no global mutable state.

use super::logging::{self, LogSink};
use super::model::{
    Chosen, CoSimModel, FidelityRequest, InputSignal, Outputs, Overrides, SceneDefaults,
    StepInputs, build_model_with, scene_defaults,
};
use super::state_machine::State;
use super::types::*;
use super::uri::file_uri_to_path;
use super::variables::{
    self, Causality, MESH_LEVELS, Out, REAL_PARAMS, Slot, Start, Type, Variable,
};
use crate::dynamics::inputs::MAX_INPUT_DERIVATIVE_ORDER;
use serde::{Deserialize, Serialize};
use std::ffi::CString;
use std::path::{Path, PathBuf};

/// Marks a live `Instance` (catches some stale or foreign pointers before they are used).
pub const INSTANCE_MAGIC: u64 = 0x524b_444d_5346_4d49;
/// Marks a live `Snapshot`.
pub const SNAPSHOT_MAGIC: u64 = 0x524b_444d_5353_4e50;

/// Relative tolerance of time comparisons (communication points, stop time), scaled by
/// max(1, |t|): communication points computed as t0 + n·h by masters differ in the last bits.
pub const TIME_RTOL: f64 = 1e-9;

/// Why a call failed.
#[derive(Debug)]
pub enum Fail {
    /// Bad argument or value: fmi2Error, nothing was changed, the state is kept.
    Arg(String),
    /// The instance cannot continue: fmi2Error and the error state (recover by Reset or
    /// SetFMUstate).
    Error(String),
}

pub type Res<T = fmi2Status> = std::result::Result<T, Fail>;

/// Settable values (parameters and inputs), as the master set them: `None` is "not set", and
/// then the scene's value holds (the declared start value, for the packaged scene).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Values {
    pub reals: [Option<f64>; 9],
    pub mesh_level: Option<i32>,
    /// Empty: the packaged default scene.
    pub scene: String,
    /// pivot.xyz, force_D.xyz.
    pub inputs: [Option<f64>; 6],
    /// Input derivatives for the next fmi2DoStep only: `derivatives[k][i]` is the (k+1)-th
    /// time derivative of input i at the communication point (0 where not set).
    pub derivatives: [[f64; 6]; MAX_INPUT_DERIVATIVE_ORDER],
    /// Highest derivative order set for the next step (0: none).
    pub derivative_order: usize,
    /// `fidelity` (None: 0, flexible).
    #[serde(default)]
    pub fidelity: Option<i32>,
    /// position_tolerance, horizon.
    #[serde(default)]
    pub fidelity_reals: [Option<f64>; 2],
}

impl Values {
    fn scene(&self) -> &str {
        if self.scene.is_empty() {
            variables::DEFAULT_SCENE
        } else {
            &self.scene
        }
    }

    fn overrides(&self, pivot: Option<[f64; 3]>) -> Overrides {
        let r = |name: &str| {
            let i = REAL_PARAMS.iter().position(|n| *n == name).unwrap();
            self.reals[i]
        };
        Overrides {
            young: r("young"),
            poisson: r("poisson"),
            density: r("density"),
            radius: r("radius"),
            thickness: r("thickness"),
            gravity: r("gravity"),
            rho_inf: r("rho_inf"),
            max_step: r("max_step"),
            tolerance: r("tolerance"),
            mesh_level: self.mesh_level.map(|n| n as usize),
            pivot,
        }
    }

    /// The fidelity parameters, unset ones at their declared start values.
    fn fidelity_request(&self) -> FidelityRequest {
        let real = |i: usize| {
            self.fidelity_reals[i].unwrap_or_else(|| {
                let v = variables::VARIABLES
                    .iter()
                    .find(|v| v.slot == Slot::FidelityReal(i))
                    .expect("every fidelity real is in the table");
                match v.start {
                    Start::Real(x) => x,
                    _ => unreachable!("fidelity reals start at a Real"),
                }
            })
        };
        match self.fidelity.unwrap_or(0) {
            1 => FidelityRequest::Rigid,
            2 => FidelityRequest::Auto {
                position_tolerance: real(0),
                horizon: real(1),
            },
            _ => FidelityRequest::Flexible,
        }
    }

    /// The inputs of the next step: an input moves when the master set it or its derivatives.
    fn step_inputs(&self, pivot_now: [f64; 3], force_now: [f64; 3]) -> StepInputs {
        let signal = |base: usize, now: [f64; 3]| {
            let set = (0..3).any(|i| self.inputs[base + i].is_some());
            let derivs: Vec<[f64; 3]> = (0..self.derivative_order)
                .map(|k| {
                    let d = &self.derivatives[k];
                    [d[base], d[base + 1], d[base + 2]]
                })
                .collect();
            let moving = derivs.iter().flatten().any(|x| *x != 0.0);
            (set || moving).then(|| InputSignal {
                value: [0, 1, 2].map(|i| self.inputs[base + i].unwrap_or(now[i])),
                derivatives: if moving { derivs } else { Vec::new() },
            })
        };
        StepInputs {
            pivot: signal(0, pivot_now),
            force_d: signal(3, force_now),
        }
    }
}

/// What a model was built from; equal configs give identical models.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BuildConfig {
    pub scene: PathBuf,
    pub overrides: Overrides,
    #[serde(default)]
    pub fidelity: FidelityRequest,
}

/// The FMI-side part of an FMU state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FmiSaved {
    pub state: State,
    pub time: f64,
    pub start_time: f64,
    pub stop_time: Option<f64>,
    pub values: Values,
    pub terminated: bool,
    pub last_successful_time: f64,
    pub built: Option<BuildConfig>,
    /// What `built` chose (so that restoring `auto` does not estimate again).
    #[serde(default)]
    pub chosen: Option<Chosen>,
}

/// An FMU state as handed to the master (`fmi2FMUstate` points to one).
pub struct Snapshot {
    pub magic: u64,
    pub num_dofs: u64,
    pub fmi: FmiSaved,
    pub model: Option<Vec<u8>>,
}

pub struct Instance {
    pub magic: u64,
    /// "fmi2" or "fmi3": the prefix of the function names in messages.
    pub api: &'static str,
    pub log: LogSink,
    pub state: State,
    pub guid: String,
    resources: std::result::Result<PathBuf, String>,
    pub values: Values,
    pub time: f64,
    start_time: f64,
    stop_time: Option<f64>,
    model: Option<Box<dyn CoSimModel>>,
    built: Option<BuildConfig>,
    chosen: Option<Chosen>,
    /// The selected scene's values (for the getters of unset parameters), by scene path.
    defaults: Option<(PathBuf, SceneDefaults)>,
    outputs: Outputs,
    pub terminated: bool,
    pub last_successful_time: f64,
    /// Strings returned by GetString stay valid until the next call on this instance.
    pub strings: Vec<CString>,
    test_hooks: bool,
    panic_on_step: bool,
}

fn out_value(o: &Outputs, c: Option<&Chosen>, k: Out) -> f64 {
    match k {
        Out::PosA(i) => o.pos_a[i],
        Out::PosB(i) => o.pos_b[i],
        Out::PosC(i) => o.pos_c[i],
        Out::PosD(i) => o.pos_d[i],
        Out::VelD(i) => o.vel_d[i],
        Out::ReactionA(i) => o.reaction_a[i],
        Out::Kinetic => o.kinetic,
        Out::Strain => o.strain,
        Out::GravityPotential => o.gravity_potential,
        Out::Total => o.total,
        Out::ConstraintViolation => o.constraint_violation,
        Out::NewtonIterations => o.newton_iterations as f64,
        Out::Steps => o.steps as f64,
        Out::ChosenModel => c.map_or(0.0, |c| c.rigid as i32 as f64),
        Out::ChosenLevel => c.map_or(0.0, |c| c.mesh_level() as f64),
        Out::ChosenStep => c.map_or(0.0, |c| c.step),
        Out::EstimatedError => c.and_then(|c| c.estimate).unwrap_or(-1.0),
    }
}

fn var(vr: fmi2ValueReference, ty: Type) -> Res<&'static Variable> {
    variables::lookup(vr, ty).ok_or_else(|| {
        Fail::Arg(format!(
            "value reference {vr} is not a {ty:?} variable of this FMU"
        ))
    })
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= TIME_RTOL * a.abs().max(b.abs()).max(1.0)
}

impl Instance {
    /// An FMI 2 instance; `resource_location` is the `file:` URI of the resources.
    pub fn new(log: LogSink, resource_location: Option<&str>) -> Instance {
        let resources = match resource_location {
            None => Err("no resource location was given".to_string()),
            Some(u) => file_uri_to_path(u),
        };
        Instance::with_resources(log, resources, "fmi2", variables::guid())
    }

    /// An FMI 3 instance; `resource_path` is the resources directory as a file-system path.
    pub fn new3(log: LogSink, resource_path: Option<&str>) -> Instance {
        let resources = match resource_path {
            None => Err("no resource path was given".to_string()),
            Some("") => Err("the resource path is empty".to_string()),
            Some(p) => Ok(PathBuf::from(p)),
        };
        Instance::with_resources(log, resources, "fmi3", variables::instantiation_token())
    }

    fn with_resources(
        log: LogSink,
        resources: std::result::Result<PathBuf, String>,
        api: &'static str,
        guid: String,
    ) -> Instance {
        Instance {
            magic: INSTANCE_MAGIC,
            api,
            log,
            state: State::Instantiated,
            guid,
            resources,
            values: Values::default(),
            time: 0.0,
            start_time: 0.0,
            stop_time: None,
            model: None,
            built: None,
            chosen: None,
            defaults: None,
            outputs: Outputs::default(),
            terminated: false,
            last_successful_time: 0.0,
            strings: Vec::new(),
            test_hooks: std::env::var(variables::TEST_PANIC_ENV).as_deref() == Ok("1"),
            panic_on_step: false,
        }
    }

    pub fn resources(&self) -> std::result::Result<&Path, &str> {
        self.resources.as_deref().map_err(|e| e.as_str())
    }

    /// Back to the state right after Instantiate, all variables at their defaults.
    pub fn reset(&mut self) {
        self.state = State::Instantiated;
        self.values = Values::default();
        self.time = 0.0;
        self.start_time = 0.0;
        self.stop_time = None;
        self.model = None;
        self.built = None;
        self.chosen = None;
        self.defaults = None;
        self.outputs = Outputs::default();
        self.terminated = false;
        self.last_successful_time = 0.0;
        self.panic_on_step = false;
    }

    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Res {
        if !start.is_finite() {
            return Err(Fail::Arg(format!("startTime = {start} is not finite")));
        }
        if let Some(s) = stop {
            if !(s.is_finite() && s >= start) {
                return Err(Fail::Arg(format!(
                    "stopTime = {s} must be finite and >= startTime = {start}"
                )));
            }
        }
        self.start_time = start;
        self.time = start;
        self.stop_time = stop;
        Ok(fmi2OK)
    }

    fn scene_path(&self) -> Res<PathBuf> {
        let s = self.values.scene();
        if s.is_empty() {
            return Err(Fail::Error("variable scene: empty file name".into()));
        }
        if s.starts_with("file:") {
            return file_uri_to_path(s).map_err(|e| Fail::Error(format!("variable scene: {e}")));
        }
        let p = Path::new(s);
        if p.is_absolute() {
            return Ok(p.to_path_buf());
        }
        match &self.resources {
            Ok(r) => Ok(r.join(p)),
            Err(e) => Err(Fail::Error(format!(
                "variable scene = \"{s}\" is relative to the FMU resources, but {e}"
            ))),
        }
    }

    /// The selected scene's values (read once per scene path).
    fn scene_defaults(&mut self) -> Res<&SceneDefaults> {
        let path = self.scene_path()?;
        if self.defaults.as_ref().map(|d| &d.0) != Some(&path) {
            let d = scene_defaults(&path)
                .map_err(|e| Fail::Arg(format!("cannot read the scene's values: {e}")))?;
            self.defaults = Some((path, d));
        }
        Ok(&self.defaults.as_ref().expect("set above").1)
    }

    /// Builds the model if there is none or the parameters changed since it was built. A pivot
    /// set before the model runs places the system (translated rigidly from the scene's pivot).
    fn ensure_model(&mut self) -> Res<()> {
        let pivot = if (0..3).any(|i| self.values.inputs[i].is_some()) {
            let d = self.scene_defaults()?.pivot;
            let mut p = [0.0; 3];
            for (i, pi) in p.iter_mut().enumerate() {
                *pi = match (self.values.inputs[i], d) {
                    (Some(x), _) => x,
                    (None, Some(dp)) => dp[i],
                    (None, None) => {
                        return Err(Fail::Error(
                            "variable pivot: the scene has no explicit pivot (ground joint position at A), so the pivot cannot be set before the start".into(),
                        ));
                    }
                };
            }
            Some(p)
        } else {
            None
        };
        let cfg = BuildConfig {
            scene: self.scene_path()?,
            overrides: self.values.overrides(pivot),
            fidelity: self.values.fidelity_request(),
        };
        if self.model.is_some() && self.built.as_ref() == Some(&cfg) {
            return Ok(());
        }
        self.build(cfg, None)
    }

    /// `hint`: the choice saved with an FMU state of the same configuration.
    fn build(&mut self, cfg: BuildConfig, hint: Option<&Chosen>) -> Res<()> {
        self.model = None;
        self.built = None;
        self.chosen = None;
        let t0 = std::time::Instant::now();
        let (m, chosen) = build_model_with(&cfg.scene, &cfg.overrides, &cfg.fidelity, hint)
            .map_err(|e| Fail::Error(format!("cannot build the model: {e}")))?;
        self.log.log(
            fmi2OK,
            logging::EVENTS,
            &format!(
                "model built from {} ({} DOFs; fidelity {:?}: {}, mesh level {}, step {} s{}; {:.2} s)",
                cfg.scene.display(),
                m.num_dofs(),
                cfg.fidelity,
                if chosen.rigid { "rigid" } else { "flexible" },
                chosen.mesh_level(),
                chosen.step,
                chosen
                    .estimate
                    .map(|e| format!(", estimated error {e:.3e} m"))
                    .unwrap_or_default(),
                t0.elapsed().as_secs_f64()
            ),
        );
        if chosen.met == Some(false) {
            self.log.log(
                fmi2Warning,
                logging::WARNING,
                &format!(
                    "fidelity auto: no candidate meets the tolerance {:?}: the finest candidate runs (mesh level {}, estimated error {:.3e} m)",
                    cfg.fidelity,
                    chosen.mesh_level(),
                    chosen.estimate.unwrap_or(f64::NAN)
                ),
            );
        }
        self.outputs = m.outputs();
        self.model = Some(m);
        self.built = Some(cfg);
        self.chosen = Some(chosen);
        Ok(())
    }

    pub fn exit_initialization_mode(&mut self) -> Res {
        self.ensure_model()?;
        self.time = self.start_time;
        self.last_successful_time = self.start_time;
        self.state = State::StepComplete;
        Ok(fmi2OK)
    }

    /// Which variables a Set may change in the current state (spec §4.2.4).
    fn check_settable(&self, v: &Variable) -> Res<()> {
        match (v.causality, self.state) {
            (Causality::Output, _) => Err(Fail::Arg(format!(
                "variable {} is an output and cannot be set",
                v.name
            ))),
            (Causality::Parameter, State::StepComplete) => Err(Fail::Arg(format!(
                "variable {} is a fixed parameter: set it before {}ExitInitializationMode",
                v.name, self.api
            ))),
            _ => Ok(()),
        }
    }

    pub fn set_real(&mut self, vrs: &[fmi2ValueReference], vals: &[f64]) -> Res {
        let mut todo = Vec::with_capacity(vrs.len());
        for (&vr, &x) in vrs.iter().zip(vals) {
            let v = var(vr, Type::Real)?;
            self.check_settable(v)?;
            variables::check_real(v, x).map_err(Fail::Arg)?;
            todo.push((v.slot, x));
        }
        for (slot, x) in todo {
            match slot {
                Slot::RealParam(i) => self.values.reals[i] = Some(x),
                Slot::FidelityReal(i) => self.values.fidelity_reals[i] = Some(x),
                Slot::Input(i) => self.values.inputs[i] = Some(x),
                _ => unreachable!("only real parameters and inputs pass check_settable"),
            }
        }
        Ok(fmi2OK)
    }

    pub fn set_integer(&mut self, vrs: &[fmi2ValueReference], vals: &[i32]) -> Res {
        let mut todo = Vec::with_capacity(vrs.len());
        for (&vr, &x) in vrs.iter().zip(vals) {
            if vr == variables::TEST_PANIC_VR && self.test_hooks {
                match x {
                    1 => self.panic_on_step = true,
                    2 => panic!("forced panic in {}SetInteger (test hook)", self.api),
                    _ => self.panic_on_step = false,
                }
                continue;
            }
            let v = var(vr, Type::Integer)?;
            self.check_settable(v)?;
            if v.slot == Slot::Fidelity {
                variables::check_fidelity(x).map_err(Fail::Arg)?;
            } else if !MESH_LEVELS.contains(&x) {
                return Err(Fail::Arg(format!(
                    "variable {}: value {x} is out of range {MESH_LEVELS:?}",
                    v.name
                )));
            }
            todo.push((v.slot, x));
        }
        for (slot, x) in todo {
            match slot {
                Slot::Fidelity => self.values.fidelity = Some(x),
                _ => self.values.mesh_level = Some(x),
            }
        }
        Ok(fmi2OK)
    }

    pub fn set_string(&mut self, vrs: &[fmi2ValueReference], vals: &[String]) -> Res {
        for &vr in vrs {
            let v = var(vr, Type::String)?;
            self.check_settable(v)?;
        }
        if let Some(s) = vals.iter().find(|s| s.is_empty()) {
            return Err(Fail::Arg(format!("variable scene: empty value \"{s}\"")));
        }
        if let Some(s) = vals.last() {
            self.values.scene = s.clone();
        }
        Ok(fmi2OK)
    }

    /// Outputs need the model; in initialization mode it is built on first demand.
    fn outputs_now(&mut self) -> Res<Outputs> {
        if self.state == State::InitializationMode {
            self.ensure_model()?;
        }
        if self.model.is_none() {
            return Err(Fail::Arg(
                "outputs are not available: the model was not built".into(),
            ));
        }
        Ok(self.outputs)
    }

    /// The value of a parameter or input that the master did not set: the scene's (for the
    /// pivot: where the model holds it, once built).
    fn unset_value(&mut self, v: &Variable) -> Res<f64> {
        if let (Slot::Input(i), Some(m)) = (v.slot, self.model.as_ref()) {
            return Ok(if i < 3 {
                m.pivot_position()[i]
            } else {
                m.force_d()[i - 3]
            });
        }
        if let Start::Real(x) = v.start {
            return Ok(x);
        }
        if let Some(x) = variables::scene_value(v, self.scene_defaults()?) {
            return Ok(x);
        }
        if matches!(v.slot, Slot::Input(_)) {
            // No explicit pivot in the scene: it is where the built model puts it.
            self.ensure_model()?;
            return self.unset_value(v);
        }
        Err(Fail::Arg(format!(
            "variable {}: the scene \"{}\" has no single value of it (bodies differ, or no generated mesh); set it to use one",
            v.name,
            self.values.scene()
        )))
    }

    pub fn get_real(&mut self, vrs: &[fmi2ValueReference], out: &mut [f64]) -> Res {
        let vs = vrs
            .iter()
            .map(|&vr| var(vr, Type::Real))
            .collect::<Res<Vec<_>>>()?;
        let o = if vs.iter().any(|v| v.causality == Causality::Output) {
            Some(self.outputs_now()?)
        } else {
            None
        };
        for (v, x) in vs.iter().zip(out.iter_mut()) {
            *x = match v.slot {
                Slot::RealParam(i) => match self.values.reals[i] {
                    Some(x) => x,
                    None => self.unset_value(v)?,
                },
                Slot::Input(i) => match self.values.inputs[i] {
                    Some(x) => x,
                    None => self.unset_value(v)?,
                },
                Slot::FidelityReal(i) => match self.values.fidelity_reals[i] {
                    Some(x) => x,
                    None => self.unset_value(v)?,
                },
                Slot::Out(k) => out_value(o.as_ref().unwrap(), self.chosen.as_ref(), k),
                _ => unreachable!("real variables only"),
            };
        }
        Ok(fmi2OK)
    }

    pub fn get_integer(&mut self, vrs: &[fmi2ValueReference], out: &mut [i32]) -> Res {
        let vs = vrs
            .iter()
            .map(|&vr| var(vr, Type::Integer))
            .collect::<Res<Vec<_>>>()?;
        let o = if vs.iter().any(|v| v.causality == Causality::Output) {
            Some(self.outputs_now()?)
        } else {
            None
        };
        for (v, x) in vs.iter().zip(out.iter_mut()) {
            *x = match v.slot {
                Slot::MeshLevel => match self.values.mesh_level {
                    Some(n) => n,
                    None => self.unset_value(v)? as i32,
                },
                Slot::Fidelity => self.values.fidelity.unwrap_or(0),
                Slot::Out(k) => out_value(o.as_ref().unwrap(), self.chosen.as_ref(), k)
                    .min(i32::MAX as f64) as i32,
                _ => unreachable!("integer variables only"),
            };
        }
        Ok(fmi2OK)
    }

    /// `fmi2SetRealInputDerivatives`: derivatives of inputs at the current communication
    /// point, used by the next fmi2DoStep only (orders 1..=MAX_INPUT_DERIVATIVE_ORDER).
    pub fn set_input_derivatives(
        &mut self,
        vrs: &[fmi2ValueReference],
        orders: &[i32],
        vals: &[f64],
    ) -> Res {
        let mut todo = Vec::with_capacity(vrs.len());
        for ((&vr, &k), &x) in vrs.iter().zip(orders).zip(vals) {
            let v = var(vr, Type::Real)?;
            let Slot::Input(i) = v.slot else {
                return Err(Fail::Arg(format!(
                    "variable {} is not an input: only inputs have derivatives",
                    v.name
                )));
            };
            if !(1..=MAX_INPUT_DERIVATIVE_ORDER as i32).contains(&k) {
                return Err(Fail::Arg(format!(
                    "variable {}: derivative order {k} is outside 1..={MAX_INPUT_DERIVATIVE_ORDER}",
                    v.name
                )));
            }
            if !x.is_finite() {
                return Err(Fail::Arg(format!(
                    "variable {}: derivative of order {k} = {x} is not finite",
                    v.name
                )));
            }
            todo.push((i, k as usize, x));
        }
        for (i, k, x) in todo {
            self.values.derivatives[k - 1][i] = x;
            self.values.derivative_order = self.values.derivative_order.max(k);
        }
        Ok(fmi2OK)
    }

    pub fn get_string(&mut self, vrs: &[fmi2ValueReference]) -> Res<Vec<*const fmi2Char>> {
        for &vr in vrs {
            var(vr, Type::String)?;
        }
        let scene = self.values.scene().replace('\0', "");
        self.strings = vrs
            .iter()
            .map(|_| CString::new(scene.clone()).unwrap_or_default())
            .collect();
        Ok(self.strings.iter().map(|s| s.as_ptr()).collect())
    }

    pub fn do_step(&mut self, t: f64, h: f64) -> Res {
        if !(h.is_finite() && h > 0.0) {
            return Err(Fail::Arg(format!(
                "communicationStepSize = {h} must be finite and > 0"
            )));
        }
        if !t.is_finite() || !close(t, self.time) {
            return Err(Fail::Arg(format!(
                "currentCommunicationPoint = {t} differs from the FMU time {}",
                self.time
            )));
        }
        if let Some(stop) = self.stop_time {
            if t + h > stop && !close(t + h, stop) {
                return Err(Fail::Arg(format!(
                    "step to {} goes past stopTime = {stop}",
                    t + h
                )));
            }
        }
        if self.panic_on_step {
            panic!(
                "forced panic in {}DoStep (test hook {})",
                self.api,
                variables::TEST_PANIC_ENV
            );
        }
        let m = self
            .model
            .as_mut()
            .ok_or_else(|| Fail::Error("no model in stepComplete".into()))?;
        let inputs = self.values.step_inputs(m.pivot_position(), m.force_d());
        // Input derivatives hold for this step only.
        self.values.derivatives = Default::default();
        self.values.derivative_order = 0;
        match m.advance(h, &inputs) {
            Ok(_) => {
                self.outputs = m.outputs();
                self.time = t + h;
                self.last_successful_time = self.time;
                Ok(fmi2OK)
            }
            Err(e) => {
                // The model kept its state at t: a master may stop or roll back.
                self.terminated = true;
                self.last_successful_time = self.time;
                self.state = State::StepFailed;
                self.log.log(
                    fmi2Discard,
                    logging::DISCARD,
                    &format!(
                        "{}DoStep from t = {t} with h = {h} failed, state kept at t = {}: {e}",
                        self.api, self.time
                    ),
                );
                Ok(fmi2Discard)
            }
        }
    }

    pub fn snapshot(&self) -> Res<Snapshot> {
        let model = match &self.model {
            Some(m) => Some(m.state().map_err(|e| Fail::Arg(e.to_string()))?),
            None => None,
        };
        Ok(Snapshot {
            magic: SNAPSHOT_MAGIC,
            num_dofs: self.model.as_ref().map_or(0, |m| m.num_dofs() as u64),
            fmi: FmiSaved {
                state: self.state,
                time: self.time,
                start_time: self.start_time,
                stop_time: self.stop_time,
                values: self.values.clone(),
                terminated: self.terminated,
                last_successful_time: self.last_successful_time,
                built: self.built.clone(),
                chosen: self.chosen,
            },
            model,
        })
    }

    pub fn restore(&mut self, s: &Snapshot) -> Res {
        if matches!(
            s.fmi.state,
            State::StartEnd | State::StepInProgress | State::Fatal
        ) {
            return Err(Fail::Arg(format!(
                "FMU state holds the illegal state {:?}",
                s.fmi.state
            )));
        }
        match (&s.model, &s.fmi.built) {
            (Some(bytes), Some(cfg)) => {
                if self.model.is_none() || self.built.as_ref() != Some(cfg) {
                    self.build(cfg.clone(), s.fmi.chosen.as_ref())?;
                }
                let m = self.model.as_mut().expect("built above");
                if m.num_dofs() as u64 != s.num_dofs {
                    return Err(Fail::Error(format!(
                        "FMU state has {} DOFs, the model {}",
                        s.num_dofs,
                        m.num_dofs()
                    )));
                }
                m.set_state(bytes).map_err(|e| Fail::Error(e.to_string()))?;
                self.outputs = m.outputs();
            }
            (None, _) => {
                self.model = None;
                self.built = None;
                self.chosen = None;
                self.outputs = Outputs::default();
            }
            (Some(_), None) => {
                return Err(Fail::Arg(
                    "FMU state: model data without its configuration".into(),
                ));
            }
        }
        let f = &s.fmi;
        self.state = f.state;
        self.time = f.time;
        self.start_time = f.start_time;
        self.stop_time = f.stop_time;
        self.values = f.values.clone();
        self.terminated = f.terminated;
        self.last_successful_time = f.last_successful_time;
        Ok(fmi2OK)
    }
}

/// Serialized FMU state layout (all integers little-endian):
/// `"RKDMSFMU"`, format version u32, GUID length u32 + GUID bytes, DOF count u64,
/// FMI part length u64 + JSON, model part length u64 (u64::MAX: no model) + bytes,
/// FNV-1a 64 checksum of everything before it. Floats inside are exact (round-trip JSON).
pub const SER_MAGIC: &[u8; 8] = b"RKDMSFMU";
pub const SER_VERSION: u32 = 2;

fn fnv(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

pub fn serialize(s: &Snapshot, guid: &str) -> Res<Vec<u8>> {
    let fmi = serde_json::to_vec(&s.fmi).map_err(|e| Fail::Arg(format!("FMU state: {e}")))?;
    let mut out = Vec::new();
    out.extend_from_slice(SER_MAGIC);
    out.extend_from_slice(&SER_VERSION.to_le_bytes());
    out.extend_from_slice(&(guid.len() as u32).to_le_bytes());
    out.extend_from_slice(guid.as_bytes());
    out.extend_from_slice(&s.num_dofs.to_le_bytes());
    out.extend_from_slice(&(fmi.len() as u64).to_le_bytes());
    out.extend_from_slice(&fmi);
    match &s.model {
        Some(m) => {
            out.extend_from_slice(&(m.len() as u64).to_le_bytes());
            out.extend_from_slice(m);
        }
        None => out.extend_from_slice(&u64::MAX.to_le_bytes()),
    }
    let c = fnv(&out);
    out.extend_from_slice(&c.to_le_bytes());
    Ok(out)
}

pub fn deserialize(b: &[u8], guid: &str) -> Res<Snapshot> {
    let bad = |why: &str| Fail::Arg(format!("serialized FMU state ({} bytes): {why}", b.len()));
    if b.len() < 8 + 4 + 4 + 8 + 8 + 8 + 8 {
        return Err(bad("too short"));
    }
    let (body, tail) = b.split_at(b.len() - 8);
    if fnv(body).to_le_bytes() != tail {
        return Err(bad("checksum mismatch (corrupted or truncated)"));
    }
    let mut pos = 0usize;
    let mut take = |n: usize| -> Res<&[u8]> {
        let end = pos
            .checked_add(n)
            .filter(|&e| e <= body.len())
            .ok_or_else(|| bad("truncated"))?;
        let s = &body[pos..end];
        pos = end;
        Ok(s)
    };
    if take(8)? != SER_MAGIC {
        return Err(bad("not an rkdms FMU state (magic)"));
    }
    let ver = u32::from_le_bytes(take(4)?.try_into().unwrap());
    if ver != SER_VERSION {
        return Err(bad(&format!(
            "format version {ver}, this FMU reads {SER_VERSION}"
        )));
    }
    let gl = u32::from_le_bytes(take(4)?.try_into().unwrap()) as usize;
    let g = take(gl)?;
    if g != guid.as_bytes() {
        return Err(bad(&format!(
            "saved by another FMU (GUID {})",
            String::from_utf8_lossy(g)
        )));
    }
    let num_dofs = u64::from_le_bytes(take(8)?.try_into().unwrap());
    let fl = u64::from_le_bytes(take(8)?.try_into().unwrap());
    let fmi_bytes = take(usize::try_from(fl).map_err(|_| bad("length"))?)?;
    let fmi: FmiSaved = serde_json::from_slice(fmi_bytes).map_err(|e| bad(&e.to_string()))?;
    let ml = u64::from_le_bytes(take(8)?.try_into().unwrap());
    let model = if ml == u64::MAX {
        None
    } else {
        Some(take(usize::try_from(ml).map_err(|_| bad("length"))?)?.to_vec())
    };
    if pos != body.len() {
        return Err(bad("trailing bytes"));
    }
    Ok(Snapshot {
        magic: SNAPSHOT_MAGIC,
        num_dofs,
        fmi,
        model,
    })
}
