//! `gtm-gateway`: see the library's documentation.

fn main() -> std::process::ExitCode {
    gtm_gateway::main()
}
