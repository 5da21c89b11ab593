//! FMI 2.0 and FMI 3.0 co-simulation FMUs of the double pendulum (one library exports both).
//!
//! * [`fmi2`]: the 34 exported FMI 2.0 `extern "C"` functions with panic guards.
//! * [`fmi3`]: the 75 exported FMI 3.0 functions (co-simulation; the others refuse), same guards.
//! * [`types3`], [`state_machine3`]: the FMI 3 C types and the 3.0 call-sequence table.
//! * [`types`]: the FMI C types under their standard names (used by cbindgen for the header).
//! * [`state_machine`]: the call-sequence table as data.
//! * [`variables`]: the one variable table (value references, XML, GUID).
//! * [`instance`]: one instance: values, model, FMU states and their serialization.
//! * [`model`]: the interface to the integrator and [`model::build_model`], the one switch.
//! * [`test_model`]: the rigid plumbing double pendulum behind the FMU until the shell
//!   simulation lands.
//! * [`model_description`], [`package`]: `modelDescription.xml` and the `.fmu` archive.
//! * [`uri`], [`logging`]: resource-location parsing and the master's logger.
//! * [`host`]: a minimal in-process master for tests and benchmarks.

pub mod fmi2;
pub mod fmi3;
pub mod host;
pub mod instance;
pub mod logging;
pub mod model;
pub mod model_description;
pub mod package;
pub mod state_machine;
pub mod state_machine3;
pub mod test_model;
pub mod types;
pub mod types3;
pub mod uri;
pub mod variables;
