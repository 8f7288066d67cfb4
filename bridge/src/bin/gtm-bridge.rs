//! The MAVLink bridge process (see `bridge::process`).

fn main() -> std::process::ExitCode {
    bridge::process::main()
}
