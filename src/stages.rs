//! Wall time, CPU time and memory of the stages of a set-up, for `rkdms bench shell`.
//!
//! Memory comes from /proc/self/status: the resident set after each stage (VmRSS) and the peak
//! inside it (VmHWM, which [`Stages::mark`] resets through /proc/self/clear_refs so that each
//! stage has its own high-water mark). Where /proc is missing the memory fields are `None`.

use serde::{Deserialize, Serialize};
use std::time::Instant;

/// One finished stage.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StageRecord {
    pub name: String,
    pub seconds: f64,
    /// CPU time of the process (user + system, all threads) during the stage.
    pub cpu_seconds: f64,
    /// Resident set at the end of the stage (MiB).
    pub rss_mib: Option<f64>,
    /// Peak resident set during the stage (MiB); the process-wide peak so far if the high-water
    /// mark cannot be reset (`peak_is_stage` false).
    pub peak_mib: Option<f64>,
    pub peak_is_stage: bool,
}

/// A stage clock; [`Stages::disabled`] records nothing and touches no /proc file.
#[derive(Debug)]
pub struct Stages {
    enabled: bool,
    t: Instant,
    cpu: f64,
    reset_ok: bool,
    pub list: Vec<StageRecord>,
}

impl Stages {
    /// Starts the first stage now (and resets the high-water mark).
    pub fn start() -> Stages {
        Stages {
            enabled: true,
            t: Instant::now(),
            cpu: cpu_seconds(),
            reset_ok: reset_peak(),
            list: Vec::new(),
        }
    }
    pub fn disabled() -> Stages {
        Stages {
            enabled: false,
            t: Instant::now(),
            cpu: 0.0,
            reset_ok: false,
            list: Vec::new(),
        }
    }
    /// Ends the current stage under `name` and starts the next one.
    pub fn mark(&mut self, name: &str) {
        if !self.enabled {
            return;
        }
        let cpu = cpu_seconds();
        self.list.push(StageRecord {
            name: name.to_string(),
            seconds: self.t.elapsed().as_secs_f64(),
            cpu_seconds: cpu - self.cpu,
            rss_mib: status_mib("VmRSS:"),
            peak_mib: status_mib("VmHWM:"),
            peak_is_stage: self.reset_ok,
        });
        self.reset_ok = reset_peak();
        self.cpu = cpu_seconds();
        self.t = Instant::now();
    }
}

/// A field of /proc/self/status in MiB (`key` with its colon, e.g. "VmHWM:").
pub fn status_mib(key: &str) -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(key))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Resets VmHWM to the current VmRSS (Linux: "5" to /proc/self/clear_refs); false if refused.
pub fn reset_peak() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// User + system CPU seconds of this process (all threads).
pub fn cpu_seconds() -> f64 {
    // SAFETY: getrusage only writes the zero-initialised struct it is given.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } != 0 {
        return 0.0;
    }
    let tv = |t: libc::timeval| t.tv_sec as f64 + 1e-6 * t.tv_usec as f64;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stages_record_nonnegative_times_and_disabled_records_nothing() {
        let mut s = Stages::start();
        let v: Vec<f64> = (0..100_000).map(|i| i as f64).collect();
        s.mark("fill");
        assert!(v[99_999] > 0.0);
        assert_eq!(s.list.len(), 1);
        let r = &s.list[0];
        assert!(r.seconds >= 0.0 && r.cpu_seconds >= 0.0);
        if let (Some(rss), Some(peak)) = (r.rss_mib, r.peak_mib) {
            assert!(rss > 0.0 && peak > 0.0);
        }
        let mut d = Stages::disabled();
        d.mark("x");
        assert!(d.list.is_empty());
    }
}
