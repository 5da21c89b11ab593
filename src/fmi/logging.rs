//! Logging through the master's variadic callback. Every message goes out as
//! `logger(env, instanceName, status, category, "%s", message)`, so a `%` in the text is never
//! interpreted (fmpy formats with vsnprintf into 2 KB; longer messages are cut there).

use super::types::{Logger, fmi2ComponentEnvironment, fmi2Status};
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
            env,
            name: c_string(name),
            logging_on: on,
            enabled: [true; CATEGORIES.len()],
        }
    }

    /// Errors, discards and warnings are always passed on; events only with debug logging on
    /// and their category enabled.
    pub fn log(&self, status: fmi2Status, category: usize, msg: &str) {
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

    /// `fmi2SetDebugLogging`: `names` empty applies `on` to all categories.
    pub fn set_debug(&mut self, on: bool, names: &[String]) -> Result<(), String> {
        self.logging_on = on;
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
