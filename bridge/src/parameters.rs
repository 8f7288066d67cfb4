//! MAVLink's parameter protocol over the live parameters of `schemas::parameters`
//! (docs/runtime.md §10).
//!
//! The store keeps every value, which ones a ground station set, and a log of every set
//! asked for. It answers PARAM_REQUEST_LIST (every value, indices and count fixed for the
//! flight), PARAM_REQUEST_READ by name or index, and PARAM_SET with the value in force
//! afterwards: the new one when taken, the old one when refused (out of range, a crossed
//! setpoint limit). Values are sent as MAV_PARAM_TYPE_REAL32, whole-number ones as
//! MAV_PARAM_TYPE_UINT8 cast to a float (the C-cast encoding AUTOPILOT_VERSION claims).

use mavlink::dialects::common::{
    MavMessage, MavParamError, MavParamType, PARAM_ERROR_DATA, PARAM_VALUE_DATA,
};
use schemas::parameters::{check_values, Parameter, TABLE};
use schemas::summary::ParameterChange;
use schemas::wire::{ParameterTable, SampleHeader, MAX_PARAMETERS};

/// What a parameter request names: an index, or a name (index −1).
pub fn lookup(index: i16, name: &str) -> Option<usize> {
    match usize::try_from(index) {
        Ok(k) => (k < TABLE.len()).then_some(k),
        Err(_) => schemas::parameters::index_of(name),
    }
}

/// The live values and the sets so far.
#[derive(Clone, Debug)]
pub struct Store {
    values: [f64; TABLE.len()],
    set_mask: u64,
    sets: u64,
    changed: usize,
    log: Vec<ParameterChange>,
}

impl Store {
    /// The store at the flight's start (`schemas::parameters::initial_values`).
    pub fn new(values: [f64; TABLE.len()]) -> Self {
        Self { values, set_mask: 0, sets: 0, changed: 0, log: Vec::new() }
    }

    /// Parameter `k`'s value.
    pub fn value(&self, k: usize) -> f64 {
        self.values[k]
    }

    /// Every set asked for.
    pub fn log(&self) -> &[ParameterChange] {
        &self.log
    }

    /// Sets parameter `k` to `value` at simulated time `t`: taken, or refused with the reason
    /// (the value in force unchanged). Either way it is logged.
    pub fn set(&mut self, k: usize, value: f64, t: f64) -> Result<(), String> {
        let mut values = self.values;
        values[k] = value;
        let checked = check_values(&values);
        self.log.push(ParameterChange {
            name: TABLE[k].name.to_string(),
            value,
            sim_time_s: t,
            refused: checked.clone().err(),
        });
        checked?;
        self.values = values;
        self.set_mask |= 1 << k;
        self.sets += 1;
        self.changed = k;
        Ok(())
    }

    /// Follows a value the bridge changed by other means (MAV_CMD_SET_MESSAGE_INTERVAL of a
    /// stream), so that reads tell the rate in force; not a ground station's parameter set.
    pub fn follow(&mut self, k: usize, value: f64) {
        self.values[k] = value;
    }

    /// The table to publish on `gtm/parameters` after a set, at `t` and `now_ns`.
    pub fn table(&self, t: f64, now_ns: u64) -> ParameterTable {
        let mut values = [0.0; MAX_PARAMETERS];
        values[..TABLE.len()].copy_from_slice(&self.values);
        ParameterTable {
            header: SampleHeader { sequence: self.sets, sent_ns: now_ns, sim_time_s: t },
            count: TABLE.len() as u32,
            changed: self.changed as u32,
            set_mask: self.set_mask,
            values,
        }
    }

    /// PARAM_VALUE of parameter `k`.
    pub fn param_value(&self, k: usize) -> MavMessage {
        let p: &Parameter = &TABLE[k];
        MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: self.values[k] as f32,
            param_count: TABLE.len() as u16,
            param_index: k as u16,
            param_id: p.name.into(),
            param_type: if p.integer {
                MavParamType::MAV_PARAM_TYPE_UINT8
            } else {
                MavParamType::MAV_PARAM_TYPE_REAL32
            },
        })
    }
}

/// PARAM_ERROR for a parameter that does not exist, to `requester`.
pub fn no_such_parameter(index: i16, name: &str, requester: (u8, u8)) -> MavMessage {
    MavMessage::PARAM_ERROR(PARAM_ERROR_DATA {
        param_index: index,
        target_system: requester.0,
        target_component: requester.1,
        param_id: name.into(),
        error: MavParamError::MAV_PARAM_ERROR_DOES_NOT_EXIST,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use schemas::config::ProcessSections;
    use schemas::parameters::{initial_values, ADAPT_GAMMA, SP_THETA_MIN};

    #[test]
    fn a_set_is_taken_or_refused_logged_either_way_and_published_with_its_mask() {
        let mut store = Store::new(initial_values(&ProcessSections::default()));
        assert_eq!(lookup(-1, "ADAPT_GAMMA"), Some(ADAPT_GAMMA));
        assert_eq!(
            (lookup(-1, "NO_SUCH"), lookup(TABLE.len() as i16, ""), lookup(3, "ignored")),
            (None, None, Some(3))
        );
        store.set(ADAPT_GAMMA, 0.5, 4.0).unwrap();
        assert!(store.set(ADAPT_GAMMA, -1.0, 5.0).unwrap_err().contains("ADAPT_GAMMA"));
        // A minimum above its maximum is refused.
        let above = store.value(SP_THETA_MIN + 1) + 0.01;
        assert!(store.set(SP_THETA_MIN, above, 6.0).is_err());
        assert_eq!(store.value(ADAPT_GAMMA), 0.5);
        assert_eq!(store.log().len(), 3);
        assert!(store.log()[0].refused.is_none() && store.log()[1].refused.is_some());
        let table = store.table(6.0, 1);
        table.check().unwrap();
        assert_eq!((table.header.sequence, table.changed, table.set_mask), (1, ADAPT_GAMMA as u32, 1));
        let MavMessage::PARAM_VALUE(v) = store.param_value(ADAPT_GAMMA) else { panic!() };
        assert_eq!((v.param_value, v.param_index, v.param_count), (0.5, 0, TABLE.len() as u16));
    }
}
