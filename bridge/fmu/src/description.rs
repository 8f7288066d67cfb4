//! The plant as an FMI 2.0 (and 3.0) co-simulation FMU: its variables and
//! `modelDescription.xml`.
//!
//! One table, [`variables`], gives every variable its value reference, causality,
//! variability, type, start value, unit and description; the FMU's shared library
//! (`bridge/fmu`) and `gtm fmu`, which writes the XML and packs the archive, both read it, so
//! the two cannot disagree. The GUID is a hash of the XML without it.
//!
//! - Parameters (fixed, set before initialization ends): `trim_mach`, `trim_altitude_m` (the
//!   trim point), `n` (shape functions per displacement), `reduced_modes` (0: the full model),
//!   `coupling_rate_hz` and `elastic_substeps` (the multi-rate integrator), `data_file` (a
//!   data set; empty: the notional GTM in the FMU's resources), `strip_theory` (the strip
//!   aerodynamics, docs/model.md §17: `quasi_steady`, `unsteady` or `unsteady_four_state`).
//! - Calculated parameters: the trim controls, pitch attitude and airspeed.
//! - Inputs: the four controls as increments on their trim values, held over each
//!   communication step (zero: the trim).
//! - Outputs: the columns of the plant's log (`sim::log_columns`) but time: position,
//!   attitude, velocities, rates, air data, load factor, the applied controls, tip deflections
//!   and root bending moments of the notional GTM's six beams, and the first eight elastic
//!   modal amplitudes; then the other outputs of docs/model.md §7 ([`EXTRA_OUTPUTS`]): the centre
//!   of mass's position and velocity (NED) and the kinetic and strain energies. A data set
//!   with other beams, or a model with fewer modes, leaves the outputs it lacks at zero.

use std::fmt::Write as _;

use plant::dynamics::Controls;
use plant::sim::signals::{log_signals, Signal, CONTROL_UNITS};

/// The FMU's model identifier: the shared library's base name.
pub const MODEL_IDENTIFIER: &str = "gtm_fmu";

/// The beams of the notional GTM, in the model's sensor order (a test checks it).
pub const GTM_BEAMS: [&str; 6] =
    ["fuselage", "right_wing", "left_wing", "right_stabilizer", "left_stabilizer", "vertical_stabilizer"];

/// Elastic modal amplitudes among the outputs.
pub const OUTPUT_MODES: usize = 8;

/// The outputs beyond the log's columns (`dynamics::outputs`), after them.
pub const EXTRA_OUTPUTS: [(&str, &str, &str); 8] = [
    ("cg_north_m", "m", "North position of the centre of mass (deformed aircraft)"),
    ("cg_east_m", "m", "East position of the centre of mass"),
    ("cg_down_m", "m", "Down position of the centre of mass"),
    ("cg_velocity_north_m_s", "m/s", "North velocity of the centre of mass"),
    ("cg_velocity_east_m_s", "m/s", "East velocity of the centre of mass"),
    ("cg_velocity_down_m_s", "m/s", "Down velocity of the centre of mass"),
    ("kinetic_energy_J", "J", "Kinetic energy, rigid and elastic (V^T M V / 2)"),
    ("strain_energy_J", "J", "Strain energy of the elastic deformation (q_e^T K q_e / 2)"),
];

/// FMI base type of a variable.
#[derive(Clone, Debug, PartialEq)]
pub enum Start {
    /// fmi2Real.
    Real(f64),
    /// fmi2Integer.
    Integer(i32),
    /// fmi2String.
    String(&'static str),
    /// A Real without a start value (calculated).
    RealCalculated,
}

/// Who sets a variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Causality {
    /// A fixed parameter, set before initialization ends.
    Parameter,
    /// Computed at initialization from the parameters.
    CalculatedParameter,
    /// Set by the importer before each step.
    Input,
    /// Computed by the FMU.
    Output,
}

impl Causality {
    fn xml(self) -> &'static str {
        match self {
            Self::Parameter => r#"causality="parameter" variability="fixed" initial="exact""#,
            Self::CalculatedParameter => {
                r#"causality="calculatedParameter" variability="fixed" initial="calculated""#
            }
            Self::Input => r#"causality="input" variability="continuous""#,
            Self::Output => r#"causality="output" variability="continuous" initial="calculated""#,
        }
    }
}

/// One scalar variable.
#[derive(Clone, Debug, PartialEq)]
pub struct Variable {
    /// Name.
    pub name: String,
    /// Value reference (unique per type).
    pub value_reference: u32,
    /// Causality.
    pub causality: Causality,
    /// Type and start value.
    pub start: Start,
    /// Unit (empty: dimensionless).
    pub unit: &'static str,
    /// Description.
    pub description: String,
}

/// Value references of the parameters.
pub mod vr {
    /// `trim_mach` (Real).
    pub const MACH: u32 = 0;
    /// `trim_altitude_m` (Real).
    pub const ALTITUDE: u32 = 1;
    /// `coupling_rate_hz` (Real).
    pub const COUPLING_RATE: u32 = 2;
    /// `n` (Integer).
    pub const N: u32 = 3;
    /// `reduced_modes` (Integer).
    pub const REDUCED_MODES: u32 = 4;
    /// `elastic_substeps` (Integer).
    pub const ELASTIC_SUBSTEPS: u32 = 5;
    /// `data_file` (String).
    pub const DATA_FILE: u32 = 6;
    /// `strip_theory` (String).
    pub const STRIP_THEORY: u32 = 7;
    /// The trim values (Real, calculated parameters), from here: thrust, aileron, elevator,
    /// rudder, pitch attitude, airspeed.
    pub const TRIM: u32 = 10;
    /// The four control inputs (Real), from here.
    pub const INPUTS: u32 = 20;
    /// The outputs (Real), from here, in [`super::output_names`] order.
    pub const OUTPUTS: u32 = 100;
    /// FMI 3.0's independent variable, simulation time (Float64).
    pub const TIME: u32 = 999;
}

/// The FMI version of a model description.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FmiVersion {
    /// FMI 2.0 co-simulation.
    V2,
    /// FMI 3.0 co-simulation.
    V3,
}

impl FmiVersion {
    /// The platform directory of x86_64 Linux binaries.
    pub fn linux_platform(self) -> &'static str {
        match self {
            Self::V2 => "linux64",
            Self::V3 => "x86_64-linux",
        }
    }
}

/// The outputs: the log's signals after time for the notional GTM
/// (`plant::sim::signals::log_signals`), then [`EXTRA_OUTPUTS`].
pub fn outputs() -> Vec<Signal> {
    let mut signals = log_signals(GTM_BEAMS.iter().copied(), OUTPUT_MODES);
    signals.remove(0);
    signals.extend(EXTRA_OUTPUTS.iter().map(|(name, unit, description)| Signal {
        name: name.to_string(),
        unit,
        description: description.to_string(),
    }));
    signals
}

/// The outputs' names ([`outputs`]).
pub fn output_names() -> Vec<String> {
    outputs().into_iter().map(|s| s.name).collect()
}

/// The number of outputs that are log columns (the first ones).
pub fn log_outputs() -> usize {
    outputs().len() - EXTRA_OUTPUTS.len()
}

/// Every variable, in the order of `modelDescription.xml`.
pub fn variables() -> Vec<Variable> {
    let var = |name: &str, value_reference, causality, start, unit, description: &str| Variable {
        name: name.to_string(),
        value_reference,
        causality,
        start,
        unit,
        description: description.to_string(),
    };
    use Causality::*;
    let mut v = vec![
        var("trim_mach", vr::MACH, Parameter, Start::Real(0.8), "", "Trim Mach number"),
        var("trim_altitude_m", vr::ALTITUDE, Parameter, Start::Real(9144.0), "m", "Trim altitude (ISA)"),
        var(
            "coupling_rate_hz",
            vr::COUPLING_RATE,
            Parameter,
            Start::Real(1000.0),
            "Hz",
            "Macro-step rate of the multi-rate integrator; communication steps are multiples of its period",
        ),
        var("n", vr::N, Parameter, Start::Integer(5), "", "Shape functions per displacement (1 to 12)"),
        var(
            "reduced_modes",
            vr::REDUCED_MODES,
            Parameter,
            Start::Integer(0),
            "",
            "Elastic vacuum modes of the reduced model (0: the full model)",
        ),
        var(
            "elastic_substeps",
            vr::ELASTIC_SUBSTEPS,
            Parameter,
            Start::Integer(plant::integrate::DEFAULT_ELASTIC_SUBSTEPS as i32),
            "",
            "Elastic sub-steps per macro step (the elastic modes are propagated exactly; each sub-step re-evaluates the drift of their aerodynamic feedback)",
        ),
        var(
            "data_file",
            vr::DATA_FILE,
            Parameter,
            Start::String(""),
            "",
            "Aircraft data set (JSON); empty: the notional GTM in the FMU's resources",
        ),
        var(
            "strip_theory",
            vr::STRIP_THEORY,
            Parameter,
            Start::String("quasi_steady"),
            "",
            "Strip aerodynamics: quasi_steady (the paper's), unsteady (Jones' two lag states per strip and the apparent mass) or unsteady_four_state (four lag states per strip fitted to Theodorsen's function)",
        ),
    ];
    let trims = [
        ("trim_thrust_N", "N", "Trim thrust"),
        ("trim_aileron_rad", "rad", "Trim aileron"),
        ("trim_elevator_rad", "rad", "Trim elevator"),
        ("trim_rudder_rad", "rad", "Trim rudder"),
        ("trim_theta_rad", "rad", "Trim pitch attitude"),
        ("trim_airspeed_m_s", "m/s", "Trim airspeed"),
    ];
    for (k, (name, unit, d)) in trims.iter().enumerate() {
        v.push(var(name, vr::TRIM + k as u32, CalculatedParameter, Start::RealCalculated, unit, d));
    }
    for (k, (control, unit)) in Controls::NAMES.iter().zip(CONTROL_UNITS).enumerate() {
        let d = format!("Control increment on the trim value, held over each communication step ({control})");
        v.push(var(&format!("delta_{control}"), vr::INPUTS + k as u32, Input, Start::Real(0.0), unit, &d));
    }
    for (k, o) in outputs().iter().enumerate() {
        v.push(var(&o.name, vr::OUTPUTS + k as u32, Output, Start::RealCalculated, o.unit, &o.description));
    }
    v
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// The units used, as FMI unit definitions (SI base-unit exponents).
const UNITS: [(&str, &str); 9] = [
    ("m", r#"m="1""#),
    ("rad", r#"rad="1""#),
    ("m/s", r#"m="1" s="-1""#),
    ("rad/s", r#"rad="1" s="-1""#),
    ("N", r#"kg="1" m="1" s="-2""#),
    ("N.m", r#"kg="1" m="2" s="-2""#),
    ("Hz", r#"s="-1""#),
    ("J", r#"kg="1" m="2" s="-2""#),
    ("s", r#"s="1""#),
];

const DESCRIPTION: &str = "NASA Generic Transport Model as a flexible aircraft (Tuzcu and Nguyen, AIAA 2010-2622): six elastic beams, quasi-steady strip aerodynamics, multi-rate integration";

/// The unit definitions, indented for either version.
fn unit_definitions(x: &mut String) {
    let _ = writeln!(x, "  <UnitDefinitions>");
    for (name, base) in UNITS {
        let _ = writeln!(x, r#"    <Unit name="{name}"><BaseUnit {base}/></Unit>"#);
    }
    let _ = writeln!(x, "  </UnitDefinitions>");
    let _ = writeln!(x, r#"  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.001"/>"#);
}

/// FMI 3.0's `modelDescription.xml` with `token` as its instantiation token.
fn description_v3(token: &str, version: &str) -> String {
    let vars = variables();
    let mut x = String::new();
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        r#"<fmiModelDescription fmiVersion="3.0" modelName="gtm_flexible" instantiationToken="{token}" description="{DESCRIPTION}" generationTool="gtm {version}" variableNamingConvention="flat">"#
    );
    let _ = writeln!(
        x,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="false" canSerializeFMUState="false" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesIntermediateUpdate="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" maxOutputDerivativeOrder="0"/>"#
    );
    unit_definitions(&mut x);
    let _ = writeln!(x, "  <ModelVariables>");
    let _ = writeln!(
        x,
        r#"    <Float64 name="time" valueReference="{}" causality="independent" variability="continuous" unit="s" description="Simulation time"/>"#,
        vr::TIME
    );
    for v in &vars {
        let unit = if v.unit.is_empty() { String::new() } else { format!(r#" unit="{}""#, escape(v.unit)) };
        let head = format!(
            r#"name="{}" valueReference="{}" {} description="{}""#,
            escape(&v.name),
            v.value_reference,
            v.causality.xml(),
            escape(&v.description)
        );
        let element = match &v.start {
            Start::Real(s) => format!(r#"<Float64 {head} start="{s:?}"{unit}/>"#),
            Start::RealCalculated => format!(r#"<Float64 {head}{unit}/>"#),
            Start::Integer(s) => format!(r#"<Int32 {head} start="{s}"/>"#),
            Start::String(s) => format!(r#"<String {head}><Start value="{}"/></String>"#, escape(s)),
        };
        let _ = writeln!(x, "    {element}");
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    let refs = |c: Causality| vars.iter().filter(move |v| v.causality == c).map(|v| v.value_reference);
    for r in refs(Causality::Output) {
        let _ = writeln!(x, r#"    <Output valueReference="{r}"/>"#);
    }
    for r in refs(Causality::CalculatedParameter).chain(refs(Causality::Output)) {
        let _ = writeln!(x, r#"    <InitialUnknown valueReference="{r}"/>"#);
    }
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    x
}

/// FMI 2.0's `modelDescription.xml` with `guid`.
fn description_with(guid: &str, version: &str) -> String {
    let vars = variables();
    let mut x = String::new();
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        r#"<fmiModelDescription fmiVersion="2.0" modelName="gtm_flexible" guid="{guid}" description="{DESCRIPTION}" generationTool="gtm {version}" variableNamingConvention="flat" numberOfEventIndicators="0">"#
    );
    let _ = writeln!(
        x,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false"/>"#
    );
    unit_definitions(&mut x);
    let _ = writeln!(x, "  <ModelVariables>");
    for v in &vars {
        let unit = if v.unit.is_empty() { String::new() } else { format!(r#" unit="{}""#, escape(v.unit)) };
        let element = match &v.start {
            Start::Real(s) => format!(r#"<Real start="{s:?}"{unit}/>"#),
            Start::RealCalculated => format!(r#"<Real{unit}/>"#),
            Start::Integer(s) => format!(r#"<Integer start="{s}"/>"#),
            Start::String(s) => format!(r#"<String start="{}"/>"#, escape(s)),
        };
        let _ = writeln!(
            x,
            r#"    <ScalarVariable name="{}" valueReference="{}" {} description="{}">{element}</ScalarVariable>"#,
            escape(&v.name),
            v.value_reference,
            v.causality.xml(),
            escape(&v.description)
        );
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    let index = |c: Causality| {
        vars.iter().enumerate().filter(move |(_, v)| v.causality == c).map(|(k, _)| k + 1).collect::<Vec<_>>()
    };
    let _ = writeln!(x, "    <Outputs>");
    for k in index(Causality::Output) {
        let _ = writeln!(x, r#"      <Unknown index="{k}"/>"#);
    }
    let _ = writeln!(x, "    </Outputs>");
    let _ = writeln!(x, "    <InitialUnknowns>");
    let mut initial = index(Causality::CalculatedParameter);
    initial.extend(index(Causality::Output));
    for k in initial {
        let _ = writeln!(x, r#"      <Unknown index="{k}"/>"#);
    }
    let _ = writeln!(x, "    </InitialUnknowns>");
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    x
}

/// The GUID (FMI 3.0: the instantiation token): an FNV-1a hash (128 bits, as two 64-bit
/// halves) of the FMI 2.0 description without it.
pub fn guid() -> String {
    let text = description_with("", env!("CARGO_PKG_VERSION"));
    let hash =
        |seed: u64| text.bytes().fold(seed, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3));
    let (a, b) = (hash(0xcbf2_9ce4_8422_2325), hash(0x6c62_272e_07bb_0142));
    format!(
        "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
        a >> 32,
        (a >> 16) & 0xffff,
        a & 0xffff,
        b >> 48,
        b & 0xffff_ffff_ffff
    )
}

/// `modelDescription.xml` of `version`.
pub fn model_description(version: FmiVersion) -> String {
    match version {
        FmiVersion::V2 => description_with(&guid(), env!("CARGO_PKG_VERSION")),
        FmiVersion::V3 => description_v3(&guid(), env!("CARGO_PKG_VERSION")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_outputs_are_the_logs_columns_for_the_notional_gtm() {
        let model =
            plant::Model::build(plant::sample::gtm().unwrap(), plant::ModelOptions::with_n(5)).unwrap();
        let columns = plant::sim::log_columns(&model);
        assert_eq!(
            columns[1..],
            output_names()[..log_outputs()],
            "the FMU's outputs drifted from the log's columns"
        );
    }

    #[test]
    fn value_references_are_unique_and_the_guid_is_stable() {
        let vars = variables();
        let mut refs: Vec<(u32, bool)> = vars
            .iter()
            .map(|v| (v.value_reference, matches!(v.start, Start::Integer(_) | Start::String(_))))
            .collect();
        refs.sort_unstable();
        refs.dedup();
        assert_eq!(refs.len(), vars.len());
        assert_eq!(guid(), guid());
        assert!(model_description(FmiVersion::V2).contains(&guid()));
        assert!(model_description(FmiVersion::V3).contains(&guid()));
    }
}
