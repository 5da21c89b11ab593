//! `modelDescription.xml`, generated from [`super::variables::VARIABLES`].

use super::logging::CATEGORIES;
use super::model::Overrides;
use super::variables::{self, ARRAYS, Causality, Start, Type, UNITS, VARIABLES, Variable};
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
    units_xml(&mut x);
    categories_xml(&mut x);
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
        if let Some(text) = start_text(v, defaults)? {
            let _ = write!(attrs, r#" start="{text}""#);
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

fn units_xml(x: &mut String) {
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
}

fn categories_xml(x: &mut String) {
    let _ = writeln!(x, "  <LogCategories>");
    for (name, d) in CATEGORIES {
        let _ = writeln!(
            x,
            r#"    <Category name="{name}" description="{}"/>"#,
            esc(d)
        );
    }
    let _ = writeln!(x, "  </LogCategories>");
}

/// The start value of a variable as XML text (None for outputs).
fn start_text(v: &Variable, defaults: &Overrides) -> Result<Option<String>> {
    Ok(match v.start {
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
            Some(match v.ty {
                Type::Integer => format!("{}", s as i64),
                _ => real(s),
            })
        }
        Start::Real(s) => Some(real(s)),
        Start::Integer(s) => Some(format!("{s}")),
        Start::String(s) => Some(esc(s)),
        Start::None => None,
    })
}

/// The FMI 3.0 `modelDescription.xml` from the same table: the scalars under their 2.0 names
/// and value references (`<Float64>`, `<Int32>`, `<String>`), the independent variable
/// `time`, and the arrays of [`variables::ARRAYS`] (`<Dimension start="3"/>`) beside them.
pub fn xml3(defaults: &Overrides, generation_time: Option<&str>) -> Result<String> {
    let mut x = String::new();
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = write!(
        x,
        r#"<fmiModelDescription fmiVersion="3.0" modelName="{}" instantiationToken="{}" description="{DESCRIPTION}" generationTool="rkdms {}" variableNamingConvention="structured""#,
        esc(variables::MODEL_NAME),
        variables::instantiation_token(),
        env!("CARGO_PKG_VERSION"),
    );
    if let Some(t) = generation_time {
        let _ = write!(x, r#" generationDateAndTime="{}""#, esc(t));
    }
    let _ = writeln!(x, ">");
    let _ = writeln!(
        x,
        r#"  <CoSimulation modelIdentifier="{}" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"/>"#,
        variables::MODEL_IDENTIFIER
    );
    units_xml(&mut x);
    categories_xml(&mut x);
    let _ = writeln!(
        x,
        r#"  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="0.01"/>"#
    );
    let _ = writeln!(x, "  <ModelVariables>");
    let _ = writeln!(
        x,
        r#"    <Float64 name="time" valueReference="{}" description="simulation time" causality="independent" variability="continuous" unit="s"/>"#,
        variables::TIME_VR
    );
    let mut outputs = Vec::new();
    for (vr, v) in VARIABLES.iter().enumerate() {
        let causality = match v.causality {
            Causality::Parameter => "parameter",
            Causality::Input => "input",
            Causality::Output => {
                outputs.push(vr as u32);
                "output"
            }
        };
        let tag = match v.ty {
            Type::Real => "Float64",
            Type::Integer => "Int32",
            Type::String => "String",
        };
        let _ = write!(
            x,
            r#"    <{tag} name="{}" valueReference="{vr}" description="{}" causality="{causality}" variability="{}""#,
            esc(v.name),
            esc(v.description),
            v.variability()
        );
        if let Some(i) = v.initial() {
            let _ = write!(x, r#" initial="{i}""#);
        }
        if let Some(u) = v.unit {
            let _ = write!(x, r#" unit="{}""#, esc(u));
        }
        match (start_text(v, defaults)?, v.ty) {
            (Some(s), Type::String) => {
                let _ = writeln!(x, r#"><Start value="{s}"/></{tag}>"#);
            }
            (Some(s), _) => {
                let _ = writeln!(x, r#" start="{s}"/>"#);
            }
            (None, _) => {
                let _ = writeln!(x, "/>");
            }
        }
    }
    for a in ARRAYS {
        outputs.push(a.vr);
        let _ = writeln!(
            x,
            r#"    <Float64 name="{}" valueReference="{}" description="{}" causality="output" variability="continuous" initial="calculated" unit="{}"><Dimension start="3"/></Float64>"#,
            esc(a.name),
            a.vr,
            esc(a.description),
            esc(a.unit)
        );
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    for vr in &outputs {
        let _ = writeln!(x, r#"    <Output valueReference="{vr}"/>"#);
    }
    // Initial unknowns: exactly the outputs (all initial = calculated); no calculated parameters.
    for vr in &outputs {
        let _ = writeln!(x, r#"    <InitialUnknown valueReference="{vr}"/>"#);
    }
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

    #[test]
    fn xml3_has_the_scalars_under_their_2_0_references_and_the_arrays() {
        let d = crate::fmi::test_model::PendulumParams::default().defaults();
        let x = xml3(&d, None).unwrap();
        assert!(x.contains(r#"fmiVersion="3.0""#));
        assert!(x.contains(&variables::instantiation_token()));
        for (vr, v) in VARIABLES.iter().enumerate() {
            let tag = format!(r#"name="{}" valueReference="{vr}""#, v.name);
            assert_eq!(x.matches(&tag).count(), 1, "{tag}");
        }
        for a in ARRAYS {
            let tag = format!(r#"name="{}" valueReference="{}""#, a.name, a.vr);
            assert_eq!(x.matches(&tag).count(), 1, "{tag}");
        }
        assert_eq!(x.matches(r#"<Dimension start="3"/>"#).count(), ARRAYS.len());
        let n_out = VARIABLES
            .iter()
            .filter(|v| v.causality == Causality::Output)
            .count()
            + ARRAYS.len();
        assert_eq!(x.matches("<Output valueReference=").count(), n_out);
        assert_eq!(x.matches("<InitialUnknown valueReference=").count(), n_out);
        assert_eq!(x.matches(r#"causality="independent""#).count(), 1);
    }
}
