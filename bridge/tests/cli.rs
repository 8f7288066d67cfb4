//! `gtm-bridge` refuses bad configuration with the source, the field and the reason, before it
//! opens a socket or shared memory.

use std::process::{Command, Output};

fn bridge(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gtm-bridge")).args(args).output().expect("run gtm-bridge")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn scratch(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("gtm-bridge-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn bad_arguments_exit_2_and_bad_values_name_their_field() {
    let o = bridge(&["--no-such-flag"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    for (args, field) in [
        (&["--system-id", "0"][..], "bridge.system_id"),
        (&["--gcs", "not-an-address"][..], "bridge.gcs"),
        (&["--bind", "127.0.0.1"][..], "bridge.bind"),
    ] {
        let o = bridge(args);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(field), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn a_scenario_with_a_bad_bridge_section_is_refused_with_file_and_field() {
    let path = scratch("rates.toml", "duration_s = 1.0\n[bridge.rates]\nattitude_hz = -5.0\n");
    let o = bridge(&["--scenario", path.to_str().unwrap()]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("rates.toml") && e.contains("bridge.rates.attitude_hz"), "{e}");
    let path = scratch("unknown.toml", "duration_s = 1.0\n[bridge]\nsystem = 3\n");
    let e = stderr(&bridge(&["--scenario", path.to_str().unwrap()]));
    assert!(e.contains("unknown.toml") && e.contains("system"), "{e}");
    let key = scratch("key.txt", "0123 not hex");
    let e = stderr(&bridge(&["--signing-key-file", key.to_str().unwrap()]));
    assert!(e.contains("bridge.signing_key") && e.contains("64 hex digits"), "{e}");
}
