//! `gtm-plant`: the flexible GTM as a co-simulation process (see `plant::process`).

use std::process::ExitCode;

fn main() -> ExitCode {
    plant::cli::plant_process::main()
}
