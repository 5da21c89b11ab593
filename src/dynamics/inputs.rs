//! Inputs over one `advance` from t₀ to t₀ + h, as a co-simulation master gives them: a value
//! set at t₀ and, optionally, its time derivatives at t₀ (FMI `SetRealInputDerivatives`).
//!
//! * A **kinematic** input (the pivot position) must stay continuous, or the index-3 constraint
//!   would see a jump and answer with an impulse. Its trajectory is
//!   `p(t₀ + s) = u + Σ_k u⁽ᵏ⁾ sᵏ/k! + (p₀ − u)(1 − s/h)`, s ∈ [0, h]: it starts where the
//!   pivot is (p₀), any difference to the value set is removed linearly over the step, and the
//!   derivatives extrapolate. Without derivatives this is the ramp from the previous to the new
//!   value across the step (a lag of one communication step); with the exact first derivative
//!   of a motion it follows that motion to second order.
//! * A **force** input may jump: it is held at the value set (zero-order hold), or extrapolated
//!   by its derivatives, `f(t₀ + s) = u + Σ_k u⁽ᵏ⁾ sᵏ/k!`.
//!
//! Units: those of the input (m for positions, N for forces), derivative k in unit/sᵏ.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Highest derivative order accepted for an input.
pub const MAX_INPUT_DERIVATIVE_ORDER: usize = 2;

/// A 3-vector input for one step: the value set at t₀ and its derivatives there
/// (`derivatives[k]` is the (k+1)-th; missing orders are zero).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct InputSignal {
    pub value: [f64; 3],
    pub derivatives: Vec<[f64; 3]>,
}

impl InputSignal {
    pub fn held(value: [f64; 3]) -> InputSignal {
        InputSignal {
            value,
            derivatives: Vec::new(),
        }
    }

    /// Finite values, at most [`MAX_INPUT_DERIVATIVE_ORDER`] derivatives; `what` names the input.
    pub fn validate(&self, what: &str) -> Result<()> {
        if self.derivatives.len() > MAX_INPUT_DERIVATIVE_ORDER {
            return Err(Error::Input(format!(
                "{what}: derivative order {} is above the supported {MAX_INPUT_DERIVATIVE_ORDER}",
                self.derivatives.len()
            )));
        }
        if let Some(x) = self
            .value
            .iter()
            .chain(self.derivatives.iter().flatten())
            .find(|x| !x.is_finite())
        {
            return Err(Error::Input(format!("{what}: non-finite value {x}")));
        }
        Ok(())
    }
}

/// The inputs of one advance; `None` holds the input where it is.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepInputs {
    /// Prescribed position of the pivot A (m): continuous trajectory.
    pub pivot: Option<InputSignal>,
    /// External force at D (N): held or extrapolated.
    pub force_d: Option<InputSignal>,
}

impl StepInputs {
    /// Validates both inputs (finite values, supported derivative orders).
    pub fn validate(&self) -> Result<()> {
        if let Some(p) = &self.pivot {
            p.validate("pivot input")?;
        }
        if let Some(f) = &self.force_d {
            f.validate("force input at D")?;
        }
        Ok(())
    }
}

/// An input's trajectory over [t₀, t₀ + h] (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    t0: f64,
    h: f64,
    signal: InputSignal,
    /// Start of a continuous trajectory (None: held or extrapolated from the value).
    from: Option<[f64; 3]>,
}

impl Trajectory {
    /// Continuous from `from` (the kinematic inputs).
    pub fn continuous(t0: f64, h: f64, from: [f64; 3], signal: &InputSignal) -> Trajectory {
        Trajectory {
            t0,
            h,
            signal: signal.clone(),
            from: Some(from),
        }
    }

    /// Held at the value, or extrapolated by the derivatives (the force inputs).
    pub fn held(t0: f64, h: f64, signal: &InputSignal) -> Trajectory {
        Trajectory {
            t0,
            h,
            signal: signal.clone(),
            from: None,
        }
    }

    /// Value at time t (clamped to the interval).
    pub fn at(&self, t: f64) -> [f64; 3] {
        self.eval((t - self.t0).clamp(0.0, self.h))
    }

    /// Value at the end of the interval (s = h exactly).
    pub fn end(&self) -> [f64; 3] {
        self.eval(self.h)
    }

    fn eval(&self, s: f64) -> [f64; 3] {
        let mut u = self.signal.value;
        let mut fac = 1.0;
        for (k, d) in self.signal.derivatives.iter().enumerate() {
            fac *= s / (k + 1) as f64;
            for i in 0..3 {
                u[i] += d[i] * fac;
            }
        }
        if let Some(p0) = self.from {
            let w = 1.0 - s / self.h;
            for i in 0..3 {
                // Exactly u when p0 == u: an input set to where it is does not move it.
                u[i] += (p0[i] - self.signal.value[i]) * w;
            }
        }
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn continuous_trajectory_starts_where_the_input_is_and_ends_at_the_extrapolated_value() {
        let sig = InputSignal {
            value: [1.0, 2.0, 3.0],
            derivatives: vec![[0.5, 0.0, -1.0], [2.0, 0.0, 0.0]],
        };
        let tr = Trajectory::continuous(10.0, 0.1, [0.9, 2.0, 3.2], &sig);
        assert_eq!(tr.at(10.0), [0.9, 2.0, 3.2]);
        let e = tr.end();
        assert!((e[0] - (1.0 + 0.05 + 2.0 * 0.01 / 2.0)).abs() < 1e-15);
        assert_eq!(e[1], 2.0);
        assert!((e[2] - (3.0 - 0.1)).abs() < 1e-15);
        // Linear blend in between.
        let m = tr.at(10.05);
        assert!((m[1] - 2.0).abs() < 1e-15);
        // Set to where it is, no derivatives: bitwise constant.
        let still = Trajectory::continuous(
            0.0,
            0.01,
            [0.3, -0.1, 1e-17],
            &InputSignal::held([0.3, -0.1, 1e-17]),
        );
        for s in [0.0, 0.003, 0.01, 0.02] {
            assert_eq!(still.at(s), [0.3, -0.1, 1e-17]);
        }
    }

    #[test]
    fn held_trajectory_keeps_a_step_change() {
        let tr = Trajectory::held(0.0, 0.01, &InputSignal::held([5.0, 0.0, 0.0]));
        assert_eq!(tr.at(0.0), [5.0, 0.0, 0.0]);
        assert_eq!(tr.end(), [5.0, 0.0, 0.0]);
    }

    #[test]
    fn validation_names_the_input() {
        let bad = InputSignal {
            value: [f64::NAN, 0.0, 0.0],
            derivatives: vec![],
        };
        assert!(
            bad.validate("pivot")
                .unwrap_err()
                .to_string()
                .contains("pivot")
        );
        let deep = InputSignal {
            value: [0.0; 3],
            derivatives: vec![[0.0; 3]; 3],
        };
        assert!(deep.validate("x").is_err());
    }
}
