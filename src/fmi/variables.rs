//! The one table of FMU variables: value references, names, types, causality, variability,
//! start values and units. `modelDescription.xml`, the GUID and the getters/setters of
//! [`super::instance`] all read this table, so they cannot disagree.
//!
//! Value references are the table indices (unique across types). Units are SI.

/// Model identifier: the C identifier of the FMU and the file name of its binary
/// (`binaries/linux64/rkdms.so`, built as `librkdms.so`).
pub const MODEL_IDENTIFIER: &str = "rkdms";
/// Model name shown by masters.
pub const MODEL_NAME: &str = "rkdms double pendulum";
/// Bump when the meaning of a variable changes; it enters the GUID.
pub const INTERFACE_VERSION: u32 = 1;
/// Default scene: a path relative to the FMU's resources directory.
pub const DEFAULT_SCENE: &str = "double_pendulum.json";
/// The rigid plumbing model's scene (in the FMU's resources; used by the FMI tests).
pub const PLUMBING_SCENE: &str = "plumbing_pendulum.json";

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Type {
    Real,
    Integer,
    String,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    Input,
    Output,
}

/// What a variable stands for in the instance.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Slot {
    /// Index into the real-parameter array (order of [`REAL_PARAMS`]).
    RealParam(usize),
    MeshLevel,
    Scene,
    /// The fidelity mode (Integer, [`FIDELITY_MODES`]).
    Fidelity,
    /// Index into the fidelity reals (order of [`FIDELITY_REALS`]).
    FidelityReal(usize),
    /// 0..3: pivot A xyz, 3..6: force at D xyz.
    Input(usize),
    Out(Out),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Out {
    PosA(usize),
    PosB(usize),
    PosC(usize),
    PosD(usize),
    VelD(usize),
    ReactionA(usize),
    Kinetic,
    Strain,
    GravityPotential,
    Total,
    ConstraintViolation,
    NewtonIterations,
    Steps,
    /// What was built at initialization (fixed after ExitInitializationMode).
    ChosenModel,
    ChosenLevel,
    ChosenStep,
    EstimatedError,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Start {
    None,
    /// The scene's value ([`crate::fmi::model::scene_defaults`]): the packaged scene's in
    /// `modelDescription.xml`, the selected scene's in the getters. One source, so the declared
    /// start, what a getter returns and what runs cannot differ.
    Scene,
    Real(f64),
    Integer(i32),
    String(&'static str),
}

#[derive(Clone, Copy, Debug)]
pub struct Variable {
    pub name: &'static str,
    pub ty: Type,
    pub causality: Causality,
    pub slot: Slot,
    pub start: Start,
    pub unit: Option<&'static str>,
    pub description: &'static str,
}

impl Variable {
    /// FMI 2 variability: parameters fixed, real outputs/inputs continuous, integer outputs discrete.
    pub fn variability(&self) -> &'static str {
        match (self.causality, self.ty) {
            (Causality::Parameter, _) => "fixed",
            (_, Type::Real) => "continuous",
            _ => "discrete",
        }
    }
    /// FMI 2 `initial`: exact for parameters, none for inputs (not allowed), calculated for outputs.
    pub fn initial(&self) -> Option<&'static str> {
        match self.causality {
            Causality::Parameter => Some("exact"),
            Causality::Input => None,
            Causality::Output => Some("calculated"),
        }
    }
}

/// The real parameters in the order of [`Slot::RealParam`]: (name, key in `Overrides`).
pub const REAL_PARAMS: [&str; 9] = [
    "young",
    "poisson",
    "density",
    "radius",
    "thickness",
    "gravity",
    "rho_inf",
    "max_step",
    "tolerance",
];

const fn p(name: &'static str, i: usize, unit: Option<&'static str>, d: &'static str) -> Variable {
    Variable {
        name,
        ty: Type::Real,
        causality: Causality::Parameter,
        slot: Slot::RealParam(i),
        start: Start::Scene,
        unit,
        description: d,
    }
}
const fn inp(name: &'static str, i: usize, unit: &'static str, d: &'static str) -> Variable {
    Variable {
        name,
        ty: Type::Real,
        causality: Causality::Input,
        slot: Slot::Input(i),
        // The pivot starts where the scene puts it; the force at D starts at zero.
        start: if i < 3 {
            Start::Scene
        } else {
            Start::Real(0.0)
        },
        unit: Some(unit),
        description: d,
    }
}
const fn out(name: &'static str, o: Out, unit: &'static str, d: &'static str) -> Variable {
    Variable {
        name,
        ty: Type::Real,
        causality: Causality::Output,
        slot: Slot::Out(o),
        start: Start::None,
        unit: Some(unit),
        description: d,
    }
}
const fn iout(name: &'static str, o: Out, d: &'static str) -> Variable {
    Variable {
        name,
        ty: Type::Integer,
        causality: Causality::Output,
        slot: Slot::Out(o),
        start: Start::None,
        unit: None,
        description: d,
    }
}

/// All variables; the value reference of `VARIABLES[i]` is `i`.
pub const VARIABLES: &[Variable] = &[
    p("young", 0, Some("Pa"), "Young's modulus E"),
    p("poisson", 1, None, "Poisson's ratio nu, in (-1, 0.5)"),
    p("density", 2, Some("kg/m3"), "mass density rho"),
    p("radius", 3, Some("m"), "radius R of each octant shell"),
    p("thickness", 4, Some("m"), "shell thickness h"),
    p(
        "gravity",
        5,
        Some("m/s2"),
        "gravitational acceleration g (along -z)",
    ),
    p(
        "rho_inf",
        6,
        None,
        "generalized-alpha spectral radius at infinity, in [0, 1] (used only when the scene's integrator.scheme is generalized_alpha; the packaged default scene uses energy_conserving)",
    ),
    p("max_step", 7, Some("s"), "maximum internal time step"),
    p(
        "tolerance",
        8,
        None,
        "relative Newton tolerance of the time steps (the scene's integrator.newton.rtol)",
    ),
    Variable {
        name: "mesh_level",
        ty: Type::Integer,
        causality: Causality::Parameter,
        slot: Slot::MeshLevel,
        start: Start::Scene,
        unit: None,
        description: "mesh level n (n x n x 6 triangles per shell), 1..=16",
    },
    Variable {
        name: "scene",
        ty: Type::String,
        causality: Causality::Parameter,
        slot: Slot::Scene,
        start: Start::String(DEFAULT_SCENE),
        unit: None,
        description: "scene file (JSON): absolute path, file: URI, or path relative to the FMU resources",
    },
    inp(
        "pivot.x",
        0,
        "m",
        "prescribed position of the ground pivot A, x (continuous: a new value is reached by a ramp over the step)",
    ),
    inp(
        "pivot.y",
        1,
        "m",
        "prescribed position of the ground pivot A, y (continuous: a new value is reached by a ramp over the step)",
    ),
    inp(
        "pivot.z",
        2,
        "m",
        "prescribed position of the ground pivot A, z (continuous: a new value is reached by a ramp over the step)",
    ),
    inp(
        "force_D.x",
        3,
        "N",
        "external force at D, x (held over the step)",
    ),
    inp(
        "force_D.y",
        4,
        "N",
        "external force at D, y (held over the step)",
    ),
    inp(
        "force_D.z",
        5,
        "N",
        "external force at D, z (held over the step)",
    ),
    out("A.x", Out::PosA(0), "m", "position of A, x"),
    out("A.y", Out::PosA(1), "m", "position of A, y"),
    out("A.z", Out::PosA(2), "m", "position of A, z"),
    out("B.x", Out::PosB(0), "m", "position of B, x"),
    out("B.y", Out::PosB(1), "m", "position of B, y"),
    out("B.z", Out::PosB(2), "m", "position of B, z"),
    out("C.x", Out::PosC(0), "m", "position of C, x"),
    out("C.y", Out::PosC(1), "m", "position of C, y"),
    out("C.z", Out::PosC(2), "m", "position of C, z"),
    out("D.x", Out::PosD(0), "m", "position of D, x"),
    out("D.y", Out::PosD(1), "m", "position of D, y"),
    out("D.z", Out::PosD(2), "m", "position of D, z"),
    out("v_D.x", Out::VelD(0), "m/s", "velocity of D, x"),
    out("v_D.y", Out::VelD(1), "m/s", "velocity of D, y"),
    out("v_D.z", Out::VelD(2), "m/s", "velocity of D, z"),
    out(
        "reaction_A.x",
        Out::ReactionA(0),
        "N",
        "force of the pivot on the pendulum at A, x",
    ),
    out(
        "reaction_A.y",
        Out::ReactionA(1),
        "N",
        "force of the pivot on the pendulum at A, y",
    ),
    out(
        "reaction_A.z",
        Out::ReactionA(2),
        "N",
        "force of the pivot on the pendulum at A, z",
    ),
    out("T_kinetic", Out::Kinetic, "J", "kinetic energy"),
    out(
        "V_gravity",
        Out::GravityPotential,
        "J",
        "gravitational potential energy",
    ),
    out("U_strain", Out::Strain, "J", "deformation (strain) energy"),
    out(
        "E_total",
        Out::Total,
        "J",
        "total energy T_kinetic + U_strain + V_gravity",
    ),
    out(
        "constraint_violation",
        Out::ConstraintViolation,
        "m",
        "max joint constraint residual",
    ),
    iout(
        "newton_iterations",
        Out::NewtonIterations,
        "Newton iterations of the last doStep",
    ),
    iout(
        "steps",
        Out::Steps,
        "internal time steps of the last doStep",
    ),
    Variable {
        name: "fidelity",
        ty: Type::Integer,
        causality: Causality::Parameter,
        slot: Slot::Fidelity,
        start: Start::Integer(0),
        unit: None,
        description: "model chosen at initialization: 0 = flexible (the scene's shells at mesh_level and max_step), 1 = rigid (rigid bodies with the mass properties of the discrete shells at mesh_level, RK4 at 1e-4 s; pivot held, no force at D, U_strain = 0), 2 = auto (the cheapest of rigid and flexible levels and steps whose estimated error of D stays within position_tolerance over horizon; estimating runs at ExitInitializationMode and takes seconds)",
    },
    Variable {
        name: "position_tolerance",
        ty: Type::Real,
        causality: Causality::Parameter,
        slot: Slot::FidelityReal(0),
        start: Start::Real(1e-2),
        unit: Some("m"),
        description: "fidelity = auto: tolerance on max_t |x_D - x_D,true| over horizon, > 0 (the other settings from the scene's fidelity.auto block, if any)",
    },
    Variable {
        name: "horizon",
        ty: Type::Real,
        causality: Causality::Parameter,
        slot: Slot::FidelityReal(1),
        start: Start::Real(1.0),
        unit: Some("s"),
        description: "fidelity = auto: time span from the start over which position_tolerance holds, > 0",
    },
    iout(
        "chosen_model",
        Out::ChosenModel,
        "model built at initialization: 0 = flexible, 1 = rigid",
    ),
    iout(
        "chosen_mesh_level",
        Out::ChosenLevel,
        "mesh level n of the built flexible model (0 for rigid, and where the bodies differ)",
    ),
    out(
        "chosen_step",
        Out::ChosenStep,
        "s",
        "maximum internal time step of the built model",
    ),
    out(
        "estimated_error",
        Out::EstimatedError,
        "m",
        "fidelity = auto: estimated max_t |x_D - x_D,true| of the chosen model over horizon; -1 when not estimated (flexible, rigid)",
    ),
];

/// An FMI 3.0 array variable (`<Float64>` with `<Dimension start="3"/>`): a 3-vector whose
/// elements are the scalar variables `elements` of [`VARIABLES`] (same values, bit for bit).
/// Only the FMI 3.0 FMU has them; the 2.0 FMU has the scalars alone.
#[derive(Clone, Copy, Debug)]
pub struct ArrayVariable {
    pub name: &'static str,
    pub vr: u32,
    /// Names of the scalar elements, in order.
    pub elements: [&'static str; 3],
    pub unit: &'static str,
    pub description: &'static str,
}

impl ArrayVariable {
    /// The value references of the elements (the scalars' own).
    pub fn element_vrs(&self) -> [u32; 3] {
        self.elements.map(|n| {
            VARIABLES
                .iter()
                .position(|v| v.name == n)
                .expect("array element in VARIABLES (checked by the table test)") as u32
        })
    }
}

/// Value reference of the FMI 3.0 independent variable `time` (s), read-only; the 2.0 FMU
/// has none (FMI 2 does not declare it).
pub const TIME_VR: u32 = 99;

/// First value reference of the FMI 3.0 arrays (after every scalar; room for the table to grow).
pub const ARRAY_VR_BASE: u32 = 100;

/// The FMI 3.0 array variables: positions of A to D as 3-vectors.
pub const ARRAYS: &[ArrayVariable] = &[
    ArrayVariable {
        name: "pos_A",
        vr: ARRAY_VR_BASE,
        elements: ["A.x", "A.y", "A.z"],
        unit: "m",
        description: "position of A (pivot) as a 3-vector: A.x, A.y, A.z",
    },
    ArrayVariable {
        name: "pos_B",
        vr: ARRAY_VR_BASE + 1,
        elements: ["B.x", "B.y", "B.z"],
        unit: "m",
        description: "position of B as a 3-vector: B.x, B.y, B.z",
    },
    ArrayVariable {
        name: "pos_C",
        vr: ARRAY_VR_BASE + 2,
        elements: ["C.x", "C.y", "C.z"],
        unit: "m",
        description: "position of C (joint) as a 3-vector: C.x, C.y, C.z",
    },
    ArrayVariable {
        name: "pos_D",
        vr: ARRAY_VR_BASE + 3,
        elements: ["D.x", "D.y", "D.z"],
        unit: "m",
        description: "position of D (tip) as a 3-vector: D.x, D.y, D.z",
    },
];

/// Looks up an FMI 3.0 array variable by value reference.
pub fn lookup_array(vr: u32) -> Option<&'static ArrayVariable> {
    ARRAYS.iter().find(|a| a.vr == vr)
}

/// Hidden value reference (Integer) of the forced-panic test hook: honoured only when the
/// environment variable [`TEST_PANIC_ENV`] is `1` at instantiation; not in the model description.
/// Value 1: the next `fmi2DoStep` panics; value 2: this `fmi2SetInteger` panics.
pub const TEST_PANIC_VR: u32 = 1_000_000;
pub const TEST_PANIC_ENV: &str = "RKDMS_FMU_TEST_PANIC";

/// Looks up a value reference of the given type.
pub fn lookup(vr: u32, ty: Type) -> Option<&'static Variable> {
    VARIABLES.get(vr as usize).filter(|v| v.ty == ty)
}

/// Units used by the table (for `<UnitDefinitions>`): name and SI base exponents
/// (kg, m, s).
pub const UNITS: &[(&str, i32, i32, i32)] = &[
    ("Pa", 1, -1, -2),
    ("kg/m3", 1, -3, 0),
    ("m", 0, 1, 0),
    ("m/s2", 0, 1, -2),
    ("s", 0, 0, 1),
    ("N", 1, 1, -2),
    ("m/s", 0, 1, -1),
    ("J", 1, 2, -2),
];

fn fnv1a(seed: u64, bytes: &[u8]) -> u64 {
    let mut h = seed;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

/// Two FNV-1a hashes of `text` formatted as `{8-4-4-4-12}`.
fn id_of(text: &str) -> String {
    let a = fnv1a(0xcbf29ce484222325, text.as_bytes());
    let b = fnv1a(0x84222325cbf29ce4, text.as_bytes());
    let h = format!("{a:016x}{b:016x}");
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &h[0..8],
        &h[8..12],
        &h[12..16],
        &h[16..20],
        &h[20..32]
    )
}

/// The GUID: a hash of the identifier, interface version and every variable's declaration,
/// formatted as `{8-4-4-4-12}`. Any change in the table changes it.
pub fn guid() -> String {
    let mut text = format!("{MODEL_IDENTIFIER}/{INTERFACE_VERSION}");
    for (i, v) in VARIABLES.iter().enumerate() {
        text.push_str(&format!(
            "|{i}:{}:{:?}:{:?}:{:?}:{:?}",
            v.name, v.ty, v.causality, v.slot, v.start
        ));
    }
    id_of(&text)
}

/// The FMI 3.0 `instantiationToken`: like [`guid`], over the scalar table and the arrays, so
/// it differs from the 2.0 GUID and changes with either table.
pub fn instantiation_token() -> String {
    let mut text = format!("fmi3:{}", guid());
    for a in ARRAYS {
        text.push_str(&format!("|{}:{}:{:?}", a.vr, a.name, a.elements));
    }
    id_of(&text)
}

/// Range check of a parameter value before it is stored; the message names the variable.
/// (The model validates again when it is built.)
pub fn check_real(var: &Variable, v: f64) -> Result<(), String> {
    let name = var.name;
    if !v.is_finite() {
        return Err(format!("variable {name}: value {v} is not finite"));
    }
    let ok = match var.slot {
        Slot::RealParam(i) => match REAL_PARAMS[i] {
            "poisson" => v > -1.0 && v < 0.5,
            "gravity" => v >= 0.0,
            "rho_inf" => (0.0..=1.0).contains(&v),
            "tolerance" => v > 0.0 && v < 1.0,
            _ => v > 0.0,
        },
        Slot::FidelityReal(_) => v > 0.0,
        _ => true,
    };
    if ok {
        Ok(())
    } else {
        let range = match var.slot {
            Slot::RealParam(i) => match REAL_PARAMS[i] {
                "poisson" => "(-1, 0.5)",
                "gravity" => "[0, inf)",
                "rho_inf" => "[0, 1]",
                "tolerance" => "(0, 1)",
                _ => "(0, inf)",
            },
            Slot::FidelityReal(_) => "(0, inf)",
            _ => "",
        };
        Err(format!(
            "variable {name}: value {v} is out of range {range}"
        ))
    }
}

/// The value a scene gives a [`Start::Scene`] variable (Integer values as f64); None where the
/// scene has no single value.
pub fn scene_value(var: &Variable, d: &crate::scene::dynamic::Overrides) -> Option<f64> {
    match var.slot {
        Slot::RealParam(i) => match REAL_PARAMS[i] {
            "young" => d.young,
            "poisson" => d.poisson,
            "density" => d.density,
            "radius" => d.radius,
            "thickness" => d.thickness,
            "gravity" => d.gravity,
            "rho_inf" => d.rho_inf,
            "max_step" => d.max_step,
            "tolerance" => d.tolerance,
            _ => unreachable!("REAL_PARAMS lists every real parameter"),
        },
        Slot::MeshLevel => d.mesh_level.map(|n| n as f64),
        Slot::Input(i) if i < 3 => d.pivot.map(|p| p[i]),
        _ => None,
    }
}

/// The fidelity modes of the `fidelity` parameter, by value: 0 flexible (the default: the
/// scene's shells as given), 1 rigid, 2 auto. An Integer rather than an Enumeration or a String
/// so that one table validates in FMI 2.0 and 3.0 alike.
pub const FIDELITY_MODES: [&str; 3] = ["flexible", "rigid", "auto"];

/// The real fidelity parameters in the order of [`Slot::FidelityReal`] (both must be > 0).
pub const FIDELITY_REALS: [&str; 2] = ["position_tolerance", "horizon"];

/// Range check of a `fidelity` value; the message names the variable, the value and the modes.
pub fn check_fidelity(x: i32) -> Result<(), String> {
    if (0..FIDELITY_MODES.len() as i32).contains(&x) {
        Ok(())
    } else {
        Err(format!(
            "variable fidelity: value {x} is not a fidelity mode (0 = flexible, 1 = rigid, 2 = auto)"
        ))
    }
}

/// Mesh levels accepted by `mesh_level`.
pub const MESH_LEVELS: std::ops::RangeInclusive<i32> = 1..=16;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_consistent() {
        let mut names = std::collections::HashSet::new();
        for v in VARIABLES {
            assert!(names.insert(v.name), "duplicate name {}", v.name);
            match v.causality {
                Causality::Output => assert_eq!(v.start, Start::None, "{}", v.name),
                _ => assert_ne!(v.start, Start::None, "{}", v.name),
            }
            if let Some(u) = v.unit {
                assert!(UNITS.iter().any(|x| x.0 == u), "unit {u} undefined");
            }
            if let Slot::RealParam(i) = v.slot {
                assert_eq!(REAL_PARAMS[i], v.name);
            }
        }
        assert!(lookup(TEST_PANIC_VR, Type::Integer).is_none());
        assert!(VARIABLES.len() < TIME_VR as usize && TIME_VR < ARRAY_VR_BASE);
        let mut avrs = std::collections::HashSet::new();
        for a in ARRAYS {
            assert!(avrs.insert(a.vr), "duplicate array vr {}", a.vr);
            assert!(names.insert(a.name), "array name {} clashes", a.name);
            assert_ne!(a.vr, TEST_PANIC_VR);
            for n in a.elements {
                let v = VARIABLES.iter().find(|v| v.name == n).expect(n);
                assert_eq!(v.causality, Causality::Output, "{n}");
                assert_eq!(v.ty, Type::Real, "{n}");
                assert_eq!(v.unit, Some(a.unit), "{n}");
            }
            assert_eq!(lookup_array(a.vr).unwrap().name, a.name);
        }
        let t = instantiation_token();
        assert_eq!(t.len(), 38);
        assert_ne!(t, guid());
        let g = guid();
        assert_eq!(g.len(), 38);
        assert_eq!(g, guid());
    }
}
