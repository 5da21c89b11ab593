//! A minimal in-process master over the exported FMI 2.0 ([`Host`]) and FMI 3.0 ([`Host3`])
//! functions (used by tests and
//! `rkdms bench fmu`). Its logger collects messages.
//!
//! Stable Rust cannot define a C-variadic function, so the logger is a six-argument
//! `extern "C"` function called through the variadic pointer type. On x86-64 System V (and
//! AArch64 for integer/pointer arguments) the first six arguments travel in the same registers
//! either way; the FMU always calls it as `(env, name, status, category, "%s", msg)`.

use super::fmi2::*;
use super::types::*;
use std::ffi::{CStr, CString, c_char};
use std::sync::Mutex;

/// Messages received by the logger: (status, category, text).
pub type Messages = Mutex<Vec<(i32, String, String)>>;

unsafe extern "C" fn collect(
    env: fmi2ComponentEnvironment,
    _name: fmi2String,
    status: fmi2Status,
    category: fmi2String,
    fmt: fmi2String,
    msg: *const c_char,
) {
    let s = |p: *const c_char| {
        if p.is_null() {
            String::new()
        } else {
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    let (cat, fmt, msg) = (s(category), s(fmt), s(msg));
    let text = if fmt == "%s" { msg } else { fmt };
    if let Some(m) = unsafe { (env as *const Messages).as_ref() } {
        m.lock().unwrap().push((status, cat, text));
    }
}

/// The callback struct for [`fmi2Instantiate`] with the collecting logger; `messages` must
/// outlive the instance.
pub fn callbacks(messages: &Messages) -> fmi2CallbackFunctions {
    // SAFETY: see the module documentation on the variadic logger.
    let logger: Logger = unsafe {
        std::mem::transmute::<
            unsafe extern "C" fn(
                fmi2ComponentEnvironment,
                fmi2String,
                fmi2Status,
                fmi2String,
                fmi2String,
                *const c_char,
            ),
            Logger,
        >(collect)
    };
    fmi2CallbackFunctions {
        logger: Some(logger),
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: messages as *const Messages as *mut _,
    }
}

/// One instance driven from Rust.
pub struct Host {
    pub c: fmi2Component,
    pub messages: Box<Messages>,
}

// SAFETY: an instance may be called from any thread, one call at a time (the `&mut self` API).
unsafe impl Send for Host {}

impl Host {
    /// Instantiates with the given GUID and resource URI; None if the FMU refused.
    pub fn new(name: &str, guid: &str, resources: &str, logging_on: bool) -> Option<Host> {
        let messages: Box<Messages> = Box::new(Mutex::new(Vec::new()));
        let cb = callbacks(&messages);
        let (n, g, r) = (
            CString::new(name).unwrap(),
            CString::new(guid).unwrap(),
            CString::new(resources).unwrap(),
        );
        let c = fmi2Instantiate(
            n.as_ptr(),
            fmi2CoSimulation,
            g.as_ptr(),
            r.as_ptr(),
            &cb,
            fmi2False,
            logging_on as fmi2Boolean,
        );
        (!c.is_null()).then_some(Host { c, messages })
    }

    pub fn set_real(&mut self, vr: &[u32], v: &[f64]) -> fmi2Status {
        fmi2SetReal(self.c, vr.as_ptr(), vr.len(), v.as_ptr())
    }
    pub fn set_integer(&mut self, vr: &[u32], v: &[i32]) -> fmi2Status {
        fmi2SetInteger(self.c, vr.as_ptr(), vr.len(), v.as_ptr())
    }
    pub fn set_string(&mut self, vr: u32, v: &str) -> fmi2Status {
        let s = CString::new(v).unwrap();
        let p = s.as_ptr();
        fmi2SetString(self.c, &vr, 1, &p)
    }
    pub fn get_real(&mut self, vr: &[u32]) -> (fmi2Status, Vec<f64>) {
        let mut out = vec![f64::NAN; vr.len()];
        let s = fmi2GetReal(self.c, vr.as_ptr(), vr.len(), out.as_mut_ptr());
        (s, out)
    }
    /// SetupExperiment(start, stop), Enter and Exit initialization mode.
    pub fn initialize(&mut self, start: f64, stop: Option<f64>) -> fmi2Status {
        let s = fmi2SetupExperiment(
            self.c,
            fmi2False,
            0.0,
            start,
            stop.is_some() as fmi2Boolean,
            stop.unwrap_or(0.0),
        );
        if s != fmi2OK {
            return s;
        }
        let s = fmi2EnterInitializationMode(self.c);
        if s != fmi2OK {
            return s;
        }
        fmi2ExitInitializationMode(self.c)
    }
    pub fn do_step(&mut self, t: f64, h: f64) -> fmi2Status {
        fmi2DoStep(self.c, t, h, fmi2True)
    }
    /// Text of all messages so far.
    pub fn log_text(&self) -> String {
        let m = self.messages.lock().unwrap();
        m.iter().map(|(_, c, t)| format!("[{c}] {t}\n")).collect()
    }
}

impl Drop for Host {
    fn drop(&mut self) {
        fmi2FreeInstance(self.c);
    }
}

// ---------------------------------------------------------------- FMI 3.0

use super::fmi3::*;
use super::types3::*;

unsafe extern "C" fn collect3(
    env: fmi3InstanceEnvironment,
    status: fmi3Status,
    category: fmi3String,
    message: fmi3String,
) {
    let s = |p: *const c_char| {
        if p.is_null() {
            String::new()
        } else {
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    if let Some(m) = unsafe { (env as *const Messages).as_ref() } {
        m.lock().unwrap().push((status, s(category), s(message)));
    }
}

/// What `fmi3DoStep` returned through its pointers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepFlags {
    pub event_handling_needed: bool,
    pub terminate_simulation: bool,
    pub early_return: bool,
    pub last_successful_time: f64,
}

/// One FMI 3.0 instance driven from Rust (its logger collects messages; all categories on
/// when `logging_on`).
pub struct Host3 {
    pub c: fmi3Instance,
    pub messages: Box<Messages>,
}

// SAFETY: as for Host.
unsafe impl Send for Host3 {}

impl Host3 {
    /// Instantiates for co-simulation with the given token and resource directory; Err with
    /// the logged messages if the FMU refused.
    pub fn new(
        name: &str,
        token: &str,
        resources: &str,
        logging_on: bool,
    ) -> Result<Host3, String> {
        let messages: Box<Messages> = Box::new(Mutex::new(Vec::new()));
        let (n, t, r) = (
            CString::new(name).unwrap(),
            CString::new(token).unwrap(),
            CString::new(resources).unwrap(),
        );
        let c = fmi3InstantiateCoSimulation(
            n.as_ptr(),
            t.as_ptr(),
            r.as_ptr(),
            false,
            logging_on,
            false,
            false,
            std::ptr::null(),
            0,
            &*messages as *const Messages as *mut _,
            Some(collect3),
            None,
        );
        if c.is_null() {
            let m = messages.lock().unwrap();
            return Err(m.iter().map(|(_, _, t)| format!("{t}\n")).collect());
        }
        Ok(Host3 { c, messages })
    }

    pub fn set_f64(&mut self, vr: &[u32], v: &[f64]) -> fmi3Status {
        fmi3SetFloat64(self.c, vr.as_ptr(), vr.len(), v.as_ptr(), v.len())
    }
    pub fn set_i32(&mut self, vr: &[u32], v: &[i32]) -> fmi3Status {
        fmi3SetInt32(self.c, vr.as_ptr(), vr.len(), v.as_ptr(), v.len())
    }
    pub fn set_string(&mut self, vr: u32, v: &str) -> fmi3Status {
        let s = CString::new(v).unwrap();
        let p = s.as_ptr();
        fmi3SetString(self.c, &vr, 1, &p, 1)
    }
    /// Gets `n_values` Float64 values of the value references (arrays count 3).
    pub fn get_f64(&mut self, vr: &[u32], n_values: usize) -> (fmi3Status, Vec<f64>) {
        let mut out = vec![f64::NAN; n_values];
        let s = fmi3GetFloat64(self.c, vr.as_ptr(), vr.len(), out.as_mut_ptr(), n_values);
        (s, out)
    }
    pub fn get_i32(&mut self, vr: &[u32]) -> (fmi3Status, Vec<i32>) {
        let mut out = vec![i32::MIN; vr.len()];
        let s = fmi3GetInt32(self.c, vr.as_ptr(), vr.len(), out.as_mut_ptr(), vr.len());
        (s, out)
    }
    /// Enter (with start and stop time) and exit initialization mode.
    pub fn initialize(&mut self, start: f64, stop: Option<f64>) -> fmi3Status {
        let s = fmi3EnterInitializationMode(
            self.c,
            false,
            0.0,
            start,
            stop.is_some(),
            stop.unwrap_or(0.0),
        );
        if s != fmi3OK {
            return s;
        }
        fmi3ExitInitializationMode(self.c)
    }
    pub fn do_step(&mut self, t: f64, h: f64) -> (fmi3Status, StepFlags) {
        let mut f = StepFlags {
            event_handling_needed: true,
            terminate_simulation: true,
            early_return: true,
            last_successful_time: f64::NAN,
        };
        let s = fmi3DoStep(
            self.c,
            t,
            h,
            true,
            &mut f.event_handling_needed,
            &mut f.terminate_simulation,
            &mut f.early_return,
            &mut f.last_successful_time,
        );
        (s, f)
    }
    /// Text of all messages so far.
    pub fn log_text(&self) -> String {
        let m = self.messages.lock().unwrap();
        m.iter().map(|(_, c, t)| format!("[{c}] {t}\n")).collect()
    }
}

impl Drop for Host3 {
    fn drop(&mut self) {
        fmi3FreeInstance(self.c);
    }
}
