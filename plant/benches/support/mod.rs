//! Timing helpers shared by the benchmarks.

use std::time::{Duration, Instant};

/// Median wall time of `f` over enough repetitions to fill about `budget`.
pub fn median_time(budget: Duration, mut f: impl FnMut()) -> Duration {
    let start = Instant::now();
    f();
    let once = start.elapsed().max(Duration::from_nanos(50));
    let repeats = (budget.as_secs_f64() / once.as_secs_f64()).clamp(3.0, 100_000.0) as usize;
    let mut samples: Vec<Duration> = (0..repeats)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed()
        })
        .collect();
    samples.sort();
    samples[samples.len() / 2]
}
