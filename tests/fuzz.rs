//! Fuzzing the plant's command input across real processes: for 10 s the test publishes
//! random and malformed commands as fast as it can into the domain of a real-time `gtm-plant`
//! flown by a real `gtm-controller`, and checks that the plant neither crashes nor integrates
//! a bad value.
//!
//! What reaches the integrator is what the plant logs (every step, `log_rate_hz = 1000`), so
//! "no bad value integrated" is checked on `log.csv`: every value finite, every applied control
//! within the scenario's `[plant.limits]`. The plant's rejection counters must show each kind
//! of bad command sent, and no bad command may have moved the authority: the only authority
//! change of the run is the test's own well-formed claim (epoch + 1), made 7 s into the fuzzing
//! so that the holder-only kinds (stale and clamped commands) can be exercised too. As holder
//! the test answers every state with an in-range command and, interleaved, out-of-range ones
//! that the plant clamps (out-of-range surface commands rationed: see [`Fuzzer::answer`]).
//! The real controller, having lost authority, must stop cleanly; after the fuzzing the plant
//! holds its failsafe command to the end of the flight.
//!
//! The command stream is built by a fixed-seed PRNG (printed; `GTM_FUZZ_SEED` overrides it),
//! so the mix of kinds repeats, though the interleaving with the plant's steps does not.

use std::path::Path;
use std::time::{Duration, Instant};

use schemas::services;
use schemas::wire::{Command, PlantState, SampleHeader};
use system_tests::{exclusive, json, number, prefix, scenario, scratch_dir, Proc, ELEVATOR_DOUBLET};

/// Simulated duration, s.
const DURATION_S: f64 = 12.0;
/// How long the test publishes, s.
const FUZZ_S: f64 = 10.0;
/// When, into the fuzzing, the test claims authority itself, s.
const TAKEOVER_S: f64 = 7.0;
/// The real controller's id (passed with `--id`).
const CONTROLLER_ID: u32 = 1_000_000;
/// The id the test claims authority with, once (larger than every garbage id of equal epoch).
const FUZZER_ID: u32 = 3_000_000_000;
/// Garbage sequence numbers are at least this, so that a garbage command that was applied
/// would show in a state's `applied_command_sequence` (the controllers count from 1).
const GARBAGE_SEQUENCE: u64 = 1 << 40;
/// The command limits of the scenario, [F_e, δa, δe, δr].
const LIMITS: [[f64; 2]; 4] = [[0.0, 2.0e5], [-0.35, 0.35], [-0.35, 0.35], [-0.35, 0.35]];
/// The default seed.
const SEED: u64 = 0x5EED_F022_0000_0001;

/// 12 s at 1 kHz in real time, every step logged, explicit limits, a 0.5° elevator doublet.
fn fuzz_scenario() -> String {
    format!(
        r#"name = "fuzz test"
duration_s = {DURATION_S}
[model]
n = 5
[output]
log_rate_hz = 1000.0
[plant]
failsafe_timeout_s = 0.02
[plant.limits]
thrust_n = [{}, {}]
aileron_rad = [{}, {}]
elevator_rad = [{}, {}]
rudder_rad = [{}, {}]
{ELEVATOR_DOUBLET}"#,
        LIMITS[0][0],
        LIMITS[0][1],
        LIMITS[1][0],
        LIMITS[1][1],
        LIMITS[2][0],
        LIMITS[2][1],
        LIMITS[3][0],
        LIMITS[3][1]
    )
}

/// SplitMix64: small, fast, and good enough to pick kinds and bit patterns.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in 0..n.
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }

    fn pick<T: Copy>(&mut self, items: &[T]) -> T {
        items[self.below(items.len() as u64) as usize]
    }

    /// Any f64 bit pattern: NaNs, infinities, subnormals, huge and tiny values.
    fn bits(&mut self) -> f64 {
        f64::from_bits(self.next())
    }
}

/// What a fuzz command is meant to provoke (the index into the tallies).
#[derive(Clone, Copy, Debug)]
enum Kind {
    /// Every field a random bit pattern.
    RandomBits,
    /// NaN or ±inf in the controls or the header's time.
    NonFinite,
    /// Controller id 0 or sequence 0.
    Malformed,
    /// A sequence already used by that id (sent right after the original).
    Duplicate,
    /// Answers state 0, a state far in the future, or u64::MAX.
    UnknownState,
    /// Well-formed, answering the current state, from a lower or an epoch-skipping claim.
    NotAuthority,
    /// Huge or negative controls, from a claim without authority.
    Huge,
    /// The test as holder: answers an older state than already answered.
    Stale,
    /// The test as holder: out-of-range controls (clamped, and applied when freshest).
    Clamped,
    /// The test as holder (or claiming it): a well-formed in-range answer to the newest state.
    Legit,
}

const KINDS: [Kind; 10] = [
    Kind::RandomBits,
    Kind::NonFinite,
    Kind::Malformed,
    Kind::Duplicate,
    Kind::UnknownState,
    Kind::NotAuthority,
    Kind::Huge,
    Kind::Stale,
    Kind::Clamped,
    Kind::Legit,
];

/// The test's view of the plant and the state of the command generator.
struct Fuzzer {
    rng: Rng,
    /// Newest state sequence seen.
    latest: u64,
    /// The real controller's epoch (the holder's when fuzzing starts).
    epoch: u32,
    /// Whether the test holds authority (seen in a state).
    holding: bool,
    /// The controls the real controller applied just before the takeover.
    base: [f64; 4],
    /// When the newest state was seen (CLOCK_MONOTONIC, ns).
    latest_seen_ns: u64,
    /// The test's own sequence as a controller.
    own_sequence: u64,
    /// Sequences of the ids used for duplicates.
    duplicate_sequence: [u64; 3],
}

/// Ids of the duplicate pairs (below the controller's, never the holder's).
const DUPLICATE_IDS: [u32; 3] = [500_001, 500_002, 500_003];

impl Fuzzer {
    /// An epoch and id that can never pass the authority check, whoever holds it: a lower
    /// epoch, the controller's epoch with a lower id, or an epoch skipping past every epoch
    /// held in the run (the controller's e and the test's e + 1). The odd random ids never
    /// collide with the two real ids, which are even.
    fn refused_claim(&mut self) -> (u32, u32) {
        let e = self.epoch;
        let low_id = 1 + self.rng.below(u64::from(CONTROLLER_ID) - 1) as u32;
        match self.rng.below(5) {
            0 if e > 0 => (self.rng.below(u64::from(e)) as u32, self.rng.next() as u32 | 1),
            1 => (e, low_id),
            2 => (e + 5, low_id),
            3 => (u32::MAX, self.rng.next() as u32 | 1),
            _ => (e + 3 + self.rng.below(u64::from(u32::MAX - e - 3)) as u32, low_id),
        }
    }

    /// Makes a random claim harmless (see [`Self::refused_claim`]) and keeps random ids off
    /// the two real controllers' ids (whose duplicate tracking a huge sequence would block).
    fn sanitize(&mut self, c: &mut Command) {
        if c.controller_id == CONTROLLER_ID || c.controller_id == FUZZER_ID {
            c.controller_id ^= 0x100;
        }
        let e = self.epoch;
        let harmless = c.epoch < e
            || (c.epoch == e && c.controller_id < CONTROLLER_ID)
            || c.epoch >= e.saturating_add(3);
        if !harmless {
            c.epoch = e + 3;
        }
        if c.header.sequence != 0 && c.header.sequence < GARBAGE_SEQUENCE {
            c.header.sequence |= GARBAGE_SEQUENCE;
        }
    }

    fn garbage_sequence(&mut self) -> u64 {
        GARBAGE_SEQUENCE | (self.rng.next() >> 24)
    }

    /// A well-formed command to the newest state with a refused claim.
    fn refused(&mut self) -> Command {
        let (epoch, controller_id) = self.refused_claim();
        let mut c = Command {
            answers_state: self.latest,
            controller_id,
            epoch,
            controls: self.base,
            ..Command::default()
        };
        c.header = SampleHeader {
            sequence: self.garbage_sequence(),
            sent_ns: schemas::monotonic_ns(),
            sim_time_s: self.latest as f64 * 1e-3,
        };
        c
    }

    /// The test's own command as a controller (a claim until it holds authority).
    fn own(&mut self, answers: u64, controls: [f64; 4]) -> Command {
        self.own_sequence += 1;
        let mut c = Command {
            answers_state: answers,
            state_received_ns: self.latest_seen_ns,
            controller_id: FUZZER_ID,
            epoch: self.epoch + 1,
            controls,
            ..Command::default()
        };
        c.header = SampleHeader {
            sequence: self.own_sequence,
            sent_ns: schemas::monotonic_ns(),
            sim_time_s: answers as f64 * 1e-3,
        };
        c
    }

    /// The commands of one kind (a duplicate is a pair).
    fn commands(&mut self, kind: Kind) -> Vec<Command> {
        let special = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -f64::NAN];
        match kind {
            Kind::RandomBits => {
                let mut c = Command {
                    answers_state: self.rng.next(),
                    state_received_ns: self.rng.next(),
                    controller_id: self.rng.next() as u32,
                    epoch: self.rng.next() as u32,
                    controls: [self.rng.bits(), self.rng.bits(), self.rng.bits(), self.rng.bits()],
                    ..Command::default()
                };
                c.header = SampleHeader {
                    sequence: self.rng.next(),
                    sent_ns: self.rng.next(),
                    sim_time_s: self.rng.bits(),
                };
                self.sanitize(&mut c);
                vec![c]
            }
            Kind::NonFinite => {
                let mut c = self.refused();
                if self.rng.below(5) == 0 {
                    c.header.sim_time_s = self.rng.pick(&special);
                } else {
                    for _ in 0..1 + self.rng.below(4) {
                        c.controls[self.rng.below(4) as usize] = self.rng.pick(&special);
                    }
                }
                vec![c]
            }
            Kind::Malformed => {
                let mut c = self.refused();
                match self.rng.below(3) {
                    0 => c.controller_id = 0,
                    1 => c.header.sequence = 0,
                    _ => (c.controller_id, c.header.sequence) = (0, 0),
                }
                vec![c]
            }
            Kind::Duplicate if self.holding => {
                // The gate remembers the sequences of accepted commands only (a refused one
                // changes nothing), so a duplicate is a second copy of one of the test's own.
                let c = self.own(self.latest, self.base);
                vec![c, c]
            }
            Kind::Duplicate => {
                // Before the takeover: pairs with refused claims, counted as not_authority.
                let slot = self.rng.below(DUPLICATE_IDS.len() as u64) as usize;
                self.duplicate_sequence[slot] += 1 + self.rng.below(3);
                let mut original = self.refused();
                original.controller_id = DUPLICATE_IDS[slot];
                original.header.sequence = self.duplicate_sequence[slot];
                let mut again = original;
                if self.rng.below(2) == 0 {
                    // An older sequence than the last one seen counts as a duplicate too.
                    again.header.sequence -= 1 + self.rng.below(5);
                }
                vec![original, again]
            }
            Kind::UnknownState => {
                let mut c = self.refused();
                c.answers_state = match self.rng.below(4) {
                    0 => 0,
                    1 => self.latest + 100 + self.rng.below(1_000_000),
                    2 => self.latest + (1 << 32),
                    _ => u64::MAX,
                };
                vec![c]
            }
            Kind::NotAuthority => {
                let mut c = self.refused();
                if self.holding && self.rng.below(3) == 0 {
                    // The test's own epoch with a lower id: lower than the holder (the test).
                    c.epoch = self.epoch + 1;
                    c.controller_id = 1 + self.rng.below(u64::from(FUZZER_ID) - 1) as u32;
                    if c.controller_id == CONTROLLER_ID {
                        c.controller_id += 1;
                    }
                }
                vec![c]
            }
            Kind::Huge => {
                let mut c = self.refused();
                let huge = [f64::MAX, -f64::MAX, 1e300, -1e300, 1e12, -5e5, -1.0, 1e6, f64::MIN_POSITIVE];
                for v in c.controls.iter_mut() {
                    *v = self.rng.pick(&huge);
                }
                vec![c]
            }
            Kind::Stale => {
                let back = 1 + self.rng.below(100);
                vec![self.own(self.latest.saturating_sub(back).max(1), self.base)]
            }
            Kind::Clamped => vec![self.clamped(0)],
            Kind::Legit => vec![self.own(self.latest, self.base)],
        }
    }

    /// The test's answer to a new state as holder (or claimant): the in-range command, then
    /// half the time a thrust command out of range (clamped; applied when it is the freshest
    /// at the deadline), and once in a hundred states a surface command out of range followed
    /// at once by the in-range one again (clamped, but seldom applied).
    ///
    /// Out-of-range surface commands are rationed because what the plant integrates after the
    /// clamp is a full deflection: a surface thrashed between its limits at 1 kHz makes the
    /// multi-rate integrator diverge (a ~175 Hz oscillation of q that grows without bound even
    /// after the input stops; `gtm sim` with rk4 or dopri5 stays bounded on the same input).
    /// That is a finding about the integrator, not about the command gate this test is for.
    fn answer(&mut self) -> Vec<(Kind, Command)> {
        let mut out = vec![(Kind::Legit, self.own(self.latest, self.base))];
        if self.rng.below(2) == 0 {
            out.push((Kind::Clamped, self.clamped(0)));
        }
        if self.rng.below(100) == 0 {
            let surface = 1 + self.rng.below(3) as usize;
            out.push((Kind::Clamped, self.clamped(surface)));
            out.push((Kind::Legit, self.own(self.latest, self.base)));
        }
        out
    }

    /// The test's answer to the newest state with control `i` out of range.
    fn clamped(&mut self, i: usize) -> Command {
        let mut controls = self.base;
        let [lo, hi] = LIMITS[i];
        controls[i] = match self.rng.below(4) {
            0 => hi + 1e-6 * (hi - lo),
            1 => lo - 1e-6 * (hi - lo),
            2 => self.rng.pick(&[f64::MAX, 1e300, 1e9]),
            _ => self.rng.pick(&[-f64::MAX, -1e300, -1e9]),
        };
        self.own(self.latest, controls)
    }

    /// The next kind: the refused kinds throughout; stale ones too as holder.
    fn kind(&mut self) -> Kind {
        let r = self.rng.below(100);
        match r {
            0..=17 => Kind::RandomBits,
            18..=31 => Kind::NonFinite,
            32..=41 => Kind::Malformed,
            42..=51 => Kind::Duplicate,
            52..=63 => Kind::UnknownState,
            64..=77 => Kind::NotAuthority,
            78..=85 => Kind::Huge,
            86..=99 if self.holding => Kind::Stale,
            _ => Kind::NotAuthority,
        }
    }
}

/// What the test saw of the plant while fuzzing.
#[derive(Debug, Default)]
struct Seen {
    states: u64,
    /// States whose applied command had a garbage sequence number.
    garbage_applied: u64,
    /// States with a non-finite or out-of-range applied control.
    bad_applied: u64,
    /// Authority holders other than the controller and the test.
    foreign_holders: Vec<(u32, u32)>,
    /// States showing the test as holder.
    held: u64,
}

/// Publishes for `FUZZ_S` s into domain `p`; returns the tallies by kind, the send errors,
/// the publishing time and what was seen.
fn fuzz(p: &str, seed: u64) -> ([u64; KINDS.len()], u64, f64, Seen) {
    let node = services::node(p, "fuzzer").expect("node");
    let states = services::plant_state_receiver(&node, false).expect("state receiver");
    let commands = services::command_sender(&node).expect("command sender");
    // Wait until the controller flies the plant.
    let give_up = Instant::now() + Duration::from_secs(60);
    let first: PlantState = loop {
        let mut newest = None;
        while let Ok(Some(s)) = states.try_receive() {
            newest = Some(s);
        }
        match newest {
            Some(s) if s.authority_controller == CONTROLLER_ID && s.header.sequence > 10 => break s,
            _ => {}
        }
        assert!(Instant::now() < give_up, "the controller never took authority");
        std::thread::sleep(Duration::from_millis(1));
        states.refresh();
    };
    let mut f = Fuzzer {
        rng: Rng(seed),
        latest: first.header.sequence,
        epoch: first.authority_epoch,
        holding: false,
        base: first.applied_controls,
        latest_seen_ns: schemas::monotonic_ns(),
        own_sequence: 0,
        duplicate_sequence: [GARBAGE_SEQUENCE << 1; 3],
    };
    println!(
        "fuzzing from state {} (t = {:.3} s), controller {} holding epoch {}",
        first.header.sequence, first.header.sim_time_s, first.authority_controller, first.authority_epoch
    );
    let mut sent = [0u64; KINDS.len()];
    let mut errors = 0u64;
    let mut seen = Seen::default();
    let mut taking_over = false;
    let started = Instant::now();
    for round in 0u64.. {
        let elapsed = started.elapsed().as_secs_f64();
        if elapsed >= FUZZ_S {
            break;
        }
        let mut fresh = false;
        if round % 8 == 0 {
            while let Ok(Some(s)) = states.try_receive() {
                seen.states += 1;
                let u = s.applied_controls;
                if u.iter().zip(LIMITS).any(|(v, [lo, hi])| !(v.is_finite() && lo <= *v && *v <= hi)) {
                    seen.bad_applied += 1;
                }
                if s.applied_command_sequence >= GARBAGE_SEQUENCE {
                    seen.garbage_applied += 1;
                }
                let holder = (s.authority_epoch, s.authority_controller);
                if holder == (f.epoch + 1, FUZZER_ID) {
                    f.holding = true;
                    seen.held += 1;
                } else if holder != (f.epoch, CONTROLLER_ID) && !seen.foreign_holders.contains(&holder) {
                    seen.foreign_holders.push(holder);
                }
                if s.header.sequence > f.latest {
                    f.latest = s.header.sequence;
                    f.latest_seen_ns = schemas::monotonic_ns();
                    fresh = true;
                    if !taking_over {
                        f.base = s.applied_controls;
                    }
                }
            }
        }
        taking_over |= elapsed >= TAKEOVER_S;
        let batch = if taking_over && fresh {
            f.answer()
        } else {
            let kind = f.kind();
            f.commands(kind).into_iter().map(|c| (kind, c)).collect()
        };
        for (kind, c) in batch {
            match commands.send(&c) {
                Ok(_) => sent[kind as usize] += 1,
                Err(_) => errors += 1,
            }
        }
    }
    (sent, errors, started.elapsed().as_secs_f64(), seen)
}

/// The CSV's header and rows (values parsed, non-finite ones included).
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().expect("header").split(',').map(str::to_string).collect();
    let rows = lines
        .map(|l| {
            l.split(',').map(|v| v.parse().unwrap_or_else(|e| panic!("'{v}' in log.csv: {e}"))).collect()
        })
        .collect();
    (header, rows)
}

#[test]
fn ten_seconds_of_random_and_malformed_commands_at_full_rate_neither_crash_the_plant_nor_reach_the_integrator(
) {
    let _one_at_a_time = exclusive();
    let seed = std::env::var("GTM_FUZZ_SEED")
        .ok()
        .and_then(|s| u64::from_str_radix(s.trim_start_matches("0x"), 16).ok())
        .unwrap_or(SEED);
    println!("fuzz seed {seed:#018x} (GTM_FUZZ_SEED=<hex> to change)");
    let dir = scratch_dir("fuzz");
    let path = scenario(&dir, "scenario.toml", &fuzz_scenario());
    let p = prefix("fuzz");
    let (s, d) = (path.to_str().unwrap(), dir.to_str().unwrap());
    let common = ["--scenario", s, "--prefix", &p, "--out", d, "--quiet"];
    let id = CONTROLLER_ID.to_string();
    let controller =
        Proc::spawn("gtm-controller", &[&common[..], &["--reference-wait", "0", "--id", &id]].concat());
    let plant = Proc::spawn("gtm-plant", &[&common[..], &["--mode", "realtime"]].concat());

    let (sent, errors, wall, seen) = fuzz(&p, seed);
    let total: u64 = sent.iter().sum();
    println!(
        "published {total} commands in {wall:.2} s: {:.0} per second ({errors} send errors)",
        total as f64 / wall
    );
    for (kind, n) in KINDS.iter().zip(sent) {
        println!("  {kind:?}: {n}");
    }
    println!("seen while fuzzing: {seen:?}");

    let (status, stderr) = plant.finish(Duration::from_secs(120));
    assert!(status.success(), "gtm-plant crashed or failed: {status}: {stderr}");
    let (status, stderr) = controller.finish(Duration::from_secs(20));
    assert!(status.success(), "gtm-controller: {status}: {stderr}");
    let summary = json(&dir.join("plant_summary.json"));
    let controller = json(&dir.join("controller_summary.json"));
    println!("plant: {summary}");
    println!("controller ending {} after {} commands", controller["ending"], controller["commands_sent"]);

    assert_eq!(errors, 0, "sends failed");
    assert!(total as f64 / wall > 2000.0, "only {:.0} commands per second", total as f64 / wall);
    for kind in ["non_finite", "malformed", "duplicate", "unknown_state", "not_authority", "stale", "clamped"]
    {
        let n = number(&summary, &["rejected", kind]);
        println!("  plant counted {kind}: {n}");
        assert!(n > 0.0, "no {kind} command counted: {summary}");
    }
    // No bad command moved the authority: the one change is the test's own claim.
    assert!(seen.foreign_holders.is_empty(), "authority went to {:?}", seen.foreign_holders);
    assert!(seen.held > 0, "the test never held authority");
    assert_eq!(number(&summary, &["authority_changes"]), 1.0);
    assert_eq!(number(&summary, &["authority", "controller"]), f64::from(FUZZER_ID));
    assert_eq!(controller["ending"], "LostAuthority");
    // No refused command was applied, and what the states report as applied is sane.
    assert_eq!(seen.garbage_applied, 0, "states report a garbage command applied");
    assert_eq!(seen.bad_applied, 0, "states report a bad applied control");
    // The flight stayed finite to the end.
    assert!(summary["diverged_at_s"].is_null(), "diverged at {}", summary["diverged_at_s"]);
    assert_eq!(summary["interrupted"], false);
    assert_eq!(number(&summary, &["steps"]), DURATION_S * 1e3);

    // What reached the integrator: every step's row finite, the controls within the limits.
    let (header, rows) = csv(&dir.join("log.csv"));
    let col =
        |name: &str| header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
    let controls = [col("thrust_N"), col("aileron_rad"), col("elevator_rad"), col("rudder_rad")];
    let time = col("time_s");
    assert_eq!(rows.len(), (DURATION_S * 1e3) as usize + 1, "a row for every step and the final state");
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row.len(), header.len(), "row {k}: {} values", row.len());
        if let Some(i) = row.iter().position(|v| !v.is_finite()) {
            panic!("row {k} (t = {}): {} = {}", row[time], header[i], row[i]);
        }
        for (&c, [lo, hi]) in controls.iter().zip(LIMITS) {
            assert!(
                lo <= row[c] && row[c] <= hi,
                "row {k} (t = {}): {} = {} outside [{lo}, {hi}]",
                row[time],
                header[c],
                row[c]
            );
        }
    }
    assert_eq!(rows[0][time], 0.0);
    assert!(
        (rows[rows.len() - 1][time] - DURATION_S).abs() < 1e-9,
        "the log ends at {}",
        rows[rows.len() - 1][time]
    );
    assert!(rows.windows(2).all(|w| ((w[1][time] - w[0][time]) - 1e-3).abs() < 1e-9), "a gap in the log");
    let saturated = rows
        .iter()
        .filter(|r| controls.iter().zip(LIMITS).any(|(&c, [lo, hi])| r[c] == lo || r[c] == hi))
        .count();
    println!(
        "log: {} rows to t = {} s, all finite and within the limits; {saturated} rows with a control at a limit",
        rows.len(),
        rows[rows.len() - 1][time]
    );
}
