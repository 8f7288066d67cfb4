//! The services over real iceoryx2 shared memory, each test in its own domain (prefix).

use std::time::Duration;

use iceoryx2::prelude::ZeroCopySend;
use schemas::services::{self, node};
use schemas::wire::{Command, PlantState, ReferenceProfile, SetpointPoint};

fn prefix(test: &str) -> String {
    format!("t{}_{test}", std::process::id())
}

#[test]
fn a_state_sent_wakes_and_reaches_a_subscriber_and_a_late_one_gets_the_history() {
    let p = prefix("state");
    let plant = node(&p, "plant").unwrap();
    let ctrl = node(&p, "controller").unwrap();
    let tx = services::plant_state_sender(&plant).unwrap();
    let rx = services::plant_state_receiver(&ctrl, true).unwrap();
    let mut s = PlantState::default();
    s.header.sequence = 7;
    s.euler_rad[1] = 0.0556;
    tx.send(&s).unwrap();
    assert!(rx.wait(Duration::from_secs(2)).unwrap(), "no wake-up");
    assert_eq!(rx.try_receive().unwrap(), Some(s));
    assert_eq!(rx.try_receive().unwrap(), None);
    assert!(!rx.wait(Duration::from_millis(5)).unwrap(), "spurious wake-up");
    let late = services::plant_state_receiver(&ctrl, false).unwrap();
    tx.refresh();
    assert_eq!(late.try_receive().unwrap().map(|x| x.header.sequence), Some(7));
}

#[test]
fn commands_queue_up_to_the_buffer_without_loss() {
    let p = prefix("command");
    let a = node(&p, "a").unwrap();
    let b = node(&p, "b").unwrap();
    let tx = services::command_sender(&a).unwrap();
    let rx = services::command_receiver(&b, false).unwrap();
    for k in 1..=8u64 {
        tx.send(&Command { answers_state: k, ..Command::default() }).unwrap();
    }
    let got: Vec<u64> = std::iter::from_fn(|| rx.try_receive().unwrap()).map(|c| c.answers_state).collect();
    assert_eq!(got, (1..=8).collect::<Vec<_>>());
}

/// Same size and alignment as `Command`, another schema version.
#[derive(Clone, Copy, Debug, Default, ZeroCopySend)]
#[type_name("gtm.Command.v0")]
#[repr(C)]
struct OldCommand {
    bytes: [u64; core::mem::size_of::<Command>() / 8],
}

#[test]
fn a_schema_version_mismatch_is_a_clear_error_at_open() {
    let p = prefix("schema");
    let a = node(&p, "new").unwrap();
    let _open = services::command(&a).unwrap();
    let b = node(&p, "old").unwrap();
    let name = iceoryx2::prelude::ServiceName::new(services::COMMAND).unwrap();
    let old = b.service_builder(&name).publish_subscribe::<OldCommand>().open_or_create();
    assert!(old.is_err(), "an old schema opened the new service");
    // And the other way round, through the schemas function, the message says what happened.
    let p2 = prefix("schema2");
    let c = node(&p2, "old").unwrap();
    let _old = c.service_builder(&name).publish_subscribe::<OldCommand>().open_or_create().unwrap();
    let d = node(&p2, "new").unwrap();
    let Err(e) = services::command(&d) else { panic!("mismatch accepted") };
    let text = e.to_string();
    assert!(text.contains("incompatible schema") && text.contains("gtm.Command.v2"), "{text}");
}

#[test]
fn profiles_are_checked_and_interpolated() {
    let point = |t: f64, ramp: f64, theta: f64| SetpointPoint {
        time_s: t,
        ramp_s: ramp,
        theta_rad: theta,
        phi_rad: 0.0,
        airspeed_m_s: 230.0,
        altitude_m: 9144.0,
    };
    let mut r = ReferenceProfile { n_points: 3, ..ReferenceProfile::default() };
    r.points[0] = point(0.0, 0.0, 0.05);
    r.points[1] = point(5.0, 2.0, 0.09);
    r.points[2] = point(10.0, 0.0, 0.05);
    r.check().unwrap();
    assert_eq!(r.at(1.0).unwrap().theta_rad, 0.05);
    assert!((r.at(6.0).unwrap().theta_rad - 0.07).abs() < 1e-12);
    assert_eq!(r.at(8.0).unwrap().theta_rad, 0.09);
    assert_eq!(r.at(10.0).unwrap().theta_rad, 0.05);
    r.points[2].time_s = 4.0;
    assert_eq!(r.check().unwrap_err().field, "points.time_s");
    r.points[2] = point(10.0, 0.0, f64::NAN);
    assert_eq!(r.check().unwrap_err().field, "points");
    r.n_points = 0;
    assert!(r.check().is_err() && r.at(0.0).is_none());
    r.n_points = 99;
    assert_eq!(r.check().unwrap_err().field, "n_points");
}

#[test]
fn bad_prefixes_are_refused_with_the_reason() {
    assert!(schemas::services::domain_config("has space").unwrap_err().to_string().contains("prefix"));
    assert!(schemas::services::domain_config("").is_err());
}

#[test]
fn a_state_with_a_non_finite_value_fails_its_check_naming_the_field() {
    let mut s = PlantState::default();
    s.header.sequence = 1;
    s.check().unwrap();
    s.n_elastic = 3;
    s.elastic[2] = f64::INFINITY;
    assert_eq!(s.check().unwrap_err().field, "elastic");
    s.n_elastic = 500;
    assert_eq!(s.check().unwrap_err().field, "n_elastic");
}
