//! The scenario's `[fault]` section, applied by the plant only: elevator effectiveness, wing
//! stiffness, CG shift, right-wing outboard lift loss and input delay, each checked against
//! what its physics predicts. Every check prints the figures it measured.

use std::path::Path;

use nalgebra::{DVector, Vector3};
use plant::data::{AircraftData, AircraftFault};
use plant::dynamics::{force_balance, Controls, Environment, Scratch};
use plant::modal::{describe_modes, vacuum_modes, Displacement, Symmetry};
use plant::sim::scenario::Scenario;
use plant::sim::{prepare, run, ControlDelay, Prepared};
use plant::{sample, Model, ModelOptions};

/// A one-second scenario on the full n = 5 GTM with `extra` TOML appended.
fn scenario(extra: &str) -> Scenario {
    let text = format!("duration_s = 1.0\n[output]\nplots = false\n{extra}");
    Scenario::from_toml_str(&text, "test scenario").unwrap()
}

fn prepared(extra: &str) -> Prepared {
    prepare(scenario(extra), "test scenario", Path::new(".")).unwrap()
}

fn rejected(extra: &str) -> (String, String) {
    let text = format!("duration_s = 1.0\n{extra}");
    let e = Scenario::from_toml_str(&text, "test scenario").unwrap_err();
    (e.field, e.reason)
}

#[test]
fn fault_values_out_of_range_are_refused_with_the_field() {
    for (toml, field) in [
        ("[fault]\nelevator_effectiveness = 0.0", "fault.elevator_effectiveness"),
        ("[fault]\nelevator_effectiveness = 1.5", "fault.elevator_effectiveness"),
        ("[fault]\nwing_stiffness_factor = nan", "fault.wing_stiffness_factor"),
        ("[fault]\ncg_shift_mac = -0.25", "fault.cg_shift_mac"),
        ("[fault]\nright_wing_outboard_lift_loss = 1.0", "fault.right_wing_outboard_lift_loss"),
        ("[fault]\noutboard_from = 1.0", "fault.outboard_from"),
        ("[fault]\ninput_delay_s = 0.6", "fault.input_delay_s"),
        ("[fault]\ninput_delay_s = 0.0505", "fault.input_delay_s"),
    ] {
        let (f, reason) = rejected(toml);
        assert_eq!(f, field, "{toml}: {reason}");
        println!("{toml:?}: {reason}");
    }
    let (_, reason) = rejected("[fault]\nelevator_efectiveness = 0.5");
    assert!(reason.contains("unknown field"), "{reason}");
    // 0.05 s is 50 periods at the default 1 kHz, but 15.625 periods at 312.5 Hz.
    assert!(Scenario::from_toml_str("duration_s = 1.0\n[fault]\ninput_delay_s = 0.05", "t").is_ok());
    let (f, _) = rejected("[integrator]\ncoupling_rate_hz = 312.5\n[fault]\ninput_delay_s = 0.05");
    assert_eq!(f, "fault.input_delay_s");
}

#[test]
fn lift_factor_segments_in_a_data_file_are_checked_by_field() {
    let with_segment = |segment: serde_json::Value| {
        let mut json: serde_json::Value = serde_json::from_str(plant::data::GTM_NOTIONAL_JSON).unwrap();
        let wing = json["components"].as_array_mut().unwrap().iter_mut().find(|c| c["name"] == "right_wing");
        wing.unwrap()["aero"]["lift_factor"] = serde_json::json!([segment]);
        AircraftData::from_json_str(&json.to_string(), "test.json")
    };
    let good = with_segment(serde_json::json!({"from": 0.5, "to": 1.0, "factor": 0.75})).unwrap();
    let wing = &good.components[good.component_index("right_wing").unwrap()];
    assert_eq!(wing.aero.as_ref().unwrap().lift_factor_at(0.7), 0.75);
    assert_eq!(wing.aero.as_ref().unwrap().lift_factor_at(0.3), 1.0);
    for (segment, field) in [
        (serde_json::json!({"from": 0.6, "to": 0.4, "factor": 0.5}), "aero.lift_factor[0].to"),
        (serde_json::json!({"from": 0.2, "to": 0.4, "factor": -0.5}), "aero.lift_factor[0].factor"),
        (serde_json::json!({"from": 0.2, "to": 1.4, "factor": 0.5}), "aero.lift_factor[0].to"),
        (serde_json::json!({"from": 0.2, "to": 0.4, "factr": 0.5}), "aero.lift_factor[0].factor"),
        (serde_json::json!({"from": 0.2, "to": 0.4, "factor": 0.5, "x": 1}), "aero.lift_factor[0].x"),
    ] {
        let e = with_segment(segment).unwrap_err();
        assert_eq!((e.field.as_str(), e.component.as_deref()), (field, Some("right_wing")), "{e}");
    }
}

#[test]
fn a_scenario_without_fault_flies_the_nominal_data() {
    let p = prepared("");
    assert!(p.fault.aircraft.is_none() && p.fault.input_delay_steps == 0);
    assert_eq!(p.model.data, sample::gtm().unwrap());
}

#[test]
fn half_elevator_effectiveness_doubles_the_trim_deflection() {
    let nominal = prepared("");
    let faulty = prepared("[fault]\nelevator_effectiveness = 0.5");
    let (d0, d1) = (nominal.trim.controls.elevator_rad, faulty.trim.controls.elevator_rad);
    println!("trim elevator: nominal {d0:.6} rad, k = 0.5: {d1:.6} rad, ratio {:.4}", d1 / d0);
    assert!((d1 / d0 - 2.0).abs() < 0.05 * 2.0, "ratio {}", d1 / d0);
    // The rest of the trim barely moves: the tail carries the same lift.
    assert!((faulty.trim.theta_rad - nominal.trim.theta_rad).abs() < 1e-3);
}

/// The lowest symmetric mode in which the wings hold at least a fifth of the strain energy.
fn first_symmetric_wing_bending_hz(model: &Model) -> f64 {
    let modes = vacuum_modes(model).unwrap();
    let wing_bending = |shares: &[plant::modal::EnergyShare]| -> f64 {
        shares
            .iter()
            .filter(|s| s.component.ends_with("_wing") && s.displacement == Displacement::Bending)
            .map(|s| s.share)
            .sum()
    };
    describe_modes(model, &modes)
        .iter()
        .find(|d| !d.rigid && d.symmetry == Symmetry::Symmetric && wing_bending(&d.shares) >= 0.2)
        .map(|d| d.frequency_hz)
        .unwrap()
}

#[test]
fn softer_wings_lower_the_frequencies_by_at_most_the_square_root() {
    let k: f64 = 0.7;
    let nominal = prepared("");
    let faulty = prepared("[fault]\nwing_stiffness_factor = 0.7");
    let f = |m: &Model| vacuum_modes(m).unwrap().frequencies_hz();
    let (f0, f1) = (f(&nominal.model), f(&faulty.model));
    println!("first elastic mode: nominal {:.4} Hz, k = 0.7: {:.4} Hz", f0[6], f1[6]);
    // K' = K − (1 − k) K_wings lies between k K and K, so every eigenvalue lies between kλ and λ.
    for j in 6..f0.len() {
        assert!(f1[j] <= f0[j] * (1.0 + 1e-9), "mode {}: {} > {}", j + 1, f1[j], f0[j]);
        assert!(f1[j] >= k.sqrt() * f0[j] * 0.98, "mode {}: {} < √k {}", j + 1, f1[j], f0[j]);
    }
    assert!(f1[6] < f0[6] * 0.999);
    let (w0, w1) =
        (first_symmetric_wing_bending_hz(&nominal.model), first_symmetric_wing_bending_hz(&faulty.model));
    println!("first symmetric wing-bending mode: nominal {w0:.4} Hz, k = 0.7: {w1:.4} Hz");
    assert!(w1 < w0 && w1 >= k.sqrt() * w0 * 0.98, "{w0} → {w1}");
}

#[test]
fn the_cg_moves_aft_by_the_requested_share_of_the_mac_at_constant_mass() {
    let nominal = prepared("");
    let wing = &nominal.model.data.components[nominal.model.data.component_index("right_wing").unwrap()];
    let mac = wing.mean_aerodynamic_chord().unwrap();
    println!("right wing mean aerodynamic chord {mac:.4} m");
    let properties = |p: &Prepared| p.model.structure.mass.mass_properties(&DVector::zeros(p.model.n_e()));
    let before = properties(&nominal);
    for s in [0.2, -0.15] {
        let faulty = prepared(&format!("[fault]\ncg_shift_mac = {s}"));
        let after = properties(&faulty);
        let moved_aft = before.cg_m.x - after.cg_m.x; // body x points forward
        println!(
            "cg_shift_mac {s}: CG x {:.4} m → {:.4} m, aft by {moved_aft:.5} m (s c̄ = {:.5} m); mass {:.6} → {:.6} kg; \
             trim θ {:.5} → {:.5} rad, δe {:.5} → {:.5} rad",
            before.cg_m.x,
            after.cg_m.x,
            s * mac,
            before.mass_kg,
            after.mass_kg,
            nominal.trim.theta_rad,
            faulty.trim.theta_rad,
            nominal.trim.controls.elevator_rad,
            faulty.trim.controls.elevator_rad
        );
        assert!((moved_aft - s * mac).abs() < 0.01 * (s * mac).abs(), "{moved_aft} vs {}", s * mac);
        assert!((after.mass_kg - before.mass_kg).abs() < 1e-9 * before.mass_kg);
        assert!((after.cg_m.y - before.cg_m.y).abs() < 1e-9 && (after.cg_m.z - before.cg_m.z).abs() < 1e-9);
    }
}

/// Aerodynamic (and thrust) loads at a state, gravity off: thrust acts along body x at the
/// engines, so it has no rolling moment.
fn loads_without_gravity(model: &Model, x: &DVector<f64>, u: &Controls) -> (Vector3<f64>, Vector3<f64>) {
    let env = Environment { gravity: false, ..Environment::default() };
    let mut scratch = Scratch::new(model);
    force_balance(model, x, u, &env, 0.0, &mut scratch).unwrap();
    (scratch.loads().force, scratch.loads().moment)
}

#[test]
fn outboard_lift_loss_scales_the_right_wing_strips_only() {
    let nominal = prepared("");
    let faulty = prepared("[fault]\nright_wing_outboard_lift_loss = 0.25");
    let data = &faulty.model.data;
    let right = data.component_index("right_wing").unwrap();
    let wing = &data.components[right];
    let axis = faulty.model.structure.skeleton.beams[right].e_x();
    let strips = &faulty.model.aero;
    let reference = &nominal.model.aero.coefficients;
    let (mut outboard, mut inboard) = (0, 0);
    for k in 0..strips.len() {
        let c = &strips.coefficients[k];
        let beam = strips.beam[k];
        let same_beam = nominal.model.aero.beam.iter().position(|b| *b == beam).unwrap();
        let healthy = &reference[same_beam];
        let xi = strips.p0[k].y / (axis.y * wing.length);
        let factor = if beam == right && xi > 0.5 { 0.75 } else { 1.0 };
        outboard += usize::from(factor < 1.0);
        inboard += usize::from(beam == right && factor == 1.0);
        assert_eq!((c.cd0, c.cd_alpha), (healthy.cd0, healthy.cd_alpha), "drag unchanged");
        assert!((c.cl_alpha - factor * healthy.cl_alpha).abs() < 1e-12, "strip {k} at {xi}");
        assert!((c.cl0 - factor * healthy.cl0).abs() < 1e-12, "strip {k} at {xi}");
        let aileron =
            if beam == right && (0.72..=0.95).contains(&xi) { -1.2 * factor } else { c.cl_delta[0] };
        assert!((c.cl_delta[0] - aileron).abs() < 1e-12, "strip {k} at {xi}");
    }
    println!("right wing: {outboard} strips at 0.75 lift, {inboard} healthy");
    assert!(outboard > 0 && inboard > 0);
}

#[test]
fn outboard_lift_loss_rolls_right_wing_down_and_cuts_its_lift() {
    let f = 0.25;
    let nominal = prepared("");
    let faulty = prepared(&format!("[fault]\nright_wing_outboard_lift_loss = {f}"));
    let (x, u) = (&faulty.trim.state, &faulty.trim.controls);
    let (_, moment) = loads_without_gravity(&faulty.model, x, u);
    let (_, healthy) = loads_without_gravity(&nominal.model, &nominal.trim.state, &nominal.trim.controls);
    println!(
        "rolling moment at trim: nominal {:.3e} N m, lift loss {f}: {:.4e} N m (positive: right wing down)",
        healthy.x, moment.x
    );
    assert!(moment.x > 1e3 && healthy.x.abs() < 1e-6 * moment.x, "{} vs {}", moment.x, healthy.x);

    // The right wing alone (aero removed elsewhere), nominal and faulty, at the nominal trim.
    let right_wing_only = |fault: &AircraftFault| {
        let mut data = fault.apply(&sample::gtm().unwrap()).unwrap();
        for c in data.components.iter_mut().filter(|c| c.name != "right_wing") {
            c.aero = None;
        }
        Model::build(data, ModelOptions::default()).unwrap()
    };
    let lift = |model: &Model| -loads_without_gravity(model, &nominal.trim.state, &nominal.trim.controls).0.z;
    let l0 = lift(&right_wing_only(&AircraftFault::NONE));
    let l1 =
        lift(&right_wing_only(&AircraftFault { right_wing_outboard_lift_loss: f, ..AircraftFault::NONE }));
    let drop = 1.0 - l1 / l0;
    // The outboard share of the right wing's planform beyond 0.5 L, as a loose expectation.
    let wing = &nominal.model.data.components[nominal.model.data.component_index("right_wing").unwrap()];
    let chord = |xi: f64| wing.section_at(xi).chord.unwrap();
    let area = |a: f64, b: f64| {
        (0..1000).map(|i| chord(a + (b - a) * (i as f64 + 0.5) / 1000.0)).sum::<f64>() * (b - a)
    };
    let share = area(0.5, 1.0) / area(wing.aero.as_ref().unwrap().strips_from, 1.0);
    println!(
        "right wing lift at nominal trim {l0:.1} N → {l1:.1} N: −{:.2} % (f × outboard area share {:.3} = {:.2} %)",
        100.0 * drop,
        share,
        100.0 * f * share
    );
    assert!(drop > 0.5 * f * share && drop < 1.2 * f * share, "drop {drop}, share {share}");
}

#[test]
fn the_delay_line_returns_the_controls_of_whole_periods_earlier() {
    let trim = Controls { thrust_n: 1.0, ..Controls::default() };
    let at = |k: usize| Controls { elevator_rad: k as f64, ..trim };
    let mut none = ControlDelay::new(0, trim);
    assert_eq!(none.pass(at(3)), at(3));
    let mut three = ControlDelay::new(3, trim);
    let out: Vec<Controls> = (0..8).map(|k| three.pass(at(k))).collect();
    assert_eq!(&out[..3], &[trim; 3]);
    for (k, u) in out.iter().enumerate().skip(3) {
        assert_eq!(*u, at(k - 3));
    }
}

#[test]
fn an_input_delay_shifts_the_elevator_step_response_by_exactly_tau() {
    let step = "[model]\nn = 3\n[output]\nlog_rate_hz = 1000.0\nplots = false\n\
                [[input]]\ncontrol = \"elevator\"\nshape = \"step\"\nstart_s = 0.3\namplitude = 0.01\n";
    let fly = |fault: &str| {
        let text = format!("duration_s = 1.0\n{step}{fault}");
        let p = prepare(Scenario::from_toml_str(&text, "t").unwrap(), "t", Path::new(".")).unwrap();
        run(&p, &mut |_| {}).unwrap().0
    };
    let nominal = fly("");
    let delayed = fly("[fault]\ninput_delay_s = 0.05");
    let shift = 50; // rows: 0.05 s at one row per 1 ms coupling period
    let column = |log: &plant::sim::Log, name: &str| log.column(name).unwrap();
    let (e0, e1) = (column(&nominal, "elevator_rad"), column(&delayed, "elevator_rad"));
    let (q0, q1) = (column(&nominal, "q_rad_s"), column(&delayed, "q_rad_s"));
    let time = column(&nominal, "time_s");
    let first_change = |e: &[f64]| e.iter().position(|v| *v != e[0]).unwrap();
    println!(
        "elevator step reaches the integrator at {:.3} s nominal, {:.3} s with a 0.05 s delay",
        time[first_change(&e0)],
        time[first_change(&e1)]
    );
    assert_eq!(first_change(&e1), first_change(&e0) + shift);
    assert!(e1[..shift].iter().all(|v| *v == e0[0]), "the trim elevator before the delay has passed");
    assert_eq!(&e1[shift..], &e0[..e0.len() - shift]);
    let peak = q0.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let worst = (shift..q1.len()).map(|k| (q1[k] - q0[k - shift]).abs()).fold(0.0, f64::max);
    println!(
        "pitch-rate peak {peak:.3e} rad/s; largest difference from the shifted nominal {worst:.2e} rad/s"
    );
    assert!(peak > 1e-4 && worst < 1e-6 * peak, "worst {worst}, peak {peak}");
}

#[test]
fn the_plant_data_reader_still_gives_the_nominal_gtm() {
    // Faults never reach AircraftData::from_file_or_gtm (the controller's path).
    let read = AircraftData::from_file_or_gtm(None).unwrap();
    assert_eq!(read, sample::gtm().unwrap());
    assert!(read.components.iter().filter_map(|c| c.aero.as_ref()).all(|a| a.lift_factor.is_empty()));
}
