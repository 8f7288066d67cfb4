//! Figures of merit of a closed-loop flight, accumulated sample by sample (allocation-free)
//! by the controller process and by batch runs alike, and compared across laws by
//! `gtm compare`.

use crate::adaptive::RIGID_STATES;
use crate::baseline::INPUTS;
use schemas::summary::FlightMetrics;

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

/// The accumulated figures ([`FlightMetrics`], as the summary carries them) and what
/// accumulating them needs.
#[derive(Clone, Debug, Default)]
pub struct Metrics {
    /// The figures so far.
    pub figures: FlightMetrics,
    last: Option<(f64, [f64; INPUTS])>,
    first_moment: [f64; 2],
    first_modal: [f64; 8],
    moment_square: [f64; 2],
    modal_square: f64,
    rate_square: f64,
}

impl Metrics {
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
        let f = &mut self.figures;
        let [ephi, etheta] = [s.model_error[0], s.model_error[1]];
        f.pitch_ise += etheta * etheta * dt;
        f.bank_ise += ephi * ephi * dt;
        f.pitch_rate_ise += s.model_error[6] * s.model_error[6] * dt;
        f.pitch_peak_error = f.pitch_peak_error.max(etheta.abs());
        f.bank_peak_error = f.bank_peak_error.max(ephi.abs());
        if let Some((_, previous)) = self.last.filter(|_| dt > 0.0) {
            for (i, total) in f.control_rate_integral.iter_mut().enumerate() {
                let du = s.command[i] - previous[i];
                *total += du * du / dt;
            }
        }
        for (i, m) in s.wing_root_moment_nm.iter().enumerate() {
            f.wing_root_moment_peak_nm = f.wing_root_moment_peak_nm.max(m.abs());
            let change = m - self.first_moment[i];
            self.moment_square[i] += change * change * dt;
        }
        let modal: f64 = (0..modes).map(|i| (s.modal_amplitude[i] - self.first_modal[i]).powi(2)).sum();
        let rates: f64 = s.modal_rate.iter().take(modes).map(|r| r * r).sum();
        self.modal_square += modal * dt;
        self.rate_square += rates * dt;
        f.duration_s += dt;
        let t = f.duration_s.max(f64::MIN_POSITIVE);
        f.wing_root_moment_rms_nm = (self.moment_square[0].max(self.moment_square[1]) / t).sqrt();
        f.modal_amplitude_rms = (self.modal_square / t).sqrt();
        f.modal_rate_rms = (self.rate_square / t).sqrt();
        f.parameter_norm_peak = f.parameter_norm_peak.max(s.parameter_norm);
        f.parameter_norm_final = s.parameter_norm;
        self.last = Some((s.time_s, *s.command));
    }
}
