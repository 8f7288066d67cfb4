//! The host's own timing floor: a bare sleep loop paced like the real-time processes, run
//! beside a flight, so that a deadline-miss figure can be read against what the machine
//! itself allows (docs/runtime.md §3).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Lateness buckets of 1 µs up to this many; later wakes go to the last bucket.
const BUCKETS_US: usize = 20_000;

/// What a bare sleep loop measured.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SleepLoopReport {
    /// Periods slept.
    pub periods: u64,
    /// Periods whose wake came more than half a period after the deadline.
    pub misses: u64,
    /// Wake lateness after the deadline, µs: p50, p99, p99.9 (to 1 µs; at most 20 ms).
    pub lateness_us: [f64; 3],
}

impl SleepLoopReport {
    /// Missed periods per period slept (0 when none was slept).
    pub fn miss_ratio(&self) -> f64 {
        if self.periods == 0 {
            0.0
        } else {
            self.misses as f64 / self.periods as f64
        }
    }
}

/// Sleeps to the absolute deadlines start + k · `period` (k = 1, 2, …), as a real-time loop
/// does, until `periods` have passed or `stop` is set; a period is missed when the wake comes
/// more than half a period late. Nothing else runs in the loop: its misses are the host's.
pub fn bare_sleep_loop(period: Duration, periods: u64, stop: &AtomicBool) -> SleepLoopReport {
    let mut histogram = vec![0u64; BUCKETS_US + 1];
    let start = Instant::now();
    let mut report = SleepLoopReport::default();
    for k in 1..=periods {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let deadline = start + period.mul_f64(k as f64);
        if let Some(wait) = deadline.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let late = Instant::now().saturating_duration_since(deadline);
        report.periods += 1;
        report.misses += u64::from(late > period / 2);
        histogram[(late.as_micros() as usize).min(BUCKETS_US)] += 1;
    }
    report.lateness_us = [0.5, 0.99, 0.999].map(|q| quantile_us(&histogram, report.periods, q));
    report
}

fn quantile_us(histogram: &[u64], count: u64, q: f64) -> f64 {
    let rank = ((count as f64) * q).ceil().max(1.0) as u64;
    let mut seen = 0;
    for (us, n) in histogram.iter().enumerate() {
        seen += n;
        if seen >= rank {
            return us as f64;
        }
    }
    0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_the_buckets() {
        let mut h = vec![0u64; 10];
        h[2] = 50;
        h[7] = 49;
        h[9] = 1;
        assert_eq!(quantile_us(&h, 100, 0.5), 2.0);
        assert_eq!(quantile_us(&h, 100, 0.99), 7.0);
        assert_eq!(quantile_us(&h, 100, 0.999), 9.0);
    }

    #[test]
    fn a_short_loop_sleeps_its_periods_and_stops_when_told() {
        let stop = AtomicBool::new(false);
        let r = bare_sleep_loop(Duration::from_millis(1), 20, &stop);
        assert_eq!(r.periods, 20);
        assert!(r.miss_ratio() <= 1.0 && r.lateness_us[0] <= r.lateness_us[1]);
        stop.store(true, Ordering::Relaxed);
        assert_eq!(bare_sleep_loop(Duration::from_millis(1), 20, &stop).periods, 0);
    }
}
