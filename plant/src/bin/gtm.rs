//! `gtm`: the command-line front end of the flexible GTM (a thin layer over the `plant` library).
//!
//! Exit codes: 0 success, 1 the command failed (bad data, analysis error, I/O), 2 bad usage.

use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use plant::cli::modes::{run_modes, ModesArgs};

/// The flexible Generic Transport Model (Tuzcu & Nguyen, AIAA 2010-2622).
#[derive(Parser, Debug)]
#[command(name = "gtm", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Vacuum modes (MODEL.md §8): mass properties and a table of the first modes.
    Modes {
        /// Aircraft data file (JSON); the embedded notional GTM when absent.
        #[arg(long, value_name = "FILE")]
        data: Option<PathBuf>,
        /// Shape functions per displacement, 1 to 12.
        #[arg(long, default_value_t = plant::model::DEFAULT_SHAPE_FUNCTIONS as u8,
              value_parser = clap::value_parser!(u8).range(1..=12))]
        n: u8,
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
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Format {
    Text,
    Json,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Modes { data, n, format, count, plot } => {
            run_modes(&ModesArgs { data, n: usize::from(n), json: format == Format::Json, count, plot })
        }
    };
    match result {
        Ok(text) => match std::io::stdout().lock().write_all(text.as_bytes()) {
            // A closed pipe (`gtm modes | head`) is the reader's choice, not a failure.
            Ok(()) => ExitCode::SUCCESS,
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => ExitCode::SUCCESS,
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
