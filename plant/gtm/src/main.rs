//! `gtm`: the command-line front end of the flexible GTM (a thin layer over the `plant` library).
//!
//! Exit codes: 0 success, 1 the command failed (bad data, analysis error, I/O), 2 bad usage.

use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, ValueEnum};
use gtm::compare::{run_compare, CompareArgs};
use gtm::flight::FlightArgs;
use gtm::flutter::{run_flutter, FlutterArgs, Sweep, Wing};
use gtm::fly::{run_fly, End, FlyArgs, Link, FLOWN_IN_FAILSAFE};
use gtm::linearize::{run_linearize, LinearizeArgs, DEFAULT_STEP};
use gtm::modes::{run_modes, ModesArgs};
use gtm::report::run_report;
use gtm::sim::run_sim;
use gtm::supervise::{Policy, RestartPolicy};
use gtm::swap::{run_swap, SwapArgs};
use gtm::trim::run_trim;
use plant::aero::StripTheory;
use schemas::config::Law;

/// The flexible Generic Transport Model (Tuzcu & Nguyen, AIAA 2010-2622).
#[derive(Parser, Debug)]
#[command(name = "gtm", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// A flight across hosts, one `gtm fly` on each (docs/runtime.md §12).
#[derive(Args, Debug, Clone)]
#[group(skip)]
struct LinkArgs {
    /// Fly the plant (and the bridge) here for a controller on another host, through a
    /// gtm-gateway listening on --listen; that host runs `gtm fly --remote-plant`.
    #[arg(long, group = "across")]
    remote_controller: bool,
    /// Fly the controller here against the plant of another host (which runs `gtm fly
    /// --remote-controller`), through a gtm-gateway connecting to --connect.
    #[arg(long, group = "across", conflicts_with_all = ["lockstep", "gcs", "no_bridge"])]
    remote_plant: bool,
    /// With --remote-controller: an endpoint to listen on (repeatable; tcp/127.0.0.1:7447 when
    /// absent, loopback only; tcp/0.0.0.0:7447 listens on every interface).
    #[arg(long, value_name = "ENDPOINT", requires = "remote_controller")]
    listen: Vec<String>,
    /// With --remote-plant: the plant's host's endpoint (repeatable; tcp/127.0.0.1:7447 when
    /// absent).
    #[arg(long, value_name = "ENDPOINT", requires = "remote_plant")]
    connect: Vec<String>,
    /// The flight's name on the link: both hosts give the same.
    #[arg(long, default_value = "gtm", requires = "across")]
    flight: String,
    /// gtm-gateway's configuration file (TLS, user and password, services; docs/formats.md).
    #[arg(long, value_name = "FILE.toml", requires = "across")]
    gateway_config: Option<PathBuf>,
    /// Seconds one host waits for the other: the plant for its first command, the
    /// controller's host for the plant's (and the plant's silence it bears in flight).
    #[arg(long, default_value_t = 120.0, value_name = "SECONDS", requires = "across")]
    link_wait: f64,
}

impl LinkArgs {
    /// This host's end of the link, checked; `None` for a flight on this host alone.
    fn link(self) -> Result<Option<Link>, gtm::CliError> {
        let wrong = |name, reason: &str| Err(gtm::CliError::Argument { name, reason: reason.into() });
        let end = match (self.remote_controller, self.remote_plant) {
            (true, _) if !self.connect.is_empty() => {
                return wrong(
                    "--connect",
                    "the controller's host connects (--remote-plant); this one listens (--listen)",
                )
            }
            (_, true) if !self.listen.is_empty() => {
                return wrong(
                    "--listen",
                    "the plant's host listens (--remote-controller); this one connects (--connect)",
                )
            }
            (true, _) => End::Plant { listen: self.listen },
            (_, true) => End::Controller { connect: self.connect },
            _ => return Ok(None),
        };
        Link::new(end, self.flight, self.gateway_config, self.link_wait).map(Some)
    }
}

/// The data set and the model order.
#[derive(Args, Debug, Clone)]
struct ModelArgs {
    /// Aircraft data file (JSON); the embedded notional GTM when absent.
    #[arg(long, value_name = "FILE")]
    data: Option<PathBuf>,
    /// Shape functions per displacement, 1 to 12.
    #[arg(long, default_value_t = plant::model::DEFAULT_SHAPE_FUNCTIONS as u8,
          value_parser = clap::value_parser!(u8).range(1..=12))]
    n: u8,
}

/// The flight condition and the model (full or reduced).
#[derive(Args, Debug, Clone)]
struct ConditionArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// Use the reduced model on the first M elastic vacuum modes (M = 2 when given without a value).
    #[arg(long, value_name = "M", num_args = 0..=1, default_missing_value = "2")]
    reduced: Option<usize>,
    /// Flight Mach number.
    #[arg(long, default_value_t = 0.8)]
    mach: f64,
    /// Altitude, m (ISA).
    #[arg(long = "altitude-m", default_value_t = 9144.0)]
    altitude_m: f64,
}

impl ConditionArgs {
    fn flight(&self) -> FlightArgs {
        FlightArgs {
            data: self.model.data.clone(),
            n: usize::from(self.model.n),
            reduced: self.reduced,
            mach: self.mach,
            altitude_m: self.altitude_m,
        }
    }
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Vacuum modes (docs/model.md §8): mass properties and a table of the first modes.
    Modes {
        #[command(flatten)]
        model: ModelArgs,
        /// Output format.
        #[arg(long, value_enum, default_value_t = Format::Text)]
        format: Format,
        /// Number of elastic modes listed in the text table.
        #[arg(long, default_value_t = 12)]
        count: usize,
        /// Draw the first elastic mode shapes into this SVG file.
        #[arg(long, value_name = "FILE.svg")]
        plot: Option<PathBuf>,
    },
    /// Flutter of a clamped sample wing or of the free GTM about its trim (docs/model.md §16):
    /// the elastic roots followed over airspeed, the first crossing into instability, the
    /// divergence speed.
    Flutter {
        /// The wing: goland (Goland 1945, sea level), hale (Patil–Hodges–Cesnik, 20 km), or gtm
        /// (the free notional GTM, trimmed at --altitude-m, 9144 m when absent).
        #[arg(long, value_enum, default_value_t = WingName::Goland)]
        wing: WingName,
        /// Strip aerodynamics (docs/model.md §17).
        #[arg(long, value_enum, default_value_t = StripsName::QuasiSteady)]
        strips: StripsName,
        /// Shape functions per displacement, 1–12.
        #[arg(long, default_value_t = 6, value_parser = clap::value_parser!(u8).range(1..=12))]
        n: u8,
        /// Air density, kg/m³ (the wing's own when absent).
        #[arg(long, conflicts_with = "altitude_m")]
        density: Option<f64>,
        /// Sweep at the ISA density of this altitude, m (−1000 … 20 000).
        #[arg(long)]
        altitude_m: Option<f64>,
        /// Speeds FROM:TO:STEP, m/s (the wing's own range when absent: 5:300:5 for Goland's,
        /// 1:60:0.5 for the HALE, 150:290:10 for the GTM).
        #[arg(long, value_name = "FROM:TO:STEP", value_parser = parse_speeds)]
        speeds: Option<[f64; 3]>,
        /// Or dynamic pressures FROM:TO:STEP, Pa, at the sweep's density.
        #[arg(long, value_name = "FROM:TO:STEP", value_parser = parse_speeds, conflicts_with = "speeds")]
        pressures: Option<[f64; 3]>,
        /// Output format.
        #[arg(long, value_enum, default_value_t = Format::Text)]
        format: Format,
        /// Draw the V–g and V–f diagrams into this SVG file.
        #[arg(long, value_name = "FILE.svg")]
        plot: Option<PathBuf>,
    },
    /// Trim in steady level flight (docs/model.md §10).
    Trim {
        #[command(flatten)]
        condition: ConditionArgs,
        /// Output format.
        #[arg(long, value_enum, default_value_t = Format::Text)]
        format: Format,
    },
    /// Linear model about trim (Eq. 58) and its eigenvalues.
    Linearize {
        #[command(flatten)]
        condition: ConditionArgs,
        /// Hold the density at its trim value (then four eigenvalues are zero, as in the paper).
        #[arg(long)]
        constant_density: bool,
        /// Output format.
        #[arg(long, value_enum, default_value_t = Format::Text)]
        format: Format,
        /// Write A, B and the state and input names as .npy and .csv into this directory.
        #[arg(long, value_name = "DIR")]
        export: Option<PathBuf>,
        /// Relative central-difference step.
        #[arg(long, default_value_t = DEFAULT_STEP)]
        step: f64,
    },
    /// Simulate a scenario in-process: log.csv, summary.json and plots in the output directory.
    Sim {
        /// Scenario file (TOML).
        #[arg(long, value_name = "FILE.toml")]
        scenario: PathBuf,
        /// Output directory.
        #[arg(long, default_value = "sim-out")]
        out: PathBuf,
    },
    /// Fly a scenario closed loop: the plant and controller processes over iceoryx2.
    Fly {
        /// Flight scenario (TOML); the built-in 60 s flight (trim, pitch doublet, 30° bank turn).
        #[arg(long, value_name = "FILE.toml")]
        scenario: Option<PathBuf>,
        /// Model order: shape functions per displacement, 1–12, instead of the scenario's
        /// `[model] n` (5 in the built-in flight; 12 is the converged model).
        #[arg(long)]
        n: Option<usize>,
        /// Output directory.
        #[arg(long, default_value = "flight")]
        out: PathBuf,
        /// Run in lockstep as fast as possible (deterministic) instead of real time.
        #[arg(long)]
        lockstep: bool,
        /// iceoryx2 domain prefix; a fresh one per run when absent.
        #[arg(long)]
        prefix: Option<String>,
        /// Skip the plots.
        #[arg(long)]
        no_plots: bool,
        /// Real time under SCHED_FIFO: the plant and the controller at this priority (1–99;
        /// needs root or CAP_SYS_NICE; normal priority otherwise).
        #[arg(long, value_name = "PRIORITY", value_parser = clap::value_parser!(i32).range(1..=99))]
        rt_priority: Option<i32>,
        /// Control law (baseline, mrac, ocm), instead of the scenario's `[controller] law`.
        #[arg(long, value_parser = Law::parse)]
        law: Option<Law>,
        /// Do not start the MAVLink bridge.
        #[arg(long)]
        no_bridge: bool,
        /// Ground station address for the bridge's telemetry, ip:port (the scenario's
        /// `[bridge] gcs` when absent, 127.0.0.1:14550 by default).
        #[arg(long, value_name = "IP:PORT")]
        gcs: Option<String>,
        /// When the controller (or the bridge) exits, crashes, is killed or hangs: restart it
        /// (`always`, up to --max-restarts times, backing off; `once`), or fly on in FAILSAFE
        /// (`never`: exit code 3 when the flight ends so). See docs/runtime.md §9.
        #[arg(long, default_value = "always", value_name = "POLICY", value_parser = RestartPolicy::parse)]
        controller_restart: RestartPolicy,
        /// Restarts per process under `--controller-restart always`.
        #[arg(long, default_value_t = 5)]
        max_restarts: u32,
        /// Seconds the plant may be in FAILSAFE while the controller is alive (hung) before it
        /// is killed and the restart policy applies.
        #[arg(long, default_value_t = 0.5, value_name = "SECONDS")]
        hang_grace: f64,
        #[command(flatten)]
        across: LinkArgs,
    },
    /// Pack the plant as an FMI 2.0 co-simulation FMU (modelDescription.xml, the gtm_fmu
    /// shared library, the notional GTM data set).
    Fmu {
        /// The FMU file to write.
        #[arg(long, default_value = "gtm.fmu")]
        out: PathBuf,
        /// The shared library to pack; libgtm_fmu.so beside gtm when absent.
        #[arg(long, value_name = "FILE.so")]
        library: Option<PathBuf>,
        /// FMI version: 2 (FMI 2.0) or 3 (FMI 3.0).
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(2..=3))]
        fmi: u8,
    },
    /// Fly every scenario of a directory with each law (lockstep, through the processes) and
    /// compare: tables, plots and the time-delay margins of MRAC and OCM.
    Compare {
        /// Directory of scenario files (*.toml), e.g. plant/scenarios/adaptive.
        #[arg(long, value_name = "DIR")]
        scenarios: PathBuf,
        /// Output directory.
        #[arg(long, default_value = "compare")]
        out: PathBuf,
        /// Laws to fly, comma-separated.
        #[arg(long, value_delimiter = ',', value_parser = Law::parse, default_value = "baseline,mrac,ocm")]
        laws: Vec<Law>,
        /// Skip the plots.
        #[arg(long)]
        no_plots: bool,
        /// Skip the time-delay margin sweep.
        #[arg(long)]
        no_margins: bool,
        /// iceoryx2 domain prefix of the flights (`<prefix>_<scenario>_<law>` indices); a
        /// fresh one when absent.
        #[arg(long)]
        prefix: Option<String>,
    },
    /// Hand a running plant over to a new controller: start gtm-controller with LAW in the
    /// plant's domain, wait for it to take authority (bumpless), then stay with it.
    Swap {
        /// The running plant's iceoryx2 domain (gtm fly prints it).
        #[arg(long)]
        prefix: String,
        /// The new controller's law: baseline, mrac or ocm.
        #[arg(long, value_parser = Law::parse)]
        law: Law,
        /// The scenario the plant flies; the built-in flight when absent.
        #[arg(long, value_name = "FILE.toml")]
        scenario: Option<PathBuf>,
        /// The new controller's output directory.
        #[arg(long)]
        out: Option<PathBuf>,
        /// How long to wait for the plant and the handover, s.
        #[arg(long, default_value_t = 10.0)]
        timeout: f64,
    },
    /// Markdown report with plots: this model's trim, eigenvalues and modes beside the paper's.
    Report {
        #[command(flatten)]
        condition: ConditionArgs,
        /// Output directory.
        #[arg(long, default_value = "report")]
        out: PathBuf,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum WingName {
    Goland,
    Hale,
    Gtm,
}

/// `gtm flutter --strips`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum StripsName {
    /// The paper's quasi-steady strips.
    QuasiSteady,
    /// Jones' two lag states per strip and the apparent mass.
    Unsteady,
    /// Four lag states per strip fitted to Theodorsen's function, and the apparent mass.
    UnsteadyFourState,
}

/// `FROM:TO:STEP` as three numbers.
fn parse_speeds(text: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = text.split(':').collect();
    let numbers: Result<Vec<f64>, _> = parts.iter().map(|p| p.trim().parse::<f64>()).collect();
    match numbers {
        Ok(v) if v.len() == 3 => Ok([v[0], v[1], v[2]]),
        _ => Err(format!("'{text}': expected FROM:TO:STEP, three numbers in m/s")),
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Format {
    Text,
    Json,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let mut success = ExitCode::SUCCESS;
    let result = match cli.command {
        Command::Modes { model, format, count, plot } => run_modes(&ModesArgs {
            data: model.data,
            n: usize::from(model.n),
            json: format == Format::Json,
            count,
            plot,
        }),
        Command::Flutter { wing, strips, n, density, altitude_m, speeds, pressures, format, plot } => {
            let (wing, own) = match wing {
                WingName::Goland => (Wing::Goland, [5.0, 300.0, 5.0]),
                WingName::Hale => (Wing::Hale, [1.0, 60.0, 0.5]),
                WingName::Gtm => (Wing::Gtm, [150.0, 290.0, 10.0]),
            };
            let sweep = match pressures {
                Some(range) => Sweep::Pressures(range),
                None => Sweep::Speeds(speeds.unwrap_or(own)),
            };
            run_flutter(&FlutterArgs {
                wing,
                n: usize::from(n),
                density,
                altitude_m,
                sweep,
                strip_theory: match strips {
                    StripsName::QuasiSteady => StripTheory::QuasiSteady,
                    StripsName::Unsteady => StripTheory::Unsteady,
                    StripsName::UnsteadyFourState => StripTheory::UnsteadyFourState,
                },
                json: format == Format::Json,
                plot,
            })
        }
        Command::Trim { condition, format } => run_trim(&condition.flight(), format == Format::Json),
        Command::Linearize { condition, constant_density, format, export, step } => run_linearize(
            &condition.flight(),
            &LinearizeArgs { constant_density, json: format == Format::Json, export, step },
        ),
        Command::Report { condition, out } => run_report(&condition.flight(), &out),
        Command::Sim { scenario, out } => run_sim(&scenario, &out),
        Command::Fmu { out, library, fmi } => {
            let version = if fmi == 3 {
                gtm_fmu::description::FmiVersion::V3
            } else {
                gtm_fmu::description::FmiVersion::V2
            };
            gtm::fmu::run_fmu(&out, library.as_deref(), version)
        }
        Command::Swap { prefix, law, scenario, out, timeout } => {
            run_swap(&SwapArgs { prefix, law, scenario, out, timeout_s: timeout })
        }
        Command::Compare { scenarios, out, laws, no_plots, no_margins, prefix } => {
            run_compare(&CompareArgs { scenarios, out, laws, plots: !no_plots, margins: !no_margins, prefix })
        }
        Command::Fly {
            scenario,
            n,
            out,
            lockstep,
            prefix,
            no_plots,
            rt_priority,
            law,
            no_bridge,
            gcs,
            controller_restart,
            max_restarts,
            hang_grace,
            across,
        } => {
            let bridge = (!no_bridge && !across.remote_plant).then_some(gcs);
            Policy::new(controller_restart, max_restarts, hang_grace)
                .and_then(|policy| Ok((policy, across.link()?)))
                .and_then(|(policy, link)| {
                    run_fly(&FlyArgs {
                        scenario,
                        n,
                        out,
                        lockstep,
                        prefix,
                        plots: !no_plots,
                        rt_priority,
                        law,
                        bridge,
                        policy,
                        link,
                    })
                })
                .map(|flown| {
                    if flown.ended_in_failsafe {
                        success = ExitCode::from(FLOWN_IN_FAILSAFE);
                    }
                    flown.text
                })
        }
    };
    match result {
        Ok(text) => match std::io::stdout().lock().write_all(text.as_bytes()) {
            // A closed pipe (`gtm modes | head`) is the reader's choice, not a failure.
            Ok(()) => success,
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => success,
            Err(e) => {
                eprintln!("gtm: error: cannot write the output: {e}");
                ExitCode::FAILURE
            }
        },
        Err(e) => {
            eprintln!("gtm: error: {e}");
            ExitCode::FAILURE
        }
    }
}
