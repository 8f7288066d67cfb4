//! The gateway's configuration: which side of the link this host is, the flight's name on
//! Zenoh, the endpoints, which services cross in which direction, TLS and authentication
//! (docs/runtime.md §12). Read from a TOML file (`--config`) with the command line's
//! overrides; every error names the source and the field.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;

/// Which host of a flight this gateway serves; it sets the services' default directions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// The plant's host: its state and status go out, commands and controller statuses come in.
    #[default]
    Plant,
    /// A controller's or a ground station's host: the plant's state and status come in, the
    /// commands and controller statuses go out.
    Remote,
}

impl Side {
    /// The name in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Side::Plant => "plant",
            Side::Remote => "remote",
        }
    }
}

/// Which way a service crosses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Local samples go to Zenoh.
    Out,
    /// Samples from Zenoh are published locally.
    In,
    /// Both (never a sample back where it came from).
    Both,
    /// The service does not cross.
    #[default]
    Off,
}

impl Direction {
    /// Whether local samples go out.
    pub fn exports(self) -> bool {
        matches!(self, Direction::Out | Direction::Both)
    }

    /// Whether samples from Zenoh come in.
    pub fn imports(self) -> bool {
        matches!(self, Direction::In | Direction::Both)
    }
}

/// The services that can cross, by their short name (`[services]` keys), with the iceoryx2
/// service name and the direction of each on the plant's side (the remote side mirrors it).
pub const SERVICES: [(&str, &str, Direction); 6] = [
    ("state", schemas::services::PLANT_STATE, Direction::Out),
    ("plant_status", schemas::services::PLANT_STATUS, Direction::Out),
    ("command", schemas::services::COMMAND, Direction::In),
    ("controller_status", schemas::services::CONTROLLER_STATUS, Direction::In),
    ("reference", schemas::services::REFERENCE, Direction::Both),
    ("parameters", schemas::services::PARAMETERS, Direction::Both),
];

/// The default port of a plant-side gateway.
pub const DEFAULT_PORT: u16 = 7447;

/// `[tls]`: TLS on every `tls/` endpoint, with mutual authentication: a peer must present a
/// certificate signed by `root_ca`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tls {
    /// The certificate authority that signs both ends' certificates (PEM).
    pub root_ca: PathBuf,
    /// This gateway's certificate (PEM).
    pub certificate: PathBuf,
    /// Its private key (PEM).
    pub private_key: PathBuf,
}

/// `[auth]`: Zenoh's user/password authentication. Both ends hold the same user and password;
/// a peer without them is refused at the handshake.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Auth {
    /// The user name.
    pub user: String,
    /// A file whose first line is the password (kept out of the configuration).
    pub password_file: PathBuf,
}

/// The configuration file, as written.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GatewayFile {
    /// `plant` or `remote`.
    pub side: Option<Side>,
    /// The flight's name on Zenoh (default: the iceoryx2 prefix).
    pub flight: Option<String>,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7447`.
    pub listen: Option<Vec<String>>,
    /// Endpoints to connect to.
    pub connect: Option<Vec<String>>,
    /// Directions by service, overriding the side's.
    #[serde(default)]
    pub services: BTreeMap<String, Direction>,
    /// TLS for `tls/` endpoints.
    pub tls: Option<Tls>,
    /// User/password authentication.
    pub auth: Option<Auth>,
}

/// The configuration in force.
#[derive(Clone, Debug, PartialEq)]
pub struct GatewayConfig {
    /// This host's side.
    pub side: Side,
    /// The flight's name on Zenoh: key expressions are `gtm/<flight>/<service>`.
    pub flight: String,
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// Every service with its direction, in [`SERVICES`] order.
    pub directions: Vec<(&'static str, &'static str, Direction)>,
    /// TLS.
    pub tls: Option<Tls>,
    /// Authentication, with the password read.
    pub auth: Option<(String, String)>,
}

/// A configuration error: where, which field, why.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// The file, or `command line`.
    pub source: String,
    /// The field.
    pub field: String,
    /// Why.
    pub reason: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}: {}", self.source, self.field, self.reason)
    }
}

impl std::error::Error for ConfigError {}

/// What the command line sets (each overrides the file).
#[derive(Clone, Debug, Default)]
pub struct Overrides {
    /// `--side`.
    pub side: Option<Side>,
    /// `--flight`.
    pub flight: Option<String>,
    /// `--listen` (repeatable).
    pub listen: Vec<String>,
    /// `--connect` (repeatable).
    pub connect: Vec<String>,
}

impl GatewayFile {
    /// Reads and parses `path`.
    pub fn read(path: &Path) -> Result<Self, ConfigError> {
        let source = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            source: source.clone(),
            field: "(file)".into(),
            reason: e.to_string(),
        })?;
        toml::from_str(&text).map_err(|e| ConfigError {
            source,
            field: "(syntax)".into(),
            reason: schemas::config::toml_error_line(&e),
        })
    }
}

impl GatewayConfig {
    /// The configuration from `file` (read from `source`) with the command line's overrides,
    /// for the iceoryx2 domain `prefix`; checked.
    pub fn resolve(
        file: GatewayFile,
        source: &str,
        overrides: &Overrides,
        prefix: &str,
    ) -> Result<Self, ConfigError> {
        let err =
            |field: &str, reason: String| ConfigError { source: source.into(), field: field.into(), reason };
        let cli = |field: &str, reason: String| ConfigError {
            source: "command line".into(),
            field: field.into(),
            reason,
        };
        let side = overrides.side.or(file.side).unwrap_or_default();
        let flight = match (&overrides.flight, &file.flight) {
            (Some(f), _) => check_flight(f).map_err(|r| cli("--flight", r))?,
            (None, Some(f)) => check_flight(f).map_err(|r| err("flight", r))?,
            (None, None) => prefix.to_string(),
        };
        let default_listen = match side {
            Side::Plant => vec![format!("tcp/127.0.0.1:{DEFAULT_PORT}")],
            Side::Remote => Vec::new(),
        };
        let default_connect = match side {
            Side::Plant => Vec::new(),
            Side::Remote => vec![format!("tcp/127.0.0.1:{DEFAULT_PORT}")],
        };
        let listen = endpoints(&overrides.listen, file.listen, default_listen, "--listen", "listen", source)?;
        let connect =
            endpoints(&overrides.connect, file.connect, default_connect, "--connect", "connect", source)?;
        if listen.is_empty() && connect.is_empty() {
            return Err(err("listen, connect", "neither: the gateway would reach no peer".into()));
        }
        for name in file.services.keys() {
            if !SERVICES.iter().any(|(short, _, _)| short == name) {
                let known: Vec<&str> = SERVICES.iter().map(|s| s.0).collect();
                return Err(err(
                    &format!("services.{name}"),
                    format!("no such service (one of {})", known.join(", ")),
                ));
            }
        }
        let directions = SERVICES
            .iter()
            .map(|&(short, service, plant)| {
                let default = if side == Side::Plant { plant } else { mirror(plant) };
                (short, service, file.services.get(short).copied().unwrap_or(default))
            })
            .collect();
        let uses_tls = listen.iter().chain(&connect).any(|e| e.starts_with("tls/"));
        if let Some(tls) = &file.tls {
            for (field, path) in [
                ("tls.root_ca", &tls.root_ca),
                ("tls.certificate", &tls.certificate),
                ("tls.private_key", &tls.private_key),
            ] {
                readable(path).map_err(|r| err(field, r))?;
            }
        } else if uses_tls {
            return Err(err("tls", "a tls/ endpoint needs [tls] (root_ca, certificate, private_key)".into()));
        }
        let auth = match file.auth {
            Some(a) => {
                if a.user.is_empty() || a.user.contains(':') {
                    return Err(err("auth.user", format!("'{}': must be non-empty, without ':'", a.user)));
                }
                readable(&a.password_file).map_err(|r| err("auth.password_file", r))?;
                let text = std::fs::read_to_string(&a.password_file)
                    .map_err(|e| err("auth.password_file", e.to_string()))?;
                let password = text.lines().next().unwrap_or("").trim().to_string();
                if password.is_empty() || password.contains(':') {
                    return Err(err(
                        "auth.password_file",
                        "the first line must hold the password (non-empty, without ':')".into(),
                    ));
                }
                Some((a.user, password))
            }
            None => None,
        };
        Ok(GatewayConfig { side, flight, listen, connect, directions, tls: file.tls, auth })
    }

    /// The Zenoh key expression of `service` (e.g. `gtm/plant/state`): `gtm/<flight>/plant/state`.
    pub fn key(&self, service: &str) -> String {
        format!("gtm/{}/{}", self.flight, service.trim_start_matches("gtm/"))
    }

    /// The session's Zenoh configuration, as JSON5: a peer on exactly the configured endpoints
    /// (no multicast scouting, no gossip: it meets no peer it was not told of), retrying a lost
    /// connection every 100 ms to 1 s.
    pub fn zenoh_json5(&self, dictionary: Option<&Path>) -> String {
        let list = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
        let mut transport = String::new();
        if let Some(tls) = &self.tls {
            let p = |path: &PathBuf| serde_json::to_string(&path.display().to_string()).unwrap_or_default();
            transport += &format!(
                "link: {{ tls: {{ root_ca_certificate: {ca}, listen_private_key: {key}, listen_certificate: {cert}, \
                 enable_mtls: true, connect_private_key: {key}, connect_certificate: {cert}, verify_name_on_connect: false }} }},",
                ca = p(&tls.root_ca),
                key = p(&tls.private_key),
                cert = p(&tls.certificate),
            );
        }
        if let (Some((user, password)), Some(dictionary)) = (&self.auth, dictionary) {
            let q = |s: &str| serde_json::to_string(s).unwrap_or_default();
            transport += &format!(
                "auth: {{ usrpwd: {{ user: {}, password: {}, dictionary_file: {} }} }},",
                q(user),
                q(password),
                q(&dictionary.display().to_string())
            );
        }
        format!(
            "{{ mode: \"peer\", \
               listen: {{ endpoints: {listen} }}, \
               connect: {{ endpoints: {connect}, timeout_ms: -1, exit_on_failure: false, \
                           retry: {{ period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2 }} }}, \
               scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }}, \
               open: {{ return_conditions: {{ connect_scouted: false, declares: false }} }}, \
               transport: {{ {transport} }} }}",
            listen = list(&self.listen),
            connect = list(&self.connect),
        )
    }
}

/// The other side's direction.
fn mirror(d: Direction) -> Direction {
    match d {
        Direction::Out => Direction::In,
        Direction::In => Direction::Out,
        other => other,
    }
}

fn check_flight(name: &str) -> Result<String, String> {
    let valid = !name.is_empty()
        && name.len() <= 32
        && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if valid {
        Ok(name.to_string())
    } else {
        Err(format!("'{name}' must be 1 to 32 characters from [A-Za-z0-9_-]"))
    }
}

fn readable(path: &Path) -> Result<(), String> {
    std::fs::File::open(path).map(|_| ()).map_err(|e| format!("{}: {e}", path.display()))
}

/// The endpoints in force: the command line's if any, else the file's, else the side's
/// default; each `tcp/HOST:PORT` or `tls/HOST:PORT`.
fn endpoints(
    cli: &[String],
    file: Option<Vec<String>>,
    default: Vec<String>,
    flag: &str,
    field: &str,
    source: &str,
) -> Result<Vec<String>, ConfigError> {
    let (list, from, name) = if !cli.is_empty() {
        (cli.to_vec(), "command line", flag)
    } else if let Some(list) = file {
        (list, source, field)
    } else {
        return Ok(default);
    };
    for (k, e) in list.iter().enumerate() {
        check_endpoint(e).map_err(|reason| ConfigError {
            source: from.into(),
            field: format!("{name}[{k}]"),
            reason,
        })?;
    }
    Ok(list)
}

/// `tcp/HOST:PORT` or `tls/HOST:PORT`, with a port from 1 to 65535.
pub fn check_endpoint(endpoint: &str) -> Result<(), String> {
    let Some((protocol, address)) = endpoint.split_once('/') else {
        return Err(format!("'{endpoint}': expected tcp/HOST:PORT or tls/HOST:PORT"));
    };
    if protocol != "tcp" && protocol != "tls" {
        return Err(format!("'{endpoint}': the protocol must be tcp or tls, not '{protocol}'"));
    }
    let Some((host, port)) = address.rsplit_once(':') else {
        return Err(format!("'{endpoint}': no port"));
    };
    let host = host.trim_start_matches('[').trim_end_matches(']');
    if host.is_empty() || host.contains(['/', '#', '?', ' ']) {
        return Err(format!("'{endpoint}': '{host}' is not a host"));
    }
    match port.parse::<u16>() {
        Ok(p) if p > 0 => Ok(()),
        _ => Err(format!("'{endpoint}': '{port}' is not a port (1 to 65535)")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn resolve(text: &str, overrides: &Overrides) -> Result<GatewayConfig, ConfigError> {
        let file: GatewayFile = toml::from_str(text).map_err(|e| ConfigError {
            source: "t.toml".into(),
            field: "(syntax)".into(),
            reason: e.to_string(),
        })?;
        GatewayConfig::resolve(file, "t.toml", overrides, "gtm")
    }

    #[test]
    fn the_sides_default_to_loopback_and_mirror_each_others_directions() {
        let plant = resolve("", &Overrides::default()).unwrap();
        assert_eq!(
            (plant.flight.as_str(), plant.listen.as_slice()),
            ("gtm", &["tcp/127.0.0.1:7447".to_string()][..])
        );
        let remote = resolve("side = \"remote\"\nflight = \"f-1\"", &Overrides::default()).unwrap();
        assert_eq!(remote.connect, vec!["tcp/127.0.0.1:7447".to_string()]);
        assert!(remote.listen.is_empty());
        for ((_, _, p), (_, _, r)) in plant.directions.iter().zip(&remote.directions) {
            assert_eq!(mirror(*p), *r);
        }
        assert_eq!(remote.key(schemas::services::PLANT_STATE), "gtm/f-1/plant/state");
        let custom =
            resolve("[services]\nparameters = \"off\"\nstate = \"both\"", &Overrides::default()).unwrap();
        assert!(custom.directions.contains(&("parameters", schemas::services::PARAMETERS, Direction::Off)));
    }

    #[test]
    fn every_bad_field_is_named() {
        let cli = Overrides { connect: vec!["udp/1.2.3.4:5".into()], ..Default::default() };
        for (text, overrides, field) in [
            ("listen = [\"tcp/127.0.0.1\"]", Overrides::default(), "listen[0]"),
            ("listen = [\"tcp/:80\"]", Overrides::default(), "listen[0]"),
            ("connect = [\"tcp/h:0\"]", Overrides::default(), "connect[0]"),
            ("", cli, "--connect[0]"),
            ("flight = \"a b\"", Overrides::default(), "flight"),
            ("listen = []\nconnect = []", Overrides::default(), "listen, connect"),
            ("[services]\nstatus = \"in\"", Overrides::default(), "services.status"),
            ("listen = [\"tls/127.0.0.1:7447\"]", Overrides::default(), "tls"),
            (
                "[tls]\nroot_ca = \"/no/ca.pem\"\ncertificate = \"c\"\nprivate_key = \"k\"",
                Overrides::default(),
                "tls.root_ca",
            ),
            (
                "[auth]\nuser = \"gtm\"\npassword_file = \"/no/secret\"",
                Overrides::default(),
                "auth.password_file",
            ),
            ("[auth]\nuser = \"a:b\"\npassword_file = \"/etc/hostname\"", Overrides::default(), "auth.user"),
        ] {
            let e = resolve(text, &overrides).expect_err(text);
            assert_eq!(e.field, field, "{text}: {e}");
        }
        assert!(resolve("sidee = \"plant\"", &Overrides::default()).is_err(), "unknown keys are refused");
    }

    #[test]
    fn the_zenoh_configuration_parses_and_meets_no_unconfigured_peer() {
        let c = resolve("connect = [\"tcp/10.0.0.1:7447\"]", &Overrides::default()).unwrap();
        let json5 = c.zenoh_json5(None);
        let parsed = zenoh::Config::from_json5(&json5).expect("a valid Zenoh configuration");
        assert_eq!(parsed.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(parsed.get_json("scouting/gossip/enabled").unwrap(), "false");
        assert!(parsed.get_json("connect/endpoints").unwrap().contains("tcp/10.0.0.1:7447"));
        // TLS and authentication land on Zenoh's keys.
        let secured = GatewayConfig {
            tls: Some(Tls {
                root_ca: "ca.pem".into(),
                certificate: "c.pem".into(),
                private_key: "k.pem".into(),
            }),
            auth: Some(("gtm".into(), "pw".into())),
            ..c
        };
        let parsed =
            zenoh::Config::from_json5(&secured.zenoh_json5(Some(Path::new("/tmp/d")))).expect("valid");
        assert_eq!(parsed.get_json("transport/link/tls/enable_mtls").unwrap(), "true");
        assert_eq!(parsed.get_json("transport/auth/usrpwd/user").unwrap(), "\"gtm\"");
    }
}
