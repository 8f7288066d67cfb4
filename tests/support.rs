//! What the cross-process tests share: the workspace's process binaries, a unique iceoryx2
//! domain per test, scenario files, and children that are always killed and reaped.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

use schemas::services;
use schemas::wire::{plant_flags, PlantState};

/// The directory the workspace's binaries are built in (target/<profile>/), the parent of the
/// running test or bench executable's `deps/`.
pub fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    exe.parent().and_then(Path::parent).expect("target/<profile>/deps").to_path_buf()
}

/// A binary of the workspace, built beside the test executable (target/<profile>/).
pub fn bin(name: &str) -> PathBuf {
    let path = profile_dir().join(name);
    assert!(
        path.is_file(),
        "{} is missing: run the tests with `cargo test --release --workspace`",
        path.display()
    );
    path
}

/// A domain prefix unique to this test process and test.
pub fn prefix(test: &str) -> String {
    let p = format!("t{}_{test}", std::process::id());
    p.chars().take(32).collect()
}

/// A fresh directory under the target directory for a test's files.
pub fn scratch_dir(test: &str) -> PathBuf {
    let dir = profile_dir().join("system-tests").join(prefix(test));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch directory");
    dir
}

/// Writes a scenario file and returns its path.
pub fn scenario(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("scenario file");
    path
}

/// A scenario of `duration` s at 1 kHz with a 0.5° elevator doublet injected at the surface
/// (so the loop has something to reject).
pub fn doublet_scenario(duration: f64) -> String {
    format!(
        r#"name = "closed-loop test"
duration_s = {duration}
[model]
n = 5
[output]
log_rate_hz = 100.0
[plant]
lockstep_timeout_s = 30.0
{ELEVATOR_DOUBLET}"#
    )
}

/// The 0.5° elevator doublet from 0.5 s to 1.5 s that the closed-loop scenarios fly (a
/// scenario's last table).
pub const ELEVATOR_DOUBLET: &str = r#"[[input]]
control = "elevator"
shape = "doublet"
start_s = 0.5
duration_s = 1.0
amplitude = 0.008726646
"#;

/// A child process, killed and reaped when dropped.
pub struct Proc {
    /// Name for messages.
    pub name: String,
    child: Option<Child>,
}

impl Proc {
    /// Spawns `bin(name)` with `args`, stderr captured.
    pub fn spawn(name: &str, args: &[&str]) -> Self {
        let child = Command::new(bin(name))
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("spawn {name}: {e}"));
        Self { name: name.to_string(), child: Some(child) }
    }

    /// Sends `signal` to the process.
    pub fn signal(&self, signal: i32) {
        if let Some(c) = &self.child {
            // SAFETY: a signal to our own, not yet reaped, child.
            unsafe { libc::kill(c.id() as i32, signal) };
        }
    }

    /// Waits up to `timeout` for the exit; kills it after that. Returns the status and stderr.
    pub fn finish(mut self, timeout: Duration) -> (ExitStatus, String) {
        let mut child = self.child.take().expect("child");
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if child.try_wait().ok().flatten().is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = child.kill();
        let Output { status, stderr, .. } = child.wait_with_output().expect("wait");
        (status, String::from_utf8_lossy(&stderr).into_owned())
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Reads a JSON file. A process's summary (`plant_summary.json`, `controller_summary.json`,
/// `bridge_summary.json`) must also read as its type in `schemas::summary`, as `gtm fly` and
/// `gtm compare` read it; the tests then look at it by key.
pub fn json(path: &Path) -> serde_json::Value {
    use schemas::summary::{read, BridgeSummary, ControllerSummary, PlantSummary};
    let typed = match path.file_name().and_then(|n| n.to_str()) {
        Some("plant_summary.json") => read::<PlantSummary>(path).map(drop),
        Some("controller_summary.json") => read::<ControllerSummary>(path).map(drop),
        Some("bridge_summary.json") => read::<BridgeSummary>(path).map(drop),
        _ => Ok(()),
    };
    if let Err(e) = typed {
        panic!("the summary does not read as its type: {e}");
    }
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A number in a JSON document by path.
pub fn number(v: &serde_json::Value, path: &[&str]) -> f64 {
    path.iter().fold(v, |v, k| &v[*k]).as_f64().unwrap_or_else(|| panic!("no number at {path:?} in {v}"))
}

/// Serializes the tests of one test binary that run processes: on two cores, a real-time
/// loop next to another test's processes would measure the contention, not the loop.
pub fn exclusive() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// What this machine itself allows at 1 kHz: a plain loop sleeping to absolute deadlines for
/// `periods` periods, a period missed when the wake-up is more than half a period late. Real-time bounds are stated against it, so that a noisy host (a VM whose
/// vCPUs stall for tens of milliseconds) is told apart from a slow plant.
pub fn bare_loop(periods: u32) -> schemas::timing::SleepLoopReport {
    let never = std::sync::atomic::AtomicBool::new(false);
    schemas::timing::bare_sleep_loop(Duration::from_millis(1), u64::from(periods), &never)
}

/// The columns `names` of a CSV file.
pub fn csv_columns(path: &Path, names: &[&str]) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).expect("log");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let index: Vec<usize> = names
        .iter()
        .map(|n| header.iter().position(|h| h == n).unwrap_or_else(|| panic!("no column {n}")))
        .collect();
    let mut out = vec![Vec::new(); names.len()];
    for line in lines {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().expect("number")).collect();
        for (k, &i) in index.iter().enumerate() {
            out[k].push(v[i]);
        }
    }
    out
}

/// Watches the plant's state samples in domain `p` from the test process.
pub struct Watch {
    states: services::Receiver<PlantState>,
    _node: iceoryx2::prelude::Node<services::Ipc>,
}

impl Watch {
    /// A watcher in domain `p`, its node named `name`.
    pub fn new(p: &str, name: &str) -> Self {
        let node = services::node(p, name).expect("node");
        let states = services::plant_state_receiver(&node, false).expect("state receiver");
        Self { states, _node: node }
    }

    /// The newest state within `wait`.
    pub fn newest(&self, wait: Duration) -> Option<PlantState> {
        let give_up = Instant::now() + wait;
        loop {
            self.states.refresh();
            let mut newest = None;
            while let Ok(Some(s)) = self.states.try_receive() {
                newest = Some(s);
            }
            if newest.is_some() || Instant::now() > give_up {
                return newest;
            }
            std::thread::sleep(Duration::from_micros(500));
        }
    }

    /// Waits (up to 60 s) for the flight to reach `t` s of simulated time; returns that state.
    pub fn until(&self, t: f64) -> PlantState {
        let give_up = Instant::now() + Duration::from_secs(60);
        loop {
            if let Some(s) = self.newest(Duration::from_millis(100)).filter(|s| s.header.sim_time_s >= t) {
                return s;
            }
            assert!(Instant::now() < give_up, "the flight did not reach t = {t} s");
        }
    }

    /// How long until a controller other than `old` holds authority without FAILSAFE.
    pub fn new_holder(&self, old: u32, within: Duration) -> Option<(Duration, PlantState)> {
        let since = Instant::now();
        while since.elapsed() < within {
            if let Some(s) = self.newest(Duration::from_millis(50)) {
                if s.authority_controller != old
                    && s.authority_controller != 0
                    && s.flags & plant_flags::FAILSAFE == 0
                {
                    return Some((since.elapsed(), s));
                }
            }
        }
        None
    }
}

/// A log's `time_s` column has a row every millisecond, without a gap.
pub fn assert_rows_1ms_apart(time: &[f64]) {
    assert!(time.windows(2).all(|w| ((w[1] - w[0]) - 1e-3).abs() < 1e-9), "a gap in the log");
}

/// The FMU's shared library as cargo left it (uplifted beside the binaries, or in deps/).
pub fn fmu_library() -> PathBuf {
    let dir = profile_dir();
    [dir.join("libgtm_fmu.so"), dir.join("deps/libgtm_fmu.so")]
        .into_iter()
        .find(|p| p.is_file())
        .expect("libgtm_fmu.so: run the tests with `cargo test --release --workspace`")
}

/// Packs the FMU of FMI `version` ("2" or "3") into `dir` with `gtm fmu`.
pub fn pack_fmu(dir: &Path, version: &str) -> PathBuf {
    let fmu = dir.join(format!("gtm_fmi{version}.fmu"));
    let lib = fmu_library();
    let args = ["fmu", "--fmi", version, "--out", fmu.to_str().unwrap(), "--library", lib.to_str().unwrap()];
    let (status, stderr) = Proc::spawn("gtm", &args).finish(Duration::from_secs(60));
    assert!(status.success(), "gtm fmu: {status}: {stderr}");
    fmu
}

/// Runs a tool outside the workspace (`args[0]`, e.g. python3) to its end; it must succeed.
/// Its stdout is printed.
pub fn run_tool(what: &str, args: &[&str]) {
    let out = Command::new(args[0]).args(&args[1..]).output().unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(
        out.status.success(),
        "{what}: {}\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    print!("{}", String::from_utf8_lossy(&out.stdout));
}

/// The process ids whose command line runs `exe` in domain `prefix`.
pub fn pids_of(exe: &str, prefix: &str) -> Vec<i32> {
    let mut pids = Vec::new();
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else { continue };
        let Ok(raw) = std::fs::read(entry.path().join("cmdline")) else { continue };
        let args: Vec<String> =
            raw.split(|b| *b == 0).map(|a| String::from_utf8_lossy(a).into_owned()).collect();
        let runs = args.first().is_some_and(|a| Path::new(a).file_name().is_some_and(|f| f == exe));
        if runs && args.iter().any(|a| a == prefix) {
            pids.push(pid);
        }
    }
    pids
}

/// The one process running `exe` in domain `prefix`, within 10 s.
pub fn pid_of(exe: &str, prefix: &str) -> i32 {
    let give_up = Instant::now() + Duration::from_secs(10);
    loop {
        match pids_of(exe, prefix)[..] {
            [pid] => return pid,
            _ if Instant::now() > give_up => panic!("no single {exe} in domain {prefix}"),
            _ => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// Sends `signal` to process `pid` of the test's own flight.
pub fn signal(pid: i32, signal: i32) {
    // SAFETY: a signal to a process of this test's own flight.
    assert_eq!(unsafe { libc::kill(pid, signal) }, 0, "kill {pid}");
}

/// Nothing of domain `prefix` is left running or in /dev/shm.
pub fn assert_domain_gone(prefix: &str) {
    for exe in ["gtm-plant", "gtm-controller", "gtm-bridge", "gtm-gateway"] {
        assert!(pids_of(exe, prefix).is_empty(), "{exe} of {prefix} still running");
    }
    let left: Vec<String> = std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&format!("{prefix}_")))
        .collect();
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
}
