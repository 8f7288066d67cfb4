//! Figures of merit of a closed-loop flight, accumulated sample by sample (allocation-free)
//! by the controller process and by batch runs alike, and compared across laws by
//! `gtm compare`.

use crate::adaptive::RIGID_STATES;
use crate::baseline::INPUTS;

/// Wings whose root bending moment is scored: the data set's component names.
pub const WING_COMPONENTS: [&str; 2] = ["right_wing", "left_wing"];

/// One sample of what the metrics read.
#[derive(Clone, Copy, Debug)]
pub struct MetricsSample<'a> {
    /// Simulation time, s.
    pub time_s: f64,
    /// x_m − x of the rigid states [φ, θ, u, v, w, p, q, r].
    pub model_error: &'a [f64; RIGID_STATES],
    /// The command sent, [F_e, δa, δe, δr].
    pub command: &'a [f64; INPUTS],
    /// Root bending moments of the scored wings, N m.
    pub wing_root_moment_nm: [f64; 2],
    /// Elastic modal amplitudes (canonical signs) and rates in the sample.
    pub modal_amplitude: &'a [f64],
    /// Their rates, 1/s.
    pub modal_rate: &'a [f64],
    /// ‖Θ‖ of the law.
    pub parameter_norm: f64,
}

/// The accumulated figures.
#[derive(Clone, Debug, Default)]
pub struct Metrics {
    /// Simulated time covered, s.
    pub duration_s: f64,
    /// ∫ (θ_m − θ)² dt against the reference model, rad² s.
    pub pitch_ise: f64,
    /// ∫ (φ_m − φ)² dt, rad² s.
    pub bank_ise: f64,
    /// ∫ (q_m − q)² dt, rad² s⁻¹.
    pub pitch_rate_ise: f64,
    /// Peak |θ_m − θ|, rad.
    pub pitch_peak_error: f64,
    /// Peak |φ_m − φ|, rad.
    pub bank_peak_error: f64,
    /// ∫ u̇² dt per control (N²/s, rad²/s), from the commands' first differences.
    pub control_rate_integral: [f64; INPUTS],
    /// Peak |M| at the scored wing roots, N m.
    pub wing_root_moment_peak_nm: f64,
    /// RMS of the wing-root moment's change from its first value (the larger wing), N m.
    pub wing_root_moment_rms_nm: f64,
    /// RMS over time of ‖η − η(0)‖ over the elastic modes in the samples.
    pub modal_amplitude_rms: f64,
    /// RMS over time of ‖η̇‖, 1/s: the elastic vibration content.
    pub modal_rate_rms: f64,
    /// Largest ‖Θ‖ seen.
    pub parameter_norm_peak: f64,
    /// ‖Θ‖ at the end.
    pub parameter_norm_final: f64,
    last: Option<(f64, [f64; INPUTS])>,
    first_moment: [f64; 2],
    first_modal: [f64; 8],
    moment_square: [f64; 2],
    modal_square: f64,
    rate_square: f64,
}

impl Metrics {
    /// The figures as the summary carries them.
    pub fn summary(&self) -> schemas::summary::FlightMetrics {
        schemas::summary::FlightMetrics {
            duration_s: self.duration_s,
            pitch_ise: self.pitch_ise,
            bank_ise: self.bank_ise,
            pitch_rate_ise: self.pitch_rate_ise,
            pitch_peak_error: self.pitch_peak_error,
            bank_peak_error: self.bank_peak_error,
            control_rate_integral: self.control_rate_integral,
            wing_root_moment_peak_nm: self.wing_root_moment_peak_nm,
            wing_root_moment_rms_nm: self.wing_root_moment_rms_nm,
            modal_amplitude_rms: self.modal_amplitude_rms,
            modal_rate_rms: self.modal_rate_rms,
            parameter_norm_peak: self.parameter_norm_peak,
            parameter_norm_final: self.parameter_norm_final,
        }
    }

    /// Adds one sample; the interval since the previous sample weighs it (the first weighs 0).
    pub fn record(&mut self, s: &MetricsSample) {
        let modes = s.modal_amplitude.len().min(self.first_modal.len());
        let dt = match self.last {
            None => {
                self.first_moment = s.wing_root_moment_nm;
                self.first_modal[..modes].copy_from_slice(&s.modal_amplitude[..modes]);
                0.0
            }
            Some((t, _)) => (s.time_s - t).max(0.0),
        };
        let [ephi, etheta] = [s.model_error[0], s.model_error[1]];
        self.pitch_ise += etheta * etheta * dt;
        self.bank_ise += ephi * ephi * dt;
        self.pitch_rate_ise += s.model_error[6] * s.model_error[6] * dt;
        self.pitch_peak_error = self.pitch_peak_error.max(etheta.abs());
        self.bank_peak_error = self.bank_peak_error.max(ephi.abs());
        if let Some((_, previous)) = self.last.filter(|_| dt > 0.0) {
            for (i, total) in self.control_rate_integral.iter_mut().enumerate() {
                let du = s.command[i] - previous[i];
                *total += du * du / dt;
            }
        }
        for (i, m) in s.wing_root_moment_nm.iter().enumerate() {
            self.wing_root_moment_peak_nm = self.wing_root_moment_peak_nm.max(m.abs());
            let change = m - self.first_moment[i];
            self.moment_square[i] += change * change * dt;
        }
        let modal: f64 = (0..modes).map(|i| (s.modal_amplitude[i] - self.first_modal[i]).powi(2)).sum();
        let rates: f64 = s.modal_rate.iter().take(modes).map(|r| r * r).sum();
        self.modal_square += modal * dt;
        self.rate_square += rates * dt;
        self.duration_s += dt;
        let t = self.duration_s.max(f64::MIN_POSITIVE);
        self.wing_root_moment_rms_nm = (self.moment_square[0].max(self.moment_square[1]) / t).sqrt();
        self.modal_amplitude_rms = (self.modal_square / t).sqrt();
        self.modal_rate_rms = (self.rate_square / t).sqrt();
        self.parameter_norm_peak = self.parameter_norm_peak.max(s.parameter_norm);
        self.parameter_norm_final = s.parameter_norm;
        self.last = Some((s.time_s, *s.command));
    }
}
