//! JSON → typed data, with every missing, unknown or mistyped field reported by its path.
//!
//! JSON has no NaN or infinity, but tools (Python's `json.dump`) write `NaN`, `Infinity` and
//! `-Infinity` anyway. Those bare literals are turned into strings before parsing, so the
//! reader can say which field holds them instead of failing with a bare syntax error.

use serde_json::{Map, Value};

use super::{
    AeroData, AircraftData, ComponentData, ControlSurface, DataError, FlightCondition, LiftFactor,
    LumpedMass, Section, SurfaceInput,
};

/// Parses JSON text into [`AircraftData`] (structure only; see `validate` for the physics).
pub fn parse_aircraft(text: &str, source: &str) -> Result<AircraftData, DataError> {
    let value: Value = serde_json::from_str(&quote_non_finite_literals(text)).map_err(|e| DataError {
        source: source.to_string(),
        component: None,
        field: String::new(),
        reason: format!("not valid JSON: {e}"),
    })?;
    let top = Ctx { source, component: None, path: String::new() };
    let mut fields = Fields::of(&value, &top)?;
    let name = fields.string("name")?;
    let units = fields.opt(|f| f.string("units"), "units")?;
    let flight_condition =
        fields.opt(|f| f.object("flight_condition", flight_condition), "flight_condition")?;
    let components = fields.array("components", |item, ctx| {
        let name = item.get("name").and_then(Value::as_str).map(str::to_string);
        let ctx = Ctx { source, component: name.or(Some(ctx.path.clone())), path: String::new() };
        component(item, &ctx)
    })?;
    fields.finish()?;
    Ok(AircraftData { name, units, flight_condition, components })
}

fn flight_condition(f: &mut Fields) -> Result<FlightCondition, DataError> {
    let fc = FlightCondition { mach: f.number("mach")?, altitude_m: f.number("altitude_m")? };
    f.finish()?;
    Ok(fc)
}

fn component(value: &Value, ctx: &Ctx) -> Result<ComponentData, DataError> {
    let mut f = Fields::of(value, ctx)?;
    let name = f.string("name")?;
    let parent = f.nullable_string("parent")?;
    let station = f.opt(|f| f.number("station"), "station")?.unwrap_or(0.0);
    let root = f.vec3("root")?;
    let euler_deg = f.vec3("euler_deg")?;
    let length = f.number("length")?;
    let sections = f.array("sections", |v, c| object_at(v, c, section))?;
    let lumped =
        f.opt(|f| f.array("lumped", |v, c| object_at(v, c, lumped_mass)), "lumped")?.unwrap_or_default();
    let aero = f.opt(|f| f.object("aero", aero), "aero")?;
    f.finish()?;
    Ok(ComponentData { name, parent, station, root, euler_deg, length, sections, lumped, aero })
}

fn section(f: &mut Fields) -> Result<Section, DataError> {
    let s = Section {
        x: f.number("x")?,
        m: f.number("m")?,
        ix: f.number("ix")?,
        iy: f.number("iy")?,
        iz: f.number("iz")?,
        ei: f.number("EI")?,
        gj: f.number("GJ")?,
        chord: f.opt(|f| f.number("chord"), "chord")?,
        cg_aft_of_ea: f.opt(|f| f.number("cg_aft_of_ea"), "cg_aft_of_ea")?.unwrap_or(0.0),
    };
    f.finish()?;
    Ok(s)
}

fn lumped_mass(f: &mut Fields) -> Result<LumpedMass, DataError> {
    let l = LumpedMass {
        name: f.string("name")?,
        x: f.number("x")?,
        mass: f.number("mass")?,
        offset: f.opt(|f| f.vec3("offset"), "offset")?.unwrap_or([0.0; 3]),
        thrust_share: f.opt(|f| f.number("thrust_share"), "thrust_share")?.unwrap_or(0.0),
    };
    f.finish()?;
    Ok(l)
}

fn aero(f: &mut Fields) -> Result<AeroData, DataError> {
    let a = AeroData {
        cl_alpha: f.number("cl_alpha")?,
        cl0: f.number("cl0")?,
        cd0: f.number("cd0")?,
        cd_alpha: f.number("cd_alpha")?,
        incidence: f.opt(|f| f.number("incidence"), "incidence")?.unwrap_or(0.0),
        ac_ahead_of_ea: f.number("ac_ahead_of_ea")?,
        strips_from: f.number("strips_from")?,
        surfaces: f
            .opt(|f| f.array("surfaces", |v, c| object_at(v, c, surface)), "surfaces")?
            .unwrap_or_default(),
        lift_factor: f
            .opt(|f| f.array("lift_factor", |v, c| object_at(v, c, lift_factor)), "lift_factor")?
            .unwrap_or_default(),
    };
    f.finish()?;
    Ok(a)
}

fn lift_factor(f: &mut Fields) -> Result<LiftFactor, DataError> {
    let l = LiftFactor { from: f.number("from")?, to: f.number("to")?, factor: f.number("factor")? };
    f.finish()?;
    Ok(l)
}

fn surface(f: &mut Fields) -> Result<ControlSurface, DataError> {
    let name = f.string("input")?;
    let input = SurfaceInput::from_name(&name).ok_or_else(|| {
        f.ctx.error(
            "input",
            format!("unknown control input '{name}' (known: {})", SurfaceInput::NAMES.join(", ")),
        )
    })?;
    let s = ControlSurface {
        input,
        from: f.number("from")?,
        to: f.number("to")?,
        cl_delta: f.number("cl_delta")?,
    };
    f.finish()?;
    Ok(s)
}

/// Where in the file a value is: the source, the component and the JSON path inside it.
#[derive(Clone)]
pub(super) struct Ctx<'a> {
    pub source: &'a str,
    pub component: Option<String>,
    pub path: String,
}

impl Ctx<'_> {
    fn child(&self, key: &str) -> Self {
        let path = if self.path.is_empty() { key.to_string() } else { format!("{}.{key}", self.path) };
        Ctx { source: self.source, component: self.component.clone(), path }
    }

    fn index(&self, i: usize) -> Self {
        Ctx { source: self.source, component: self.component.clone(), path: format!("{}[{i}]", self.path) }
    }

    fn error(&self, key: &str, reason: impl Into<String>) -> DataError {
        DataError {
            source: self.source.to_string(),
            component: self.component.clone(),
            field: self.child(key).path,
            reason: reason.into(),
        }
    }

    fn here(&self, reason: impl Into<String>) -> DataError {
        DataError {
            source: self.source.to_string(),
            component: self.component.clone(),
            field: self.path.clone(),
            reason: reason.into(),
        }
    }
}

/// A JSON object being read: it remembers which keys were taken, so that `finish` can refuse
/// the ones nobody asked for (a misspelt optional field must not be silently ignored).
struct Fields<'v, 'c> {
    map: &'v Map<String, Value>,
    ctx: Ctx<'c>,
    taken: Vec<&'static str>,
}

fn object_at<T>(
    value: &Value,
    ctx: &Ctx,
    read: impl FnOnce(&mut Fields) -> Result<T, DataError>,
) -> Result<T, DataError> {
    read(&mut Fields::of(value, ctx)?)
}

impl<'v, 'c> Fields<'v, 'c> {
    fn of(value: &'v Value, ctx: &Ctx<'c>) -> Result<Self, DataError> {
        match value {
            Value::Object(map) => Ok(Fields { map, ctx: ctx.clone(), taken: Vec::new() }),
            other => Err(ctx.here(format!("expected an object, found {}", kind(other)))),
        }
    }

    fn get(&mut self, key: &'static str) -> Result<&'v Value, DataError> {
        self.taken.push(key);
        self.map.get(key).ok_or_else(|| self.ctx.error(key, "missing"))
    }

    /// Runs `read` only when `key` is present (and not null).
    fn opt<T>(
        &mut self,
        read: impl FnOnce(&mut Self) -> Result<T, DataError>,
        key: &'static str,
    ) -> Result<Option<T>, DataError> {
        match self.map.get(key) {
            None | Some(Value::Null) => {
                self.taken.push(key);
                Ok(None)
            }
            Some(_) => read(self).map(Some),
        }
    }

    fn number(&mut self, key: &'static str) -> Result<f64, DataError> {
        let v = self.get(key)?;
        as_number(v).map_err(|reason| self.ctx.error(key, reason))
    }

    fn string(&mut self, key: &'static str) -> Result<String, DataError> {
        match self.get(key)? {
            Value::String(s) => Ok(s.clone()),
            other => Err(self.ctx.error(key, format!("expected a string, found {}", kind(other)))),
        }
    }

    fn nullable_string(&mut self, key: &'static str) -> Result<Option<String>, DataError> {
        match self.get(key)? {
            Value::Null => Ok(None),
            Value::String(s) => Ok(Some(s.clone())),
            other => Err(self.ctx.error(key, format!("expected a string or null, found {}", kind(other)))),
        }
    }

    fn vec3(&mut self, key: &'static str) -> Result<[f64; 3], DataError> {
        let ctx = self.ctx.child(key);
        match self.get(key)? {
            Value::Array(items) if items.len() == 3 => {
                let mut out = [0.0; 3];
                for (i, item) in items.iter().enumerate() {
                    out[i] = as_number(item).map_err(|r| ctx.index(i).here(r))?;
                }
                Ok(out)
            }
            other => Err(ctx.here(format!("expected an array of 3 numbers, found {}", kind(other)))),
        }
    }

    fn object<T>(
        &mut self,
        key: &'static str,
        read: impl FnOnce(&mut Fields) -> Result<T, DataError>,
    ) -> Result<T, DataError> {
        let ctx = self.ctx.child(key);
        let v = self.get(key)?;
        read(&mut Fields::of(v, &ctx)?)
    }

    fn array<T>(
        &mut self,
        key: &'static str,
        mut read: impl FnMut(&Value, &Ctx) -> Result<T, DataError>,
    ) -> Result<Vec<T>, DataError> {
        let ctx = self.ctx.child(key);
        match self.get(key)? {
            Value::Array(items) => {
                items.iter().enumerate().map(|(i, item)| read(item, &ctx.index(i))).collect()
            }
            other => Err(ctx.here(format!("expected an array, found {}", kind(other)))),
        }
    }

    /// Refuses keys that no reader took.
    fn finish(&self) -> Result<(), DataError> {
        match self.map.keys().find(|k| !self.taken.contains(&k.as_str())) {
            Some(k) => {
                let mut known = self.taken.clone();
                known.sort_unstable();
                Err(DataError {
                    source: self.ctx.source.to_string(),
                    component: self.ctx.component.clone(),
                    field: self.ctx.child(k).path,
                    reason: format!("unknown field (known here: {})", known.join(", ")),
                })
            }
            None => Ok(()),
        }
    }
}

fn as_number(v: &Value) -> Result<f64, String> {
    match v {
        Value::Number(n) => n.as_f64().ok_or_else(|| format!("number {n} is not representable")),
        Value::String(s) if NON_FINITE.contains(&s.as_str()) => {
            Err(format!("{s} is not allowed (must be a finite number)"))
        }
        other => Err(format!("expected a number, found {}", kind(other))),
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

const NON_FINITE: [&str; 4] = ["NaN", "Infinity", "-Infinity", "+Infinity"];

/// Puts quotes around bare `NaN`, `Infinity` and `-Infinity` tokens outside strings.
fn quote_non_finite_literals(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut in_string = false;
    let mut escaped = false;
    let mut rest = text;
    while let Some(c) = rest.chars().next() {
        if in_string {
            out.push(c);
            match (escaped, c) {
                (false, '\\') => escaped = true,
                (false, '"') => in_string = false,
                _ => escaped = false,
            }
            rest = &rest[c.len_utf8()..];
            continue;
        }
        if c == '"' {
            in_string = true;
        }
        if let Some(token) = NON_FINITE.iter().find(|t| rest.starts_with(**t)) {
            out.push('"');
            out.push_str(token);
            out.push('"');
            rest = &rest[token.len()..];
            continue;
        }
        out.push(c);
        rest = &rest[c.len_utf8()..];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::quote_non_finite_literals;

    #[test]
    fn non_finite_literals_are_quoted_only_outside_strings() {
        let text = r#"{"a": NaN, "b": -Infinity, "c": "NaN \" Infinity", "d": 1e3}"#;
        assert_eq!(
            quote_non_finite_literals(text),
            r#"{"a": "NaN", "b": "-Infinity", "c": "NaN \" Infinity", "d": 1e3}"#
        );
    }
}
