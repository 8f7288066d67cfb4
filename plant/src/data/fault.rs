//! Faults of the flown aircraft as changes of its data set: a less effective elevator, softer
//! wings, a centre of gravity moved along the fuselage, lift lost on the right wing's
//! outboard part.
//!
//! Only the simulated plant applies them (`sim::prepare`); a data set read from a file or the
//! embedded GTM is always the nominal one, so a controller that builds its own model from the
//! same scenario never sees the fault.

use std::fmt;

use super::{AircraftData, ComponentData, LiftFactor, Section, SurfaceInput};
use crate::frames::direction_cosines;

/// The component whose mass is redistributed to move the centre of gravity.
const FUSELAGE: &str = "fuselage";
/// The wing halves softened by [`AircraftFault::wing_stiffness_factor`].
const WINGS: [&str; 2] = ["right_wing", "left_wing"];
/// The wing half that loses lift, and whose chords give the mean aerodynamic chord.
const RIGHT_WING: &str = "right_wing";

/// A fault as factors and offsets on the nominal data; [`AircraftFault::NONE`] changes nothing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AircraftFault {
    /// Factor k on the c_lδ of every elevator surface (0 < k ≤ 1; 1 = healthy).
    pub elevator_effectiveness: f64,
    /// Factor k on EI and GJ of every section of both wing halves (0 < k ≤ 1).
    pub wing_stiffness_factor: f64,
    /// Centre-of-gravity shift, fractions of the wing's mean aerodynamic chord, positive aft.
    pub cg_shift_mac: f64,
    /// Fraction f of the section lift lost on the right wing beyond `outboard_from` (0 ≤ f < 1).
    pub right_wing_outboard_lift_loss: f64,
    /// Where "outboard" starts, fraction of the right wing's length (0 ≤ x < 1).
    pub outboard_from: f64,
}

impl Default for AircraftFault {
    fn default() -> Self {
        Self::NONE
    }
}

/// A fault that cannot be applied to a data set.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultError {
    /// The fault's field (its name in the scenario's `[fault]` section).
    pub field: &'static str,
    /// Why.
    pub reason: String,
}

impl fmt::Display for FaultError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "fault '{}': {}", self.field, self.reason)
    }
}

impl std::error::Error for FaultError {}

impl AircraftFault {
    /// The healthy aircraft.
    pub const NONE: Self = Self {
        elevator_effectiveness: 1.0,
        wing_stiffness_factor: 1.0,
        cg_shift_mac: 0.0,
        right_wing_outboard_lift_loss: 0.0,
        outboard_from: 0.5,
    };

    /// Whether the fault changes nothing.
    pub fn is_none(&self) -> bool {
        self.elevator_effectiveness == 1.0
            && self.wing_stiffness_factor == 1.0
            && self.cg_shift_mac == 0.0
            && self.right_wing_outboard_lift_loss == 0.0
    }

    /// The faulty data set; its values were range-checked with the scenario, so what can fail
    /// here is the data set: a missing component, or a CG shift that needs negative mass.
    pub fn apply(&self, nominal: &AircraftData) -> Result<AircraftData, FaultError> {
        let mut data = nominal.clone();
        if self.elevator_effectiveness != 1.0 {
            scale_elevator(&mut data, self.elevator_effectiveness);
        }
        if self.wing_stiffness_factor != 1.0 {
            soften_wings(&mut data, self.wing_stiffness_factor)?;
        }
        if self.cg_shift_mac != 0.0 {
            shift_cg(&mut data, self.cg_shift_mac)?;
        }
        if self.right_wing_outboard_lift_loss != 0.0 {
            let segment = LiftFactor {
                from: self.outboard_from,
                to: 1.0,
                factor: 1.0 - self.right_wing_outboard_lift_loss,
            };
            lose_lift(&mut data, segment)?;
        }
        Ok(data)
    }
}

fn component<'a>(
    data: &'a mut AircraftData,
    name: &str,
    field: &'static str,
) -> Result<&'a mut ComponentData, FaultError> {
    data.components
        .iter_mut()
        .find(|c| c.name == name)
        .ok_or_else(|| FaultError { field, reason: format!("the data set has no component '{name}'") })
}

/// c_lδ → k c_lδ on every surface driven by the elevator (the two stabilizers).
fn scale_elevator(data: &mut AircraftData, k: f64) {
    let surfaces = data.components.iter_mut().filter_map(|c| c.aero.as_mut()).flat_map(|a| &mut a.surfaces);
    for s in surfaces.filter(|s| s.input == SurfaceInput::Elevator) {
        s.cl_delta *= k;
    }
}

/// EI → k EI and GJ → k GJ on every section of both wing halves.
fn soften_wings(data: &mut AircraftData, k: f64) -> Result<(), FaultError> {
    for name in WINGS {
        for s in &mut component(data, name, "wing_stiffness_factor")?.sections {
            s.ei *= k;
            s.gj *= k;
        }
    }
    Ok(())
}

/// The right wing's lift is scaled by the segment's factor where it covers the span.
fn lose_lift(data: &mut AircraftData, segment: LiftFactor) -> Result<(), FaultError> {
    let field = "right_wing_outboard_lift_loss";
    let wing = component(data, RIGHT_WING, field)?;
    let aero = wing
        .aero
        .as_mut()
        .ok_or_else(|| FaultError { field, reason: format!("'{RIGHT_WING}' has no aero data") })?;
    aero.lift_factor.push(segment);
    Ok(())
}

/// Total mass of the data set, kg: ∫ m dx of every beam (exact for the linear tables) plus
/// the lumped masses.
fn total_mass(data: &AircraftData) -> f64 {
    data.components
        .iter()
        .map(|c| {
            let beam: f64 = c.sections.windows(2).map(|p| 0.5 * span(c, p) * (p[0].m + p[1].m)).sum();
            beam + c.lumped.iter().map(|l| l.mass).sum::<f64>()
        })
        .sum()
}

/// The length of the table interval between two rows, m.
fn span(c: &ComponentData, pair: &[Section]) -> f64 {
    (pair[1].x - pair[0].x) * c.length
}

/// Moves the aircraft's CG aft by `s` c̄ (c̄ the right wing's mean aerodynamic chord) at
/// constant total mass: every fuselage row's m, i_x, i_y, i_z is multiplied by
/// 1 + c (x_k − x̄_f), x_k the row's station in metres and x̄_f the centroid of the table's
/// m_k x_k, which keeps the piecewise-linear mass exactly; c follows from the required change
/// of the first moment, −s c̄ M along body x.
fn shift_cg(data: &mut AircraftData, s: f64) -> Result<(), FaultError> {
    let field = "cg_shift_mac";
    let err = |reason: String| FaultError { field, reason };
    let mac = {
        let wing = component(data, RIGHT_WING, field)?;
        wing.mean_aerodynamic_chord().ok_or_else(|| err(format!("'{RIGHT_WING}' has no chords")))?
    };
    let mass = total_mass(data);
    let fuselage = component(data, FUSELAGE, field)?;
    let [phi, theta, psi] = fuselage.euler_deg.map(f64::to_radians);
    let forward = direction_cosines(phi, theta, psi)[(0, 0)];
    if forward.abs() < 0.1 {
        return Err(err(format!("'{FUSELAGE}' does not run along the body x axis")));
    }
    let (centroid, moment_per_c) = redistribution_integrals(fuselage);
    let c = -s * mac * mass / (forward * moment_per_c);
    let stations: Vec<f64> = fuselage.sections.iter().map(|r| r.x * fuselage.length).collect();
    if let Some(x) = stations.iter().find(|x| 1.0 + c * (**x - centroid) <= 0.0) {
        return Err(err(format!(
            "{s} MAC ({:.3} m) needs a negative fuselage mass at x = {x:.2} m",
            s * mac
        )));
    }
    for (row, x) in fuselage.sections.iter_mut().zip(stations) {
        let factor = 1.0 + c * (x - centroid);
        row.m *= factor;
        row.ix *= factor;
        row.iy *= factor;
        row.iz *= factor;
    }
    Ok(())
}

/// For the fuselage's table (stations x_k in metres): x̄ = ∫ interp(m_k x_k) dx / ∫ m dx,
/// and D = ∫ x interp(m_k (x_k − x̄)) dx, the first moment added per unit c.
fn redistribution_integrals(c: &ComponentData) -> (f64, f64) {
    let at = |row: &Section| row.x * c.length;
    let (mut mass, mut weighted) = (0.0, 0.0);
    for p in c.sections.windows(2) {
        let h = span(c, p);
        mass += 0.5 * h * (p[0].m + p[1].m);
        weighted += 0.5 * h * (p[0].m * at(&p[0]) + p[1].m * at(&p[1]));
    }
    let centroid = weighted / mass;
    let moment: f64 = c
        .sections
        .windows(2)
        .map(|p| {
            let (x0, x1) = (at(&p[0]), at(&p[1]));
            let (g0, g1) = (p[0].m * (x0 - centroid), p[1].m * (x1 - centroid));
            // ∫ x g dx over the interval, x and g both linear.
            span(c, p) / 6.0 * (x0 * (2.0 * g0 + g1) + x1 * (g0 + 2.0 * g1))
        })
        .sum();
    (centroid, moment)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample;

    #[test]
    fn no_fault_changes_nothing() {
        let gtm = sample::gtm().unwrap();
        assert!(AircraftFault::NONE.is_none());
        assert_eq!(AircraftFault::NONE.apply(&gtm).unwrap(), gtm);
    }

    #[test]
    fn each_fault_changes_only_its_data() {
        let gtm = sample::gtm().unwrap();
        let fault =
            AircraftFault { elevator_effectiveness: 0.5, wing_stiffness_factor: 0.7, ..AircraftFault::NONE };
        let faulty = fault.apply(&gtm).unwrap();
        for (a, b) in gtm.components.iter().zip(&faulty.components) {
            let wing = WINGS.contains(&a.name.as_str());
            for (sa, sb) in a.sections.iter().zip(&b.sections) {
                let k = if wing { 0.7 } else { 1.0 };
                assert_eq!((sb.ei, sb.gj, sb.m), (sa.ei * k, sa.gj * k, sa.m), "{}", a.name);
            }
            if let (Some(aa), Some(ab)) = (&a.aero, &b.aero) {
                for (x, y) in aa.surfaces.iter().zip(&ab.surfaces) {
                    let k = if x.input == SurfaceInput::Elevator { 0.5 } else { 1.0 };
                    assert_eq!(y.cl_delta, x.cl_delta * k, "{}", a.name);
                }
            }
        }
        faulty.validate("faulty").unwrap();
    }

    #[test]
    fn the_cg_shift_keeps_the_mass_and_refuses_negative_mass() {
        let gtm = sample::gtm().unwrap();
        let fault = AircraftFault { cg_shift_mac: 0.2, ..AircraftFault::NONE };
        let faulty = fault.apply(&gtm).unwrap();
        let (m0, m1) = (total_mass(&gtm), total_mass(&faulty));
        assert!((m1 - m0).abs() < 1e-12 * m0, "{m0} → {m1}");
        let huge = AircraftFault { cg_shift_mac: 20.0, ..AircraftFault::NONE };
        let e = huge.apply(&gtm).unwrap_err();
        assert_eq!(e.field, "cg_shift_mac");
        assert!(e.reason.contains("negative fuselage mass"), "{e}");
    }
}
