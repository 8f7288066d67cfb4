//! Soak: a long lockstep flight across real processes with no lost samples and flat memory.
//!
//! A long test, ignored by default (CI may skip it). Run it with one command:
//!
//! ```text
//! cargo test --release -p system-tests --test soak -- --ignored --nocapture
//! ```
//!
//! It flies `GTM_SOAK_S` simulated seconds (whole seconds; default 600: ten minutes of
//! flight, 600 000 exchanges) with `gtm-plant --mode lockstep` and a baseline
//! `gtm-controller`; a shorter soak is `GTM_SOAK_S=30 cargo test …`, and `GTM_SOAK_N` picks the
//! model order (default 5; `GTM_SOAK_N=12` flies the converged one). Lockstep runs as fast as
//! the two processes answer each other, several times real time (4–9× on a 2-core VM, so the
//! default flight takes one to three minutes of wall time; `GTM_SOAK_S=5400` keeps them busy
//! for about ten).
//!
//! Lockstep makes "no lost samples" exact: every state must be answered (no missing or late
//! command, no FAILSAFE, no rejected command), the controller must have answered every state,
//! the final one included, and the log must have every row. Memory must be flat: the resident
//! set (VmRSS from /proc) of each process is sampled every `GTM_SOAK_S`/300 s (0.25 to 2 s),
//! and at the end it may exceed its value at 20 % of the run by less than 10 % + 2 MiB (the
//! reference at 20 % leaves out the start-up allocations). Both logs are kept at one row per
//! simulated second, since they do grow with the flight (the plant's about 340 B a row, the
//! controller's 152 B): the allowance then covers them for flights of up to about an hour and
//! a half. The RSS figures are printed before the other checks, so that a failed flight still
//! shows them.

use std::fs::File;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use system_tests::{bin, exclusive, json, number, prefix, scenario, scratch_dir, ELEVATOR_DOUBLET};

/// A trimmed flight of the model of order `n` with a 0.5° elevator doublet; the log at 1 Hz to
/// keep it small.
fn soak_scenario(duration: f64, n: u32) -> String {
    format!(
        r#"name = "soak"
duration_s = {duration}
[model]
n = {n}
[output]
log_rate_hz = 1.0
{ELEVATOR_DOUBLET}"#
    )
}

/// A child whose pid is known (for /proc), its stderr in a file; killed and reaped when
/// dropped.
struct Watched {
    child: Option<Child>,
    stderr: std::path::PathBuf,
}

impl Watched {
    fn spawn(name: &'static str, args: &[&str], dir: &Path) -> Self {
        let stderr = dir.join(format!("{name}.stderr"));
        let file = File::create(&stderr).expect("stderr file");
        let child = Command::new(bin(name))
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::from(file))
            .spawn()
            .unwrap_or_else(|e| panic!("spawn {name}: {e}"));
        Self { child: Some(child), stderr }
    }

    /// The resident set in KiB, while the process runs.
    fn rss_kib(&mut self) -> Option<u64> {
        let child = self.child.as_mut()?;
        if child.try_wait().ok().flatten().is_some() {
            return None;
        }
        let status = std::fs::read_to_string(format!("/proc/{}/status", child.id())).ok()?;
        let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
        line.split_whitespace().nth(1)?.parse().ok()
    }

    fn exited(&mut self) -> bool {
        self.child.as_mut().is_none_or(|c| c.try_wait().ok().flatten().is_some())
    }

    /// Waits up to `timeout` for the exit (kills it after that); the status and stderr.
    fn finish(mut self, timeout: Duration) -> (ExitStatus, String) {
        let mut child = self.child.take().expect("child");
        let end = Instant::now() + timeout;
        while Instant::now() < end && child.try_wait().ok().flatten().is_none() {
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = child.kill();
        let status = child.wait().expect("wait");
        (status, std::fs::read_to_string(&self.stderr).unwrap_or_default())
    }
}

impl Drop for Watched {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// One RSS sample: seconds since the start, plant and controller KiB.
#[derive(Clone, Copy, Debug)]
struct Sample {
    t: f64,
    plant: u64,
    controller: u64,
}

/// Checks one process's series: the end against the sample at 20 % of the run.
fn flat(name: &str, series: &[(f64, u64)]) -> Result<String, String> {
    let t_end = series.last().expect("samples").0;
    let reference = series.iter().find(|(t, _)| *t >= 0.2 * t_end).expect("a sample at 20 %");
    let end = series.last().unwrap().1;
    let (min, max) = series.iter().fold((u64::MAX, 0), |(lo, hi), (_, v)| (lo.min(*v), hi.max(*v)));
    let bound = reference.1 + reference.1 / 10 + 2048;
    let line = format!(
        "{name}: RSS first {} KiB, at 20 % (t = {:.1} s) {} KiB, end {} KiB ({:+} KiB), min {min}, max {max}; bound {bound} KiB",
        series[0].1,
        reference.0,
        reference.1,
        end,
        end as i64 - reference.1 as i64,
    );
    if end < bound {
        Ok(line)
    } else {
        Err(line)
    }
}

#[test]
#[ignore = "a long soak (GTM_SOAK_S, default 600 s of flight): cargo test --release -p system-tests --test soak -- --ignored"]
fn a_long_lockstep_flight_loses_no_sample_and_its_memory_stays_flat() {
    let _one_at_a_time = exclusive();
    let duration: f64 = std::env::var("GTM_SOAK_S").ok().map_or(600.0, |s| {
        let whole: u32 = s.parse().ok().filter(|d| *d >= 5).expect("GTM_SOAK_S: whole seconds, at least 5");
        f64::from(whole)
    });
    let n: u32 = std::env::var("GTM_SOAK_N").ok().map_or(5, |s| {
        s.parse().ok().filter(|n| (1..=12).contains(n)).expect("GTM_SOAK_N: the model order, 1 to 12")
    });
    let steps = (duration * 1e3).round();
    let every = Duration::from_secs_f64((duration / 300.0).clamp(0.25, 2.0));
    println!(
        "soak: {duration} s of flight at n = {n} ({steps} lockstep exchanges), RSS sampled every {every:?}"
    );
    let dir = scratch_dir("soak");
    let path = scenario(&dir, "scenario.toml", &soak_scenario(duration, n));
    let p = prefix("soak");
    let (s, d) = (path.to_str().unwrap(), dir.to_str().unwrap());
    let common = ["--scenario", s, "--prefix", &p, "--out", d, "--quiet"];
    let mut controller = Watched::spawn(
        "gtm-controller",
        &[&common[..], &["--reference-wait", "0", "--log-every", "1000"]].concat(),
        &dir,
    );
    let mut plant = Watched::spawn("gtm-plant", &[&common[..], &["--mode", "lockstep"]].concat(), &dir);

    let started = Instant::now();
    let give_up = started + Duration::from_secs_f64(4.0 * duration + 300.0);
    let mut samples = Vec::new();
    while !plant.exited() && Instant::now() < give_up {
        if let (Some(plant_kib), Some(controller_kib)) = (plant.rss_kib(), controller.rss_kib()) {
            samples.push(Sample {
                t: started.elapsed().as_secs_f64(),
                plant: plant_kib,
                controller: controller_kib,
            });
        }
        std::thread::sleep(every);
    }
    let wall = started.elapsed().as_secs_f64();
    let (plant_status, plant_stderr) = plant.finish(Duration::from_secs(30));
    let (controller_status, controller_stderr) = controller.finish(Duration::from_secs(30));

    // The memory figures first: they are worth seeing even when the flight failed.
    println!("RSS: {} samples over {:.1} s", samples.len(), samples.last().map_or(0.0, |s| s.t));
    assert!(samples.len() >= 5, "too few RSS samples: {}", samples.len());
    let plant_rss: Vec<(f64, u64)> = samples.iter().map(|s| (s.t, s.plant)).collect();
    let controller_rss: Vec<(f64, u64)> = samples.iter().map(|s| (s.t, s.controller)).collect();
    let verdicts = [flat("gtm-plant", &plant_rss), flat("gtm-controller", &controller_rss)];
    for v in &verdicts {
        println!("{}", v.as_ref().unwrap_or_else(|e| e));
    }
    let deciles: Vec<String> = (0..=10)
        .map(|i| {
            let s = samples[(i * (samples.len() - 1)) / 10];
            format!("{:.0} s: {}/{}", s.t, s.plant, s.controller)
        })
        .collect();
    println!("RSS plant/controller KiB by decile: {}", deciles.join(", "));
    assert!(plant_status.success(), "gtm-plant: {plant_status}: {plant_stderr}");
    assert!(controller_status.success(), "gtm-controller: {controller_status}: {controller_stderr}");

    let summary = json(&dir.join("plant_summary.json"));
    let answers = json(&dir.join("controller_summary.json"));
    println!(
        "soak: {} steps in {wall:.1} s of wall time ({:.2}x real time), round trip p50 {} µs p99 {} µs p99.9 {} µs",
        summary["steps"],
        number(&summary, &["real_time_factor"]),
        number(&summary, &["round_trip_us", "p50"]),
        number(&summary, &["round_trip_us", "p99"]),
        number(&summary, &["round_trip_us", "p999"]),
    );
    // No lost samples: every state answered, exactly once, in time.
    assert_eq!(number(&summary, &["steps"]), steps);
    assert_eq!(number(&summary, &["commands_applied"]), steps, "a step went without its answer");
    assert_eq!(number(&summary, &["missing_commands"]), 0.0);
    assert_eq!(number(&summary, &["late_commands"]), 0.0);
    assert_eq!(number(&summary, &["failsafe_episodes"]), 0.0);
    for (kind, n) in summary["rejected"].as_object().expect("rejected") {
        assert_eq!(n.as_f64(), Some(0.0), "{kind} commands");
    }
    assert!(summary["diverged_at_s"].is_null());
    assert_eq!(number(&answers, &["commands_sent"]), steps + 1.0, "the controller missed a state");
    assert_eq!(answers["ending"], "Finished");
    // And the log has every row, 1 s apart.
    let log = std::fs::read_to_string(dir.join("log.csv")).expect("log.csv");
    let times: Vec<f64> =
        log.lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
    assert_eq!(times.len() as f64, duration + 1.0);
    assert!(times.windows(2).all(|w| ((w[1] - w[0]) - 1.0).abs() < 1e-9), "a gap in the log");

    // Flat memory.
    for v in verdicts {
        if let Err(line) = v {
            panic!("memory grew: {line}");
        }
    }
}
