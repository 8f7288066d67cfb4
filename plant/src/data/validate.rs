//! Physical validation of a data set, whether it came from a file or was built in code.
//!
//! Each rule refuses the data with the source, the component and the field named.

use super::{AircraftData, ComponentData, DataError, Section};

/// Tolerance for "the thrust shares add up to one".
const THRUST_SHARE_TOLERANCE: f64 = 1e-9;

impl AircraftData {
    /// Checks every rule of a physically meaningful data set.
    pub fn validate(&self, source: &str) -> Result<(), DataError> {
        let top = |field: &str, reason: String| DataError {
            source: source.to_string(),
            component: None,
            field: field.to_string(),
            reason,
        };
        if let Some(units) = &self.units {
            if !units.trim_start().starts_with("SI") {
                return Err(top("units", format!("'{units}': only SI data sets are supported")));
            }
        }
        if let Some(fc) = &self.flight_condition {
            positive(fc.mach, "flight_condition.mach").map_err(|r| top("flight_condition.mach", r))?;
            finite(fc.altitude_m).map_err(|r| top("flight_condition.altitude_m", r))?;
        }
        if self.components.is_empty() {
            return Err(top("components", "at least one component is needed".into()));
        }
        for (i, c) in self.components.iter().enumerate() {
            if self.components[..i].iter().any(|o| o.name == c.name) {
                return Err(top(&format!("components[{i}].name"), format!("duplicate name '{}'", c.name)));
            }
        }
        for c in &self.components {
            let err = |field: &str, reason: String| DataError {
                source: source.to_string(),
                component: Some(c.name.clone()),
                field: field.to_string(),
                reason,
            };
            self.check_attachment(c).map_err(|(f, r)| err(&f, r))?;
            check_component(c).map_err(|(f, r)| err(&f, r))?;
        }
        self.check_single_root(source)?;
        self.check_thrust_shares(source)
    }

    /// Parent exists, is not the component itself, the chain ends at the root, and the
    /// station lies on the parent.
    fn check_attachment(&self, c: &ComponentData) -> Result<(), (String, String)> {
        let Some(parent) = &c.parent else {
            return Ok(());
        };
        let find = |name: &str| self.components.iter().find(|o| o.name == name);
        let Some(p) = find(parent) else {
            return Err(("parent".into(), format!("unknown component '{parent}'")));
        };
        let mut seen = vec![c.name.as_str()];
        let mut next = Some(p);
        while let Some(link) = next {
            if seen.contains(&link.name.as_str()) {
                return Err(("parent".into(), format!("attachment cycle through '{}'", link.name)));
            }
            seen.push(&link.name);
            next = match &link.parent {
                Some(name) => Some(find(name).ok_or_else(|| {
                    ("parent".to_string(), format!("ancestor '{}' has unknown parent '{name}'", link.name))
                })?),
                None => None,
            };
        }
        finite(c.station).map_err(|r| ("station".to_string(), r))?;
        if !(0.0..=p.length).contains(&c.station) {
            return Err((
                "station".into(),
                format!("{} m is outside the parent '{}' (0 to {} m)", c.station, p.name, p.length),
            ));
        }
        Ok(())
    }

    fn check_single_root(&self, source: &str) -> Result<(), DataError> {
        let roots: Vec<&str> =
            self.components.iter().filter(|c| c.parent.is_none()).map(|c| c.name.as_str()).collect();
        if roots.len() == 1 {
            return Ok(());
        }
        Err(DataError {
            source: source.to_string(),
            component: None,
            field: "components[].parent".into(),
            reason: format!(
                "exactly one component must have no parent (the one carrying the body axes); found {}: [{}]",
                roots.len(),
                roots.join(", ")
            ),
        })
    }

    fn check_thrust_shares(&self, source: &str) -> Result<(), DataError> {
        let total: f64 = self.components.iter().flat_map(|c| &c.lumped).map(|l| l.thrust_share).sum();
        if total == 0.0 || (total - 1.0).abs() < THRUST_SHARE_TOLERANCE {
            return Ok(());
        }
        Err(DataError {
            source: source.to_string(),
            component: None,
            field: "components[].lumped[].thrust_share".into(),
            reason: format!("thrust shares add up to {total}, not 1"),
        })
    }
}

type FieldResult = Result<(), (String, String)>;

fn check_component(c: &ComponentData) -> FieldResult {
    for (i, v) in c.root.iter().enumerate() {
        finite(*v).map_err(at(&format!("root[{i}]")))?;
    }
    for (i, v) in c.euler_deg.iter().enumerate() {
        finite(*v).map_err(at(&format!("euler_deg[{i}]")))?;
    }
    positive(c.length, "length").map_err(at("length"))?;
    check_sections(&c.sections, c.aero.is_some())?;
    for (i, l) in c.lumped.iter().enumerate() {
        let f = |name: &str| format!("lumped[{i}].{name}");
        positive(l.mass, "mass").map_err(at(&f("mass")))?;
        finite(l.x).map_err(at(&f("x")))?;
        if !(0.0..=c.length).contains(&l.x) {
            return Err((f("x"), format!("{} m is outside the beam (0 to {} m)", l.x, c.length)));
        }
        for (k, v) in l.offset.iter().enumerate() {
            finite(*v).map_err(at(&f(&format!("offset[{k}]"))))?;
        }
        unit_interval(l.thrust_share).map_err(at(&f("thrust_share")))?;
    }
    check_aero(c)
}

/// The table runs from x = 0 to x = 1, strictly increasing, with physical properties.
fn check_sections(sections: &[Section], lifting: bool) -> FieldResult {
    if sections.len() < 2 {
        return Err(("sections".into(), "at least two rows (x = 0 and x = 1) are needed".into()));
    }
    for (i, s) in sections.iter().enumerate() {
        let f = |name: &str| format!("sections[{i}].{name}");
        let at = |name: &str| at(format!("sections[{i}].{name}"));
        finite(s.x).map_err(at("x"))?;
        positive(s.m, "m").map_err(at("m"))?;
        positive(s.ix, "ix").map_err(at("ix"))?;
        non_negative(s.iy).map_err(at("iy"))?;
        non_negative(s.iz).map_err(at("iz"))?;
        positive(s.ei, "EI").map_err(at("EI"))?;
        positive(s.gj, "GJ").map_err(at("GJ"))?;
        match s.chord {
            Some(c) => positive(c, "chord").map_err(at("chord"))?,
            None if lifting => return Err((f("chord"), "missing (the component has aero data)".into())),
            None => {}
        }
        check_cg_offset(s).map_err(at("cg_aft_of_ea"))?;
        if i > 0 && s.x <= sections[i - 1].x {
            return Err((
                f("x"),
                format!("{} does not increase (previous row has {})", s.x, sections[i - 1].x),
            ));
        }
    }
    let (first, last) = (sections[0].x, sections[sections.len() - 1].x);
    if first != 0.0 {
        return Err(("sections[0].x".into(), format!("{first}: the table must start at x = 0")));
    }
    if last != 1.0 {
        let k = sections.len() - 1;
        return Err((format!("sections[{k}].x"), format!("{last}: the table must end at x = 1")));
    }
    Ok(())
}

/// A centre of mass off the elastic axis: within half a chord of it, on a section with a
/// chord, and with a torsional inertia about the axis of at least its m d².
fn check_cg_offset(s: &Section) -> Result<(), String> {
    finite(s.cg_aft_of_ea)?;
    if s.cg_aft_of_ea == 0.0 {
        return Ok(());
    }
    if s.chord.is_none() {
        return Err("needs the section's chord (it is a fraction of it)".into());
    }
    if s.cg_aft_of_ea.abs() > 0.5 {
        return Err(format!("{} is more than half a chord from the elastic axis", s.cg_aft_of_ea));
    }
    let d = s.cg_offset_m();
    if s.ix < s.m * d * d {
        return Err(format!(
            "puts m d² = {:.6} kg m about the elastic axis, more than ix = {} (ix includes it)",
            s.m * d * d,
            s.ix
        ));
    }
    Ok(())
}

fn check_aero(c: &ComponentData) -> FieldResult {
    let Some(a) = &c.aero else {
        return Ok(());
    };
    let at = |field: &str| at(format!("aero.{field}"));
    positive(a.cl_alpha, "cl_alpha").map_err(at("cl_alpha"))?;
    finite(a.cl0).map_err(at("cl0"))?;
    non_negative(a.cd0).map_err(at("cd0"))?;
    finite(a.cd_alpha).map_err(at("cd_alpha"))?;
    finite(a.incidence).map_err(at("incidence"))?;
    finite(a.ac_ahead_of_ea).map_err(at("ac_ahead_of_ea"))?;
    finite(a.strips_from).map_err(at("strips_from"))?;
    if !(0.0..1.0).contains(&a.strips_from) {
        return Err(("aero.strips_from".into(), format!("{} must be in [0, 1)", a.strips_from)));
    }
    for (i, s) in a.surfaces.iter().enumerate() {
        let f = |name: &str| format!("aero.surfaces[{i}].{name}");
        unit_interval(s.from).map_err(|r| (f("from"), r))?;
        unit_interval(s.to).map_err(|r| (f("to"), r))?;
        finite(s.cl_delta).map_err(|r| (f("cl_delta"), r))?;
        if s.to <= s.from {
            return Err((f("to"), format!("{} must be greater than from = {}", s.to, s.from)));
        }
    }
    check_lift_factors(&a.lift_factor)
}

/// Each lift-factor segment lies on the beam, runs forwards and has a factor of at least 0.
fn check_lift_factors(segments: &[super::LiftFactor]) -> FieldResult {
    for (i, s) in segments.iter().enumerate() {
        let f = |name: &str| format!("aero.lift_factor[{i}].{name}");
        unit_interval(s.from).map_err(|r| (f("from"), r))?;
        unit_interval(s.to).map_err(|r| (f("to"), r))?;
        non_negative(s.factor).map_err(|r| (f("factor"), r))?;
        if s.to <= s.from {
            return Err((f("to"), format!("{} must be greater than from = {}", s.to, s.from)));
        }
    }
    Ok(())
}

/// Attaches a field name to a reason.
fn at(field: impl Into<String>) -> impl FnOnce(String) -> (String, String) {
    let field = field.into();
    move |reason| (field, reason)
}

fn finite(v: f64) -> Result<(), String> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(format!("{v} is not a finite number"))
    }
}

fn positive(v: f64, what: &str) -> Result<(), String> {
    finite(v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(format!("{what} must be positive, got {v}"))
    }
}

fn non_negative(v: f64) -> Result<(), String> {
    finite(v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(format!("must not be negative, got {v}"))
    }
}

fn unit_interval(v: f64) -> Result<(), String> {
    finite(v)?;
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(format!("{v} must be in [0, 1]"))
    }
}
