//! `gtm-gateway` as a user starts it with wrong inputs: every refusal names its source and
//! field, bad arguments exit 2 and a bad configuration exits 1, before any port is opened.

use std::process::Command;

fn gateway(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_gtm-gateway")).args(args).output().expect("gtm-gateway runs");
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn wrong_inputs_are_refused_with_the_field_named() {
    let dir = std::env::temp_dir().join(format!("gtm-gateway-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = |name: &str, text: &str| {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        path.to_str().unwrap().to_string()
    };
    let (unknown, tls) = (
        file("unknown.toml", "listen = [\"tcp/127.0.0.1:7447\"]\nport = 1\n"),
        file("tls.toml", "listen = [\"tls/127.0.0.1:7447\"]\n"),
    );
    let cases: [(&[&str], i32, &[&str]); 6] = [
        (&["--side", "middle"], 2, &["--side", "middle"]),
        (&["--listen", "udp/127.0.0.1:7447"], 1, &["command line", "--listen[0]", "tcp or tls"]),
        (&["--connect", "tcp/127.0.0.1:99999"], 1, &["--connect[0]", "99999"]),
        (&["--flight", "a/b"], 1, &["--flight", "a/b"]),
        (&["--config", &unknown], 1, &["unknown.toml", "port"]),
        (&["--config", &tls], 1, &["tls.toml", "tls"]),
    ];
    for (args, code, words) in cases {
        let (status, stderr) = gateway(args);
        assert_eq!(status, Some(code), "{args:?}: {stderr}");
        for w in words {
            assert!(stderr.contains(w), "{args:?}: '{w}' not in: {stderr}");
        }
    }
    let (status, stderr) = gateway(&["--config", "/no/such/gateway.toml"]);
    assert_eq!(status, Some(1));
    assert!(stderr.contains("/no/such/gateway.toml"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}
