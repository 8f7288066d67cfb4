//! `gtm-plant` refuses bad arguments and bad configuration with the source, the field and the
//! reason, before it opens shared memory. (Also what makes `cargo test --workspace` build the
//! `gtm-plant` binary that the cross-process tests in tests/ run.)

use std::process::{Command, Output};

fn plant(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gtm-plant")).args(args).output().expect("run gtm-plant")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn bad_arguments_exit_2_and_help_exits_0() {
    for args in [&["--no-such-flag"][..], &["--mode", "sometimes"], &["--rt-priority", "100"]] {
        let o = plant(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    }
    let o = plant(&["--help"]);
    assert_eq!(o.status.code(), Some(0));
    let help = String::from_utf8_lossy(&o.stdout);
    for flag in ["--scenario", "--prefix", "--out", "--quiet", "--mode", "--n", "--rt-priority"] {
        assert!(help.contains(flag), "{flag} missing from --help:\n{help}");
    }
}

#[test]
fn bad_values_name_their_source_and_field() {
    for (args, needles) in [
        (&["--n", "13"][..], &["built-in flight.toml", "model.n", "1 to 12"][..]),
        (&["--scenario", "/nonexistent/flight.toml"], &["/nonexistent/flight.toml", "cannot read"]),
        (&["--prefix", "bad prefix!"], &["prefix", "bad prefix!"]),
        (&["--duration", "0"], &["--duration", "positive"]),
    ] {
        let o = plant(args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {e}");
        assert!(e.starts_with("gtm-plant: "), "{args:?}: {e}");
        for needle in needles {
            assert!(e.contains(needle), "{args:?}: no '{needle}' in {e}");
        }
    }
}
