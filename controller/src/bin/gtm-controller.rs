//! `gtm-controller`: a control law as a co-simulation process (see `controller::process`).

use std::process::ExitCode;

fn main() -> ExitCode {
    controller::process::main()
}
