//! Controller hot swap and fault tolerance in real time at 1 kHz, across real processes: a
//! baseline → OCM → baseline swap mid-manoeuvre with `gtm swap`, a controller killed with
//! SIGKILL (FAILSAFE, then a fresh controller takes over), and a plant killed with SIGKILL
//! (its next start removes the stale resources and the waiting controller reconnects).
//!
//! Bounds are loose where the host's scheduling enters (this 2-core VM stalls for tens of ms);
//! every measured figure is printed.

use std::time::{Duration, Instant};

use schemas::wire::plant_flags;
use system_tests::{
    assert_rows_1ms_apart, csv_columns, exclusive, json, number, prefix, scenario, scratch_dir, Proc, Watch,
};

/// A real-time scenario of `duration` s: trim, then a 15° bank held from 3 s; every step logged.
fn bank_hold(duration: f64, extra: &str) -> String {
    format!(
        "name = \"bank hold\"\nduration_s = {duration}\n[model]\nn = 5\n[output]\nlog_rate_hz = 1000.0\n\
         plots = false\n{extra}\n[[setpoint]]\ntime_s = 1.0\nramp_s = 2.0\nphi_rad = 0.2618\n"
    )
}

/// "controller N holds authority (epoch E) from t = X s" in a `gtm swap` output: (N, X).
fn handover(stderr: &str) -> (u32, f64) {
    let line = stderr.lines().find(|l| l.contains("holds authority")).unwrap_or_else(|| panic!("{stderr}"));
    let words: Vec<&str> = line.split_whitespace().collect();
    let id = words[words.iter().position(|w| *w == "controller").unwrap() + 1].parse().unwrap();
    let t = words[words.iter().position(|w| *w == "=").unwrap() + 1].parse().unwrap();
    (id, t)
}

#[test]
fn swapping_baseline_ocm_baseline_mid_manoeuvre_leaves_no_gap_and_no_elevator_transient() {
    let _one_at_a_time = exclusive();
    let dir = scratch_dir("swap");
    let path = scenario(&dir, "s.toml", &bank_hold(14.0, "[plant]\nfailsafe_hold = \"last\""));
    let p = prefix("swap");
    let s = path.to_str().unwrap();
    let fly = Proc::spawn("gtm", &["fly", "--prefix", &p, "--scenario", s, "--out", dir.to_str().unwrap()]);
    std::thread::sleep(Duration::from_secs(5));
    let out1 = dir.join("ocm");
    let swap1 = Proc::spawn(
        "gtm",
        &["swap", "--prefix", &p, "--law", "ocm", "--scenario", s, "--out", out1.to_str().unwrap()],
    );
    std::thread::sleep(Duration::from_secs(4));
    let swap2 = Proc::spawn("gtm", &["swap", "--prefix", &p, "--law", "baseline", "--scenario", s]);
    let (status, stderr) = fly.finish(Duration::from_secs(90));
    assert!(status.success(), "gtm fly: {status}: {stderr}");
    let (status1, err1) = swap1.finish(Duration::from_secs(30));
    let (status2, err2) = swap2.finish(Duration::from_secs(30));
    assert!(status1.success() && status2.success(), "gtm swap: {status1} {err1}\n{status2} {err2}");
    let ((id1, t1), (id2, t2)) = (handover(&err1), handover(&err2));
    println!(
        "handovers: controller {id1} (ocm) at t = {t1:.3} s, controller {id2} (baseline) at t = {t2:.3} s"
    );
    // gtm fly saw two handovers, no failure, and printed the swap command.
    assert!(stderr.contains(&format!("gtm swap --prefix {p}")), "{stderr}");
    let supervision = &json(&dir.join("fly_summary.json"))["supervision"];
    println!("supervision: {supervision}");
    assert_eq!(supervision["episodes"].as_array().map(Vec::len), Some(0), "{supervision}");
    let handovers = supervision["handovers"].as_array().expect("handovers");
    assert_eq!(handovers.len(), 1, "gtm fly's own controller handed over once: {supervision}");
    assert_eq!(number(&handovers[0], &["holder", "controller"]), id1 as f64);
    let plant = json(&dir.join("plant_summary.json"));
    assert_eq!(number(&plant, &["authority_changes"]), 2.0);
    assert_eq!(number(&plant, &["authority", "controller"]), id2 as f64);
    assert_eq!(number(&plant, &["steps"]), 14_000.0);
    assert_eq!(json(&out1.join("controller_summary.json"))["ending"], "LostAuthority");
    // No gap: a row for every step, 1 ms apart.
    let [time, elevator] =
        <[Vec<f64>; 2]>::try_from(csv_columns(&dir.join("log.csv"), &["time_s", "elevator_rad"])).unwrap();
    assert_eq!(time.len(), 14_001);
    assert_rows_1ms_apart(&time);
    for t_h in [t1, t2] {
        let k0 = ((t_h - 0.05) * 1e3).round() as usize;
        let window = &elevator[k0..(k0 + 1050).min(elevator.len())];
        let transient = window.iter().map(|e| (e - window[0]).abs()).fold(0.0, f64::max);
        println!(
            "elevator transient over 1 s after the handover at {t_h:.3} s: {:.4}°",
            transient.to_degrees()
        );
        assert!(
            transient < 0.5f64.to_radians(),
            "elevator moved {:.3}° after the swap at {t_h} s",
            transient.to_degrees()
        );
    }
}

#[test]
fn a_killed_controller_brings_failsafe_within_the_timeout_and_a_fresh_one_takes_over() {
    let _one_at_a_time = exclusive();
    let dir = scratch_dir("kill_controller");
    // An elevator pulse (on top of the commands) from 2 s to 3.5 s: the kill at 3 s finds the
    // aircraft pitching, and the trim hold has to bring it back.
    let pulse = "[plant]\nfailsafe_timeout_s = 0.02\n[[input]]\ncontrol = \"elevator\"\nshape = \"pulse\"\n\
                 start_s = 2.0\nduration_s = 1.5\namplitude = -0.01";
    let path = scenario(&dir, "s.toml", &bank_hold(12.0, pulse));
    let text = std::fs::read_to_string(&path).unwrap().replace("phi_rad = 0.2618", "phi_rad = 0.0");
    std::fs::write(&path, text).unwrap();
    let p = prefix("killc");
    let (s, d) = (path.to_str().unwrap(), dir.to_str().unwrap());
    let first = Proc::spawn(
        "gtm-controller",
        &["--scenario", s, "--prefix", &p, "--id", "11", "--reference-wait", "0", "--quiet"],
    );
    let plant = Proc::spawn(
        "gtm-plant",
        &["--scenario", s, "--prefix", &p, "--mode", "realtime", "--out", d, "--quiet"],
    );
    let watch = Watch::new(&p, "kill-watch");
    let give_up = Instant::now() + Duration::from_secs(20);
    while watch.newest(Duration::from_millis(100)).is_none_or(|s| s.header.sim_time_s < 3.0) {
        assert!(Instant::now() < give_up, "the plant did not reach 3 s");
    }
    first.signal(libc::SIGKILL);
    let killed = Instant::now();
    let failsafe = loop {
        let s = watch.newest(Duration::from_millis(200)).expect("plant states");
        if s.flags & plant_flags::FAILSAFE != 0 && s.applied_command_sequence == 0 {
            break killed.elapsed();
        }
        assert!(killed.elapsed() < Duration::from_secs(2), "no FAILSAFE after the kill");
    };
    println!("FAILSAFE {:.1} ms after SIGKILL (timeout 20 ms)", failsafe.as_secs_f64() * 1e3);
    assert!(failsafe < Duration::from_millis(150), "FAILSAFE {failsafe:?} after the kill");
    std::thread::sleep(Duration::from_secs(2));
    let _fresh = Proc::spawn(
        "gtm-controller",
        &["--scenario", s, "--prefix", &p, "--id", "12", "--reference-wait", "0", "--quiet"],
    );
    let took = Instant::now();
    let taken = loop {
        let s = watch.newest(Duration::from_millis(200)).expect("plant states");
        if s.authority_controller == 12 && s.flags & plant_flags::FAILSAFE == 0 {
            break s;
        }
        assert!(took.elapsed() < Duration::from_secs(10), "the fresh controller did not take over");
    };
    println!(
        "controller 12 took over at t = {:.3} s (epoch {})",
        taken.header.sim_time_s, taken.authority_epoch
    );
    let (status, stderr) = plant.finish(Duration::from_secs(30));
    assert!(status.success(), "gtm-plant: {status}: {stderr}");
    // The trim hold kept the aircraft within 2° of its trim pitch.
    let [theta] = <[Vec<f64>; 1]>::try_from(csv_columns(&dir.join("log.csv"), &["theta_rad"])).unwrap();
    let worst = theta.iter().map(|t| (t - theta[0]).abs()).fold(0.0, f64::max);
    println!("largest pitch excursion from trim: {:.3}°", worst.to_degrees());
    assert!(worst < 2f64.to_radians());
    let summary = json(&dir.join("plant_summary.json"));
    assert!(number(&summary, &["failsafe_episodes"]) >= 1.0);
    assert_eq!(number(&summary, &["authority", "controller"]), 12.0);
}

#[test]
fn a_killed_plant_is_cleaned_up_by_the_next_and_the_waiting_controller_reconnects() {
    let _one_at_a_time = exclusive();
    let dir = scratch_dir("kill_plant");
    let path = scenario(&dir, "s.toml", &bank_hold(8.0, ""));
    let p = prefix("killp");
    let (s, d) = (path.to_str().unwrap(), dir.to_str().unwrap());
    let out2 = dir.join("second");
    let controller = Proc::spawn(
        "gtm-controller",
        &["--scenario", s, "--prefix", &p, "--id", "21", "--reference-wait", "0", "--out", d],
    );
    let first = Proc::spawn("gtm-plant", &["--scenario", s, "--prefix", &p, "--mode", "realtime"]);
    std::thread::sleep(Duration::from_secs(3));
    first.signal(libc::SIGKILL);
    let _ = first.finish(Duration::from_secs(10));
    std::thread::sleep(Duration::from_secs(1));
    let second = Proc::spawn(
        "gtm-plant",
        &["--scenario", s, "--prefix", &p, "--mode", "realtime", "--out", out2.to_str().unwrap()],
    );
    let (status, stderr) = second.finish(Duration::from_secs(60));
    assert!(status.success(), "second gtm-plant: {status}: {stderr}");
    println!("{}", stderr.lines().find(|l| l.contains("stale")).unwrap_or("(no stale-resource message)"));
    assert!(stderr.contains("removed the stale resources"), "{stderr}");
    let summary = json(&out2.join("plant_summary.json"));
    assert_eq!(number(&summary, &["authority", "controller"]), 21.0, "the controller did not reconnect");
    let applied = number(&summary, &["commands_applied"]);
    println!("second plant: {applied} commands applied of {} steps", number(&summary, &["steps"]));
    assert!(applied > 0.9 * number(&summary, &["steps"]));
    let (status, stderr) = controller.finish(Duration::from_secs(30));
    assert!(status.success(), "gtm-controller: {status}: {stderr}");
    assert!(stderr.contains("a new plant started"), "{stderr}");
    assert_eq!(number(&json(&dir.join("controller_summary.json")), &["plant_restarts"]), 1.0);
}
