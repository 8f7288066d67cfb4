//! Real-time timing shared by the processes (docs/runtime.md §3): sleeping on an absolute
//! timer and deadline-aware waiting, the placement of the real-time threads on cores, the CPU
//! time of a process and its threads, and the host's own timing floor, a bare sleep loop
//! paced like the real-time processes, run beside a flight so that a deadline-miss figure can
//! be read against what the machine itself allows.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Sleeps until CLOCK_MONOTONIC reads `t_ns` (an absolute timer: no drift from the time the
/// call takes). Returns early on a signal, for the caller to check whether it must stop.
pub fn sleep_until_ns(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: a valid timespec; no remaining-time output is asked for (TIMER_ABSTIME).
    unsafe {
        libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut());
    }
}

/// Deadline-aware waiting: sleeps on an absolute timer until `lead_ns` before `deadline_ns`,
/// then polls with `poller` until CLOCK_MONOTONIC reaches the deadline, so that the caller
/// acts at its deadline although a wake from sleep comes late. While the poller backs off
/// (another task wants the core), it sleeps to the deadline itself. Returns how late the
/// sleep woke against the time it slept to, ns.
pub fn wait_until_ns(deadline_ns: u64, lead_ns: u64, poller: &mut Poller) -> u64 {
    let sleep = |t: u64| -> Result<(), std::convert::Infallible> {
        sleep_until_ns(t);
        Ok(())
    };
    match wait_until_ns_with(deadline_ns, lead_ns, poller, sleep) {
        Ok(late) => late,
        Err(never) => match never {},
    }
}

/// [`wait_until_ns`] with the caller's own way to pass the time until a CLOCK_MONOTONIC
/// reading (`sleep_until`, which must not return earlier unless it fails or a signal asks to
/// stop): the plant, for one, takes the commands that come while it waits.
pub fn wait_until_ns_with<E>(
    deadline_ns: u64,
    lead_ns: u64,
    poller: &mut Poller,
    mut sleep_until: impl FnMut(u64) -> Result<(), E>,
) -> Result<u64, E> {
    let lead = if poller.may_poll() { lead_ns } else { 0 };
    let wake_at = deadline_ns.saturating_sub(lead);
    let now = crate::monotonic_ns();
    if now < wake_at {
        sleep_until(wake_at)?;
    }
    let woke = crate::monotonic_ns();
    poller.start();
    while crate::monotonic_ns() < deadline_ns {
        if !poller.may_poll() {
            sleep_until(deadline_ns)?;
            break;
        }
        poller.pause();
    }
    Ok(woke.saturating_sub(wake_at.max(now)))
}

/// How a thread polls while it waits for a sample that is due soon, kept across its waits:
/// busy spinning, and backing off from polling altogether while other tasks keep taking its
/// core. Only a thread with a core of its own polls ([`Placement`]): two pollers on one core
/// hold it in turns of a scheduler tick (4 ms at 250 Hz).
///
/// It spins, never yields: under the fair scheduler (EEVDF) a yield hands the core to
/// whatever else is runnable there for that task's whole slice, and a kernel thread that runs
/// in bursts of milliseconds (a memory monitor, `kdamond`, every 0.5 s on a 2-core VM) then
/// holds it: 0.25–0.6 % of a real-time flight's deadlines were missed while its threads
/// yielded, 0.08–0.16 % once they spun.
///
/// Polling pays only on a core nobody else wants. On a loaded machine a poller exhausts its
/// share of the core and then waits out a competitor's slice, which costs more than a wake
/// from sleep: with a busy loop on each of 2 cores, a flight whose threads kept polling
/// missed 98 % of its deadlines. A gap of more than [`Poller::PREEMPTED_NS`] between two
/// polls shows that the thread lost its core; a second one within [`Poller::REPEATED_NS`]
/// shows that something keeps taking it, and the poller then tells its caller to block (on a
/// timer or an event, whose wake preempts the competitor) for a back-off: 0.1 s, doubled
/// (up to 3.2 s) when the preemptions resume right after it.
#[derive(Clone, Copy, Debug)]
pub struct Poller {
    last_ns: u64,
    last_preempted_ns: u64,
    quiet_until_ns: u64,
    back_off_ns: u64,
    back_offs: u64,
}

impl Poller {
    /// A gap between two polls longer than this is a preemption, ns.
    pub const PREEMPTED_NS: u64 = 50_000;
    /// Two preemptions this close start a back-off; one this soon after a back-off doubles
    /// the next, ns.
    pub const REPEATED_NS: u64 = 50_000_000;
    /// The first back-off, ns.
    pub const FIRST_BACK_OFF_NS: u64 = 100_000_000;
    /// The longest back-off, ns.
    pub const LONGEST_BACK_OFF_NS: u64 = 3_200_000_000;

    /// Busy polling with spin-loop hints, no system call.
    pub fn spinning() -> Self {
        Self { last_ns: 0, last_preempted_ns: 0, quiet_until_ns: 0, back_off_ns: 0, back_offs: 0 }
    }

    /// Whether the caller may poll now (false while backing off).
    pub fn may_poll(&self) -> bool {
        crate::monotonic_ns() >= self.quiet_until_ns
    }

    /// Starts a polling window (the time since the last poll is not a preemption).
    pub fn start(&mut self) {
        self.last_ns = crate::monotonic_ns();
    }

    /// One pause between two polls of a window opened by [`Self::start`].
    pub fn pause(&mut self) {
        let now = crate::monotonic_ns();
        if self.last_ns > 0 && now.saturating_sub(self.last_ns) > Self::PREEMPTED_NS {
            self.preempted(now);
        }
        for _ in 0..32 {
            std::hint::spin_loop();
        }
        self.last_ns = crate::monotonic_ns();
    }

    fn preempted(&mut self, now: u64) {
        if self.last_preempted_ns > 0 && now - self.last_preempted_ns < Self::REPEATED_NS {
            let resumed = self.quiet_until_ns > 0 && now < self.quiet_until_ns + Self::REPEATED_NS;
            self.back_off_ns = if resumed {
                (2 * self.back_off_ns).min(Self::LONGEST_BACK_OFF_NS)
            } else {
                Self::FIRST_BACK_OFF_NS
            };
            self.quiet_until_ns = now + self.back_off_ns;
            self.back_offs += 1;
        }
        self.last_preempted_ns = now;
    }

    /// Back-offs so far: the times the thread was found preempted repeatedly while it polled.
    pub fn back_offs(&self) -> u64 {
        self.back_offs
    }
}

/// The cores a real-time flight's threads run on, out of `cores`: the plant's main loop on
/// the first, the controller on the second, and the plant's elastic thread on a core of its
/// own when there are three or more (the last), otherwise beside the controller. Two threads
/// that poll around the same deadline must not share a core: the scheduler put the plant and
/// an unpinned controller on one core of two, each then seeing the other's sample only when
/// it yielded (round trip p50 48 µs against 10 µs pinned, on a 2-core VM). Beside the
/// controller the elastic thread does not poll; its job comes right after the controller's
/// answer, when the controller has its core to give. Beside the plant's main thread, which
/// hands it the job and later waits for it, the two took turns only when the main thread
/// blocked (step compute p50 90 → 160 µs), and with a busy loop on that core the elastic
/// thread waited 0.9 ms for its turn on average.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Placement {
    /// The plant's main (stepping) thread.
    pub plant: usize,
    /// The controller process.
    pub controller: usize,
    /// The plant's elastic thread.
    pub elastic: usize,
}

impl Placement {
    /// The placement on the cores this process may run on (its affinity when it started:
    /// call before pinning any thread).
    pub fn on_this_machine() -> Self {
        Self::among(&allowed_cores())
    }

    /// The placement among `cores` (core numbers, ascending; all threads on core 0 when empty).
    pub fn among(cores: &[usize]) -> Self {
        let pick = |i: usize| cores.get(i.min(cores.len().saturating_sub(1))).copied().unwrap_or(0);
        let elastic = if cores.len() >= 3 { pick(cores.len() - 1) } else { pick(1) };
        Self { plant: pick(0), controller: pick(1), elastic }
    }

    /// Whether the elastic thread has a core of its own.
    pub fn elastic_alone(&self) -> bool {
        self.elastic != self.plant && self.elastic != self.controller
    }
}

/// The machine's online cores.
pub fn online_cores() -> usize {
    // SAFETY: sysconf has no preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    usize::try_from(n).unwrap_or(1).max(1)
}

/// The cores the calling thread may run on, ascending (a container's cpuset, `taskset`); every
/// online core when the affinity cannot be read. Not `available_parallelism`, which counts
/// them only.
pub fn allowed_cores() -> Vec<usize> {
    // SAFETY: an all-zero cpu_set_t is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: pid 0 is the calling thread; `set` is a valid cpu_set_t of the given size.
    let read = unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) } == 0;
    let cores: Vec<usize> = if read {
        // SAFETY: every index is below CPU_SETSIZE.
        (0..libc::CPU_SETSIZE as usize).filter(|&c| unsafe { libc::CPU_ISSET(c, &set) }).collect()
    } else {
        Vec::new()
    };
    if cores.is_empty() {
        (0..online_cores()).collect()
    } else {
        cores
    }
}

/// Runs the calling thread on `cores` only (threads it spawns afterwards inherit them): one
/// core to pin it, what [`allowed_cores`] returned earlier to let it go again. The error says
/// why it was refused.
pub fn pin_to_cores(cores: &[usize]) -> Result<(), String> {
    let limit = libc::CPU_SETSIZE as usize;
    if let Some(k) = cores.iter().find(|&&k| k >= limit) {
        return Err(format!("core {k}: beyond the {limit} cores a cpu set holds"));
    }
    if cores.is_empty() {
        return Err("no core given".into());
    }
    // SAFETY: an all-zero cpu_set_t is the empty set; every index is below CPU_SETSIZE
    // (checked above).
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &k in cores {
        // SAFETY: `k` is below CPU_SETSIZE.
        unsafe { libc::CPU_SET(k, &mut set) };
    }
    // SAFETY: pid 0 is the calling thread; `set` is a valid cpu_set_t of the given size.
    if unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) } != 0 {
        return Err(format!("cores {cores:?}: {}", std::io::Error::last_os_error()));
    }
    Ok(())
}

/// The time slice the real-time threads ask the fair scheduler for: its minimum, 0.1 ms.
pub const SHORT_SLICE_NS: u64 = 100_000;

/// The timer slack of the real-time threads, ns (Linux's default is 50 µs).
pub const TIMER_SLACK_NS: u64 = 1_000;

/// The kernel's `struct sched_attr` (include/uapi/linux/sched/types.h, first version).
#[repr(C)]
struct SchedAttr {
    size: u32,
    sched_policy: u32,
    sched_flags: u64,
    sched_nice: i32,
    sched_priority: u32,
    sched_runtime: u64,
    sched_deadline: u64,
    sched_period: u64,
    sched_util_min: u32,
    sched_util_max: u32,
}

/// Asks the kernel to time the calling thread closely, without privileges:
///
/// - a timer slack of [`TIMER_SLACK_NS`]: a timed sleep then ends within microseconds of
///   its time, instead of up to 50 µs after it (wake lateness p50 65 → 24 µs measured);
/// - under the fair scheduler (EEVDF, Linux 6.12 and later), a time slice of
///   [`SHORT_SLICE_NS`]: a thread with a shorter slice than the task running on its core
///   preempts that task when it wakes, instead of waiting up to the end of the task's slice
///   (milliseconds). A thread under SCHED_FIFO keeps its policy; older kernels ignore the slice.
pub fn prefer_low_latency() -> Result<(), String> {
    // SAFETY: PR_SET_TIMERSLACK takes the calling thread's slack in ns.
    if unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, TIMER_SLACK_NS as libc::c_ulong) } != 0 {
        return Err(format!("timer slack refused: {}", std::io::Error::last_os_error()));
    }
    // SAFETY: pid 0 is the calling thread.
    if unsafe { libc::sched_getscheduler(0) } != libc::SCHED_OTHER {
        return Ok(());
    }
    // SAFETY: getpriority has no preconditions (nice 0 is also its error value).
    let nice = unsafe { libc::getpriority(libc::PRIO_PROCESS, 0) };
    let attr = SchedAttr {
        size: std::mem::size_of::<SchedAttr>() as u32,
        sched_policy: libc::SCHED_OTHER as u32,
        sched_flags: 0,
        sched_nice: nice,
        sched_priority: 0,
        sched_runtime: SHORT_SLICE_NS,
        sched_deadline: 0,
        sched_period: 0,
        sched_util_min: 0,
        sched_util_max: 0,
    };
    // SAFETY: pid 0 is the calling thread; `attr` is a valid sched_attr of the size it states.
    let r = unsafe { libc::syscall(libc::SYS_sched_setattr, 0, &attr as *const SchedAttr, 0u32) };
    if r != 0 {
        return Err(format!("a time slice of 0.1 ms refused: {}", std::io::Error::last_os_error()));
    }
    Ok(())
}

/// CPU time of this process and of each of its threads, s (from getrusage and
/// /proc/self/task; the threads' to the kernel's clock tick, 10 ms).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CpuUsage {
    /// User and system time of the process.
    pub process_s: f64,
    /// (thread name, user and system time) of each live thread.
    pub threads: Vec<(String, f64)>,
}

/// A process's CPU time against the wall time it ran, for its summary.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CpuShare {
    /// User and system time, s.
    pub process_s: f64,
    /// Wall time the process ran, s.
    pub wall_s: f64,
    /// `process_s` / `wall_s`: the share of one core.
    pub share: f64,
    /// Each thread's CPU time, s, and share of one core, by thread name.
    pub threads: std::collections::BTreeMap<String, ThreadShare>,
}

/// One thread's CPU time.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThreadShare {
    /// User and system time, s.
    pub cpu_s: f64,
    /// Its share of one core over the process's wall time.
    pub share: f64,
}

impl CpuUsage {
    /// The shares of one core over `wall_s` (threads of one name added).
    pub fn share(&self, wall_s: f64) -> CpuShare {
        let of = |s: f64| if wall_s > 0.0 { s / wall_s } else { 0.0 };
        let mut threads = std::collections::BTreeMap::<String, ThreadShare>::new();
        for (name, s) in &self.threads {
            let t = threads.entry(name.clone()).or_default();
            t.cpu_s += s;
            t.share = of(t.cpu_s);
        }
        CpuShare { process_s: self.process_s, wall_s, share: of(self.process_s), threads }
    }
}

/// The CPU time used so far by this process and its threads.
pub fn cpu_usage() -> CpuUsage {
    let mut usage = CpuUsage::default();
    let mut ru = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: RUSAGE_SELF with a writable rusage.
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, ru.as_mut_ptr()) } == 0 {
        // SAFETY: getrusage succeeded and filled it.
        let ru = unsafe { ru.assume_init() };
        let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        usage.process_s = seconds(ru.ru_utime) + seconds(ru.ru_stime);
    }
    // SAFETY: sysconf has no preconditions.
    let ticks = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    if let Ok(tasks) = std::fs::read_dir("/proc/self/task") {
        for task in tasks.flatten() {
            let Ok(stat) = std::fs::read_to_string(task.path().join("stat")) else { continue };
            // pid (comm) state … utime stime: fields 14 and 15, after the parenthesized name.
            let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else { continue };
            let name = stat[open + 1..close].to_string();
            let fields: Vec<&str> = stat[close + 1..].split_whitespace().collect();
            let tick = |i: usize| fields.get(i).and_then(|f| f.parse::<f64>().ok()).unwrap_or(0.0);
            usage.threads.push((name, (tick(11) + tick(12)) / ticks));
        }
    }
    usage
}

/// Time the hypervisor ran something else while this machine's virtual CPUs wanted to run
/// ("steal", the eighth figure of /proc/stat's `cpu` line), summed over the CPUs since boot, s;
/// `None` where the kernel does not report it. On a shared virtual machine it is the part of
/// a latency tail that nothing inside the machine can remove: read two figures around a
/// measurement and divide by its wall time and the CPUs ([`steal_share`]).
pub fn host_steal_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let line = stat.lines().find(|l| l.starts_with("cpu "))?;
    let steal: f64 = line.split_whitespace().nth(8)?.parse().ok()?;
    // SAFETY: sysconf has no preconditions.
    let ticks = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    Some(steal / ticks)
}

/// The share of the machine's CPU time stolen by the hypervisor between two [`host_steal_s`]
/// readings `wall_s` apart (0 to 1; `None` when either reading is missing).
pub fn steal_share(before: Option<f64>, after: Option<f64>, wall_s: f64) -> Option<f64> {
    let stolen = after? - before?;
    (wall_s > 0.0).then(|| (stolen / (wall_s * online_cores() as f64)).clamp(0.0, 1.0))
}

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
    /// The share of the machine's CPU time the hypervisor stole while the loop ran
    /// ([`steal_share`]); `None` where the kernel does not report it.
    pub steal_share: Option<f64>,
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
    let (start, period_ns) = (crate::monotonic_ns(), period.as_nanos() as u64);
    let steal_before = host_steal_s();
    let mut report = SleepLoopReport::default();
    for k in 1..=periods {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let deadline = start + k * period_ns;
        sleep_until_ns(deadline);
        let late = crate::monotonic_ns().saturating_sub(deadline);
        report.periods += 1;
        report.misses += u64::from(late > period_ns / 2);
        histogram[((late / 1000) as usize).min(BUCKETS_US)] += 1;
    }
    report.lateness_us = [0.5, 0.99, 0.999].map(|q| quantile_us(&histogram, report.periods, q));
    let wall_s = crate::monotonic_ns().saturating_sub(start) as f64 * 1e-9;
    report.steal_share = steal_share(steal_before, host_steal_s(), wall_s);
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
    fn low_latency_sets_the_timer_slack_and_keeps_the_policy_of_the_thread_only() {
        // SAFETY (both closures): prctl and sched_getscheduler on the calling thread.
        let slack = || unsafe { libc::prctl(libc::PR_GET_TIMERSLACK) } as u64;
        let policy = || unsafe { libc::sched_getscheduler(0) };
        let before = slack();
        let (inside, policy_inside) = std::thread::spawn(move || {
            prefer_low_latency().expect("no privilege needed");
            (slack(), policy())
        })
        .join()
        .unwrap();
        assert_eq!(inside, TIMER_SLACK_NS);
        assert_eq!(policy_inside, libc::SCHED_OTHER);
        assert_eq!(slack(), before, "another thread's slack changed");
    }

    #[test]
    fn steal_is_read_from_the_kernel_and_shared_over_the_cpus() {
        let now = host_steal_s().expect("Linux reports steal time in /proc/stat");
        assert!(now >= 0.0);
        let cpus = online_cores() as f64;
        let share = steal_share(Some(2.0), Some(2.0 + 0.5 * cpus), 10.0).unwrap();
        assert!((share - 0.05).abs() < 1e-12, "{share}");
        assert_eq!(steal_share(None, Some(1.0), 1.0), None);
        assert_eq!(steal_share(Some(1.0), Some(2.0), 0.0), None);
    }

    #[test]
    fn waits_until_its_deadline_and_no_longer_than_a_loose_bound() {
        let deadline = crate::monotonic_ns() + 3_000_000;
        wait_until_ns(deadline, 200_000, &mut Poller::spinning());
        let now = crate::monotonic_ns();
        assert!(now >= deadline, "woke {} ns early", deadline - now);
        assert!(now - deadline < 50_000_000, "woke {} ns late", now - deadline);
    }

    #[test]
    fn cpu_usage_counts_this_process_and_its_threads() {
        let start = std::time::Instant::now();
        let mut x = 0u64;
        while start.elapsed() < Duration::from_millis(30) {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
        }
        let u = cpu_usage();
        assert!(x != 1 && u.process_s > 0.0 && !u.threads.is_empty(), "{u:?}");
    }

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
    fn placement_puts_the_plant_and_the_controller_apart_and_the_elastic_thread_alone_when_it_can() {
        assert_eq!(Placement::among(&[0, 1]), Placement { plant: 0, controller: 1, elastic: 1 });
        assert!(!Placement::among(&[0, 1]).elastic_alone());
        assert_eq!(Placement::among(&[2, 3, 5, 7]), Placement { plant: 2, controller: 3, elastic: 7 });
        assert!(Placement::among(&[2, 3, 5, 7]).elastic_alone());
        assert_eq!(Placement::among(&[4]), Placement { plant: 4, controller: 4, elastic: 4 });
        assert_eq!(Placement::among(&[]), Placement { plant: 0, controller: 0, elastic: 0 });
    }

    #[test]
    fn a_pinned_thread_runs_on_its_core_and_on_its_former_cores_again() {
        std::thread::spawn(|| {
            let allowed = allowed_cores();
            let last = *allowed.last().expect("at least one core");
            pin_to_cores(&[last]).expect("pin to an allowed core");
            assert_eq!(allowed_cores(), vec![last]);
            pin_to_cores(&allowed).expect("unpin");
            assert_eq!(allowed_cores(), allowed);
            assert!(pin_to_cores(&[1 << 20]).unwrap_err().contains("beyond"));
            assert!(pin_to_cores(&[]).unwrap_err().contains("no core"));
        })
        .join()
        .expect("the pinned thread");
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
