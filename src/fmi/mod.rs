//! FMI 2.0 co-simulation FMU of the double pendulum.
//!
//! * [`fmi2`]: the 34 exported `extern "C"` functions with panic guards.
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
pub mod host;
pub mod instance;
pub mod logging;
pub mod model;
pub mod model_description;
pub mod package;
pub mod state_machine;
pub mod test_model;
pub mod types;
pub mod uri;
pub mod variables;
