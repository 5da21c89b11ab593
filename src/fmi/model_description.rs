//! `modelDescription.xml`, generated from [`super::variables::VARIABLES`].

use super::logging::CATEGORIES;
use super::model::Overrides;
use super::variables::{self, Causality, Start, Type, UNITS, VARIABLES};
use crate::error::{Error, Result};
use std::fmt::Write;

const DESCRIPTION: &str = "Double pendulum of two octant Kirchhoff-Love shells (DMS splines, generalized-alpha); scene plumbing_pendulum.json selects a rigid point-mass model";

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Shortest decimal text that reads back to the same f64 (Rust's `{:?}` for f64).
fn real(x: f64) -> String {
    format!("{x:?}")
}

/// The complete XML text for the packaged scene whose values `defaults` holds
/// ([`crate::fmi::model::scene_defaults`]): they are the start values of the parameters and of
/// the pivot. `generation_time` is written as `generationDateAndTime` when given (left out by
/// default so that the archive is reproducible). An error names a variable the scene has no
/// single value for.
pub fn xml(defaults: &Overrides, generation_time: Option<&str>) -> Result<String> {
    let mut x = String::new();
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = write!(
        x,
        r#"<fmiModelDescription fmiVersion="2.0" modelName="{}" guid="{}" description="{DESCRIPTION}" generationTool="rkdms {}" variableNamingConvention="structured" numberOfEventIndicators="0""#,
        esc(variables::MODEL_NAME),
        variables::guid(),
        env!("CARGO_PKG_VERSION"),
    );
    if let Some(t) = generation_time {
        let _ = write!(x, r#" generationDateAndTime="{}""#, esc(t));
    }
    let _ = writeln!(x, ">");
    let _ = writeln!(
        x,
        r#"  <CoSimulation modelIdentifier="{}" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="true" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>"#,
        variables::MODEL_IDENTIFIER
    );
    let _ = writeln!(x, "  <UnitDefinitions>");
    for (name, kg, m, s) in UNITS {
        let mut base = String::new();
        for (k, e) in [("kg", kg), ("m", m), ("s", s)] {
            if *e != 0 {
                let _ = write!(base, r#" {k}="{e}""#);
            }
        }
        let _ = writeln!(
            x,
            r#"    <Unit name="{}"><BaseUnit{base}/></Unit>"#,
            esc(name)
        );
    }
    let _ = writeln!(x, "  </UnitDefinitions>");
    let _ = writeln!(x, "  <LogCategories>");
    for (name, d) in CATEGORIES {
        let _ = writeln!(
            x,
            r#"    <Category name="{name}" description="{}"/>"#,
            esc(d)
        );
    }
    let _ = writeln!(x, "  </LogCategories>");
    let _ = writeln!(
        x,
        r#"  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="0.01"/>"#
    );
    let _ = writeln!(x, "  <ModelVariables>");
    for (vr, v) in VARIABLES.iter().enumerate() {
        let causality = match v.causality {
            Causality::Parameter => "parameter",
            Causality::Input => "input",
            Causality::Output => "output",
        };
        let _ = write!(
            x,
            r#"    <ScalarVariable name="{}" valueReference="{vr}" description="{}" causality="{causality}" variability="{}""#,
            esc(v.name),
            esc(v.description),
            v.variability()
        );
        if let Some(i) = v.initial() {
            let _ = write!(x, r#" initial="{i}""#);
        }
        let _ = write!(x, ">");
        let tag = match v.ty {
            Type::Real => "Real",
            Type::Integer => "Integer",
            Type::String => "String",
        };
        let mut attrs = String::new();
        match v.start {
            Start::Scene => {
                let s = variables::scene_value(v, defaults).ok_or_else(|| {
                    Error::Input(format!(
                        "the packaged scene has no single value of {} (its start value): give every body the same value{}",
                        v.name,
                        if matches!(v.slot, variables::Slot::Input(_)) {
                            ", and the ground joint at A an explicit position"
                        } else {
                            ""
                        }
                    ))
                })?;
                let text = match v.ty {
                    Type::Integer => format!("{}", s as i64),
                    _ => real(s),
                };
                let _ = write!(attrs, r#" start="{text}""#);
            }
            Start::Real(s) => {
                let _ = write!(attrs, r#" start="{}""#, real(s));
            }
            Start::Integer(s) => {
                let _ = write!(attrs, r#" start="{s}""#);
            }
            Start::String(s) => {
                let _ = write!(attrs, r#" start="{}""#, esc(s));
            }
            Start::None => {}
        }
        if let Some(u) = v.unit {
            let _ = write!(attrs, r#" unit="{}""#, esc(u));
        }
        let _ = writeln!(x, "<{tag}{attrs}/></ScalarVariable>");
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    let outputs: Vec<usize> = VARIABLES
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Output)
        .map(|(i, _)| i + 1)
        .collect();
    let _ = writeln!(x, "    <Outputs>");
    for i in &outputs {
        let _ = writeln!(x, r#"      <Unknown index="{i}"/>"#);
    }
    let _ = writeln!(x, "    </Outputs>");
    // Initial unknowns: exactly the outputs (all initial = calculated); no calculated parameters.
    let _ = writeln!(x, "    <InitialUnknowns>");
    for i in &outputs {
        let _ = writeln!(x, r#"      <Unknown index="{i}"/>"#);
    }
    let _ = writeln!(x, "    </InitialUnknowns>");
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    Ok(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xml_lists_every_variable_once_with_its_reference() {
        let d = crate::fmi::test_model::PendulumParams::default().defaults();
        let x = xml(&d, None).unwrap();
        for (vr, v) in VARIABLES.iter().enumerate() {
            let tag = format!(r#"name="{}" valueReference="{vr}""#, v.name);
            assert_eq!(x.matches(&tag).count(), 1, "{tag}");
        }
        assert!(x.contains(&variables::guid()));
        let n_out = VARIABLES
            .iter()
            .filter(|v| v.causality == Causality::Output)
            .count();
        assert_eq!(x.matches("<Unknown index=").count(), 2 * n_out);
    }
}
