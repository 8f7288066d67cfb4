//! The output signals of a flight, in one table: name (units as suffixes), unit and
//! description. It gives `log.csv` its header and every log row its order (`gtm sim` and the
//! plant process write their rows with [`SignalValues::push_row`]), and the FMU its outputs
//! (docs/formats.md §4, docs/runtime.md §7).

use crate::dynamics::Controls;

/// Modal amplitudes logged at most (modes 7 …).
pub const LOGGED_MODES: usize = 8;

/// One output signal.
#[derive(Clone, Debug, PartialEq)]
pub struct Signal {
    /// Column name, units as suffixes.
    pub name: String,
    /// Unit (empty: dimensionless).
    pub unit: &'static str,
    /// What it is.
    pub description: String,
}

/// Time, then the rigid-body and air-data signals: (name, unit, description).
const FLIGHT: [(&str, &str, &str); 18] = [
    ("time_s", "s", "Simulation time"),
    ("X_m", "m", "North position of the body origin"),
    ("Y_m", "m", "East position of the body origin"),
    ("altitude_m", "m", "Altitude of the body origin (-Z), ISA"),
    ("phi_rad", "rad", "Bank angle"),
    ("theta_rad", "rad", "Pitch attitude"),
    ("psi_rad", "rad", "Heading"),
    ("u_m_s", "m/s", "Body-axis velocity u of the body origin"),
    ("v_m_s", "m/s", "Body-axis velocity v of the body origin"),
    ("w_m_s", "m/s", "Body-axis velocity w of the body origin"),
    ("p_rad_s", "rad/s", "Roll rate"),
    ("q_rad_s", "rad/s", "Pitch rate"),
    ("r_rad_s", "rad/s", "Yaw rate"),
    ("alpha_rad", "rad", "Angle of attack"),
    ("beta_rad", "rad", "Sideslip angle"),
    ("airspeed_m_s", "m/s", "True airspeed at the body origin"),
    ("mach", "", "Mach number"),
    ("load_factor", "", "Load factor n_z"),
];

/// The units of the controls, in [`Controls::NAMES`] order.
pub const CONTROL_UNITS: [&str; 4] = ["N", "rad", "rad", "rad"];

/// The signals of a log with beams `components` (the model's sensors, in data order) and
/// `modes` modal amplitudes: time, [`FLIGHT`], the applied controls, each beam's tip
/// deflection, each beam's root bending moment, the modal amplitudes.
pub fn log_signals<'a>(components: impl Iterator<Item = &'a str> + Clone, modes: usize) -> Vec<Signal> {
    let signal = |name: String, unit, description: String| Signal { name, unit, description };
    let mut s: Vec<Signal> = FLIGHT.iter().map(|(n, u, d)| signal(n.to_string(), u, d.to_string())).collect();
    for (name, unit) in Controls::NAMES.iter().zip(CONTROL_UNITS) {
        let what = name.rsplit_once('_').map_or(*name, |p| p.0);
        s.push(signal(name.to_string(), unit, format!("Applied control {what} (trim plus input)")));
    }
    for c in components.clone() {
        let d = format!("Tip deflection of the {} along its own z axis", c.replace('_', " "));
        s.push(signal(format!("tip_deflection_{c}_m"), "m", d));
    }
    for c in components {
        let d = format!("Root bending moment EI w''(0) of the {}", c.replace('_', " "));
        s.push(signal(format!("root_bending_moment_{c}_Nm"), "N.m", d));
    }
    for k in 7..7 + modes {
        let d = format!("Amplitude of elastic vacuum mode {k} (M0-normalized)");
        s.push(signal(format!("mode{k}_amplitude"), "", d));
    }
    s
}

/// The values of one log row, in the order of [`log_signals`].
#[derive(Clone, Copy, Debug)]
pub struct SignalValues<'a> {
    /// Simulation time, s.
    pub time_s: f64,
    /// Body-origin position north, east, down, m.
    pub position_ned_m: [f64; 3],
    /// Altitude, m.
    pub altitude_m: f64,
    /// Euler angles φ, θ, ψ, rad.
    pub euler_rad: [f64; 3],
    /// Body-origin velocity, body axes, m/s.
    pub body_velocity_m_s: [f64; 3],
    /// Body rates p, q, r, rad/s.
    pub body_rates_rad_s: [f64; 3],
    /// Angle of attack, rad.
    pub alpha_rad: f64,
    /// Sideslip, rad.
    pub beta_rad: f64,
    /// True airspeed, m/s.
    pub airspeed_m_s: f64,
    /// Mach number.
    pub mach: f64,
    /// Load factor n_z.
    pub load_factor: f64,
    /// The applied controls.
    pub controls: [f64; 4],
    /// Each beam's tip deflection, m.
    pub tip_deflection_m: &'a [f64],
    /// Each beam's root bending moment, N m.
    pub root_bending_moment_nm: &'a [f64],
    /// The logged modal amplitudes.
    pub modal_amplitude: &'a [f64],
}

impl SignalValues<'_> {
    /// Appends the row to `row` (allocation-free once `row` has room).
    pub fn push_row(&self, row: &mut Vec<f64>) {
        let p = &self.position_ned_m;
        row.extend_from_slice(&[self.time_s, p[0], p[1], self.altitude_m]);
        row.extend_from_slice(&self.euler_rad);
        row.extend_from_slice(&self.body_velocity_m_s);
        row.extend_from_slice(&self.body_rates_rad_s);
        row.extend_from_slice(&[
            self.alpha_rad,
            self.beta_rad,
            self.airspeed_m_s,
            self.mach,
            self.load_factor,
        ]);
        row.extend_from_slice(&self.controls);
        row.extend_from_slice(self.tip_deflection_m);
        row.extend_from_slice(self.root_bending_moment_nm);
        row.extend_from_slice(self.modal_amplitude);
    }
}
