//! Logging through the master's callback. FMI 2: every message goes out through the variadic
//! logger as `logger(env, instanceName, status, category, "%s", message)`, so a `%` in the text
//! is never interpreted (fmpy formats with vsnprintf into 2 KB; longer messages are cut there).
//! FMI 3: `logMessage(env, status, category, message)` (not variadic).
//!
//! Which messages go out: FMI 2 passes errors, discards and warnings always and events only
//! with debug logging on; FMI 3 (spec §2.3.1, `loggingOn`) passes a message only when its
//! category is enabled: all are enabled by `loggingOn = true` at instantiation and none by
//! `false`, and `fmi3SetDebugLogging` changes them.

use super::types::{Logger, fmi2ComponentEnvironment, fmi2Status};
use super::types3::fmi3LogMessageCallback;
use std::ffi::{CString, c_char};

/// Log categories declared in modelDescription.xml (index = position).
pub const CATEGORIES: [(&str, &str); 4] = [
    ("logEvents", "calls and events (only with debug logging on)"),
    ("logStatusWarning", "warnings"),
    ("logStatusDiscard", "discarded steps"),
    ("logStatusError", "errors (always logged)"),
];

pub const EVENTS: usize = 0;
pub const WARNING: usize = 1;
pub const DISCARD: usize = 2;
pub const ERROR: usize = 3;

/// The copied-out logger of one instance (never the master's struct pointer).
pub struct LogSink {
    pub logger: Option<Logger>,
    /// Set for an FMI 3 instance (then `logger` is None).
    pub logger3: fmi3LogMessageCallback,
    pub env: fmi2ComponentEnvironment,
    pub name: CString,
    pub logging_on: bool,
    pub enabled: [bool; CATEGORIES.len()],
}

// SAFETY: the environment pointer is only handed back to the master's own callback, which the
// FMI standard requires to be callable from whatever thread calls the instance.
unsafe impl Send for LogSink {}

fn c_string(s: &str) -> CString {
    CString::new(s.replace('\0', "\\0")).unwrap_or_default()
}

impl LogSink {
    pub fn new(
        logger: Option<Logger>,
        env: fmi2ComponentEnvironment,
        name: &str,
        on: bool,
    ) -> Self {
        LogSink {
            logger,
            logger3: None,
            env,
            name: c_string(name),
            logging_on: on,
            enabled: [true; CATEGORIES.len()],
        }
    }

    /// The sink of an FMI 3 instance: every category enabled when `on`, none otherwise.
    pub fn new3(
        logger: fmi3LogMessageCallback,
        env: fmi2ComponentEnvironment,
        name: &str,
        on: bool,
    ) -> Self {
        LogSink {
            logger: None,
            logger3: logger,
            env,
            name: c_string(name),
            logging_on: on,
            enabled: [on; CATEGORIES.len()],
        }
    }

    /// Whether call-by-call event messages go out.
    pub fn events_on(&self) -> bool {
        (self.logging_on || self.logger3.is_some()) && self.enabled[EVENTS]
    }

    /// Errors, discards and warnings are always passed on; events only with debug logging on
    /// and their category enabled.
    pub fn log(&self, status: fmi2Status, category: usize, msg: &str) {
        if let Some(f) = self.logger3 {
            if !self.enabled[category] {
                return;
            }
            let cat = c_string(CATEGORIES[category].0);
            let m = c_string(msg);
            // SAFETY: the pointer came from the master as an fmi3LogMessageCallback; both
            // strings live across the call.
            unsafe { f(self.env, status, cat.as_ptr(), m.as_ptr()) };
            return;
        }
        if category == EVENTS && !(self.logging_on && self.enabled[EVENTS]) {
            return;
        }
        let Some(f) = self.logger else { return };
        let cat = c_string(CATEGORIES[category].0);
        let m = c_string(msg);
        // SAFETY: the pointer came from the master as an fmi2CallbackLogger; all strings live
        // across the call; "%s" consumes exactly one `const char*` vararg.
        unsafe {
            f(
                self.env,
                self.name.as_ptr(),
                status,
                cat.as_ptr(),
                c"%s".as_ptr() as *const c_char,
                m.as_ptr(),
            )
        };
    }

    /// `fmi2SetDebugLogging` / `fmi3SetDebugLogging`: `names` empty applies `on` to all
    /// categories. (FMI 3 has no separate debug switch: only the categories count.)
    pub fn set_debug(&mut self, on: bool, names: &[String]) -> Result<(), String> {
        if self.logger3.is_none() {
            self.logging_on = on;
        }
        if names.is_empty() {
            self.enabled = [on; CATEGORIES.len()];
            return Ok(());
        }
        for n in names {
            match CATEGORIES.iter().position(|c| c.0 == n) {
                Some(i) => self.enabled[i] = on,
                None => return Err(format!("unknown log category \"{n}\"")),
            }
        }
        Ok(())
    }
}
