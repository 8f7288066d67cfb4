//! Every validation rule of the data loader refuses bad data with the file, the component and
//! the field named (issue: plant core).

use plant::data::{AircraftData, DataError, GTM_NOTIONAL_JSON};
use serde_json::{json, Value};

const SOURCE: &str = "edited.json";

fn gtm_value() -> Value {
    serde_json::from_str(GTM_NOTIONAL_JSON).expect("shipped data is valid JSON")
}

/// Loads the GTM data after `edit`, expecting a refusal.
fn refuse(edit: impl FnOnce(&mut Value)) -> DataError {
    let mut v = gtm_value();
    edit(&mut v);
    AircraftData::from_json_str(&v.to_string(), SOURCE).expect_err("edited data must be refused")
}

fn assert_names(e: &DataError, component: Option<&str>, field: &str, reason_part: &str) {
    assert_eq!(e.source, SOURCE, "{e}");
    assert_eq!(e.component.as_deref(), component, "{e}");
    assert_eq!(e.field, field, "{e}");
    assert!(e.reason.contains(reason_part), "reason of '{e}' should mention '{reason_part}'");
    let shown = e.to_string();
    assert!(shown.contains(SOURCE) && shown.contains(field), "{shown}");
    if let Some(c) = component {
        assert!(shown.contains(c), "{shown}");
    }
}

#[test]
fn shipped_data_set_loads() {
    let data = plant::sample::gtm().expect("shipped data set is valid");
    let names: Vec<&str> = data.components.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(
        names,
        ["fuselage", "right_wing", "left_wing", "right_stabilizer", "left_stabilizer", "vertical_stabilizer"]
    );
    assert_eq!(data.components[5].aero.as_ref().map(|a| a.incidence), Some(0.0), "absent incidence is 0");
    let fc = data.flight_condition.expect("the GTM states its trim point");
    assert_eq!((fc.mach, fc.altitude_m), (0.8, 9144.0));
}

#[test]
fn missing_field_is_refused() {
    let e = refuse(|v| {
        v["components"][1].as_object_mut().unwrap().remove("length");
    });
    assert_names(&e, Some("right_wing"), "length", "missing");
    let e = refuse(|v| {
        v["components"][3]["sections"][1].as_object_mut().unwrap().remove("GJ");
    });
    assert_names(&e, Some("right_stabilizer"), "sections[1].GJ", "missing");
}

#[test]
fn unknown_field_is_refused() {
    let e = refuse(|v| v["components"][2]["sections"][0]["EJ"] = json!(1.0));
    assert_names(&e, Some("left_wing"), "sections[0].EJ", "unknown field");
    let e = refuse(|v| v["components"][5]["aero"]["cl_alfa"] = json!(3.5));
    assert_names(&e, Some("vertical_stabilizer"), "aero.cl_alfa", "unknown field");
    let e = refuse(|v| v["wingspan"] = json!(38.0));
    assert_names(&e, None, "wingspan", "unknown field");
}

#[test]
fn non_positive_length_mass_and_stiffness_are_refused() {
    let e = refuse(|v| v["components"][0]["length"] = json!(0.0));
    assert_names(&e, Some("fuselage"), "length", "positive");
    let e = refuse(|v| v["components"][1]["sections"][2]["m"] = json!(-3.0));
    assert_names(&e, Some("right_wing"), "sections[2].m", "positive");
    let e = refuse(|v| v["components"][1]["lumped"][0]["mass"] = json!(0.0));
    assert_names(&e, Some("right_wing"), "lumped[0].mass", "positive");
    let e = refuse(|v| v["components"][4]["sections"][0]["EI"] = json!(0.0));
    assert_names(&e, Some("left_stabilizer"), "sections[0].EI", "positive");
    let e = refuse(|v| v["components"][5]["sections"][2]["GJ"] = json!(-1.0e6));
    assert_names(&e, Some("vertical_stabilizer"), "sections[2].GJ", "positive");
}

#[test]
fn nan_and_infinity_are_refused_by_field() {
    for literal in ["NaN", "Infinity", "-Infinity"] {
        let mut v = gtm_value();
        v["components"][2]["sections"][3]["EI"] = json!(123456.5);
        let text = v.to_string().replace("123456.5", literal);
        let e = AircraftData::from_json_str(&text, SOURCE).expect_err("non-finite must be refused");
        assert_names(&e, Some("left_wing"), "sections[3].EI", "finite");
    }
    let mut v = gtm_value();
    v["components"][1]["root"][2] = json!(123456.5);
    let text = v.to_string().replace("123456.5", "NaN");
    let e = AircraftData::from_json_str(&text, SOURCE).expect_err("NaN root");
    assert_names(&e, Some("right_wing"), "root[2]", "finite");
}

#[test]
fn unknown_parent_is_refused() {
    let e = refuse(|v| v["components"][3]["parent"] = json!("fuselag"));
    assert_names(&e, Some("right_stabilizer"), "parent", "unknown component 'fuselag'");
}

#[test]
fn attachment_cycles_and_missing_root_are_refused() {
    let e = refuse(|v| {
        v["components"][0]["parent"] = json!("right_wing");
        v["components"][0]["station"] = json!(1.0);
    });
    assert!(e.reason.contains("cycle") && e.field == "parent", "{e}");
}

#[test]
fn station_outside_parent_is_refused() {
    let e = refuse(|v| v["components"][1]["station"] = json!(46.5));
    assert_names(&e, Some("right_wing"), "station", "outside the parent 'fuselage'");
    let e = refuse(|v| v["components"][5]["station"] = json!(-0.1));
    assert_names(&e, Some("vertical_stabilizer"), "station", "outside");
    let e = refuse(|v| v["components"][1]["lumped"][0]["x"] = json!(21.0));
    assert_names(&e, Some("right_wing"), "lumped[0].x", "outside the beam");
}

#[test]
fn section_table_must_increase_from_zero_to_one() {
    let e = refuse(|v| v["components"][0]["sections"][2]["x"] = json!(0.15));
    assert_names(&e, Some("fuselage"), "sections[2].x", "does not increase");
    let e = refuse(|v| v["components"][0]["sections"][0]["x"] = json!(0.01));
    assert_names(&e, Some("fuselage"), "sections[0].x", "start at x = 0");
    let e = refuse(|v| v["components"][3]["sections"][2]["x"] = json!(0.95));
    assert_names(&e, Some("right_stabilizer"), "sections[2].x", "end at x = 1");
    let e = refuse(|v| {
        let s = v["components"][3]["sections"].as_array_mut().unwrap();
        s.truncate(1);
    });
    assert_names(&e, Some("right_stabilizer"), "sections", "two rows");
}

#[test]
fn unknown_control_input_is_refused() {
    let e = refuse(|v| v["components"][1]["aero"]["surfaces"][0]["input"] = json!("flap"));
    assert_names(&e, Some("right_wing"), "aero.surfaces[0].input", "unknown control input 'flap'");
}

#[test]
fn wrong_types_and_lifting_beams_without_chord_are_refused() {
    let e = refuse(|v| v["components"][1]["length"] = json!("20 m"));
    assert_names(&e, Some("right_wing"), "length", "expected a number");
    let e = refuse(|v| v["components"][1]["root"] = json!([27.0, 0.0]));
    assert_names(&e, Some("right_wing"), "root", "3 numbers");
    let e = refuse(|v| {
        v["components"][4]["sections"][1].as_object_mut().unwrap().remove("chord");
    });
    assert_names(&e, Some("left_stabilizer"), "sections[1].chord", "aero data");
}

#[test]
fn duplicate_names_and_bad_thrust_shares_are_refused() {
    let e = refuse(|v| v["components"][2]["name"] = json!("right_wing"));
    assert!(e.reason.contains("duplicate name 'right_wing'"), "{e}");
    let e = refuse(|v| v["components"][1]["lumped"][0]["thrust_share"] = json!(0.7));
    assert!(e.reason.contains("add up to"), "{e}");
}

#[test]
fn errors_name_the_file_they_came_from() {
    let dir = std::env::temp_dir().join(format!("gtm-data-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("broken.json");
    let mut v = gtm_value();
    v["components"][1]["sections"][0]["EI"] = json!(-1.0);
    std::fs::write(&path, v.to_string()).unwrap();
    let e = AircraftData::from_file(&path).expect_err("refused");
    assert_eq!(e.source, path.display().to_string());
    assert!(e.to_string().starts_with(&path.display().to_string()), "{e}");
    std::fs::write(&path, "{ \"name\": ").unwrap();
    let e = AircraftData::from_file(&path).expect_err("syntax error");
    assert!(e.reason.contains("not valid JSON") && e.reason.contains("line 1"), "{e}");
    let e = AircraftData::from_file(&dir.join("absent.json")).expect_err("missing file");
    assert!(e.reason.contains("cannot read"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_centre_of_mass_off_the_axis_is_checked() {
    // The fuselage has no chord: an offset, a fraction of it, has nothing to scale.
    let e = refuse(|v| v["components"][0]["sections"][1]["cg_aft_of_ea"] = json!(0.1));
    assert_names(&e, Some("fuselage"), "sections[1].cg_aft_of_ea", "chord");
    let e = refuse(|v| v["components"][1]["sections"][0]["cg_aft_of_ea"] = json!(-0.6));
    assert_names(&e, Some("right_wing"), "sections[0].cg_aft_of_ea", "half a chord");
    // ix about the elastic axis includes the offset mass's m d².
    let e = refuse(|v| {
        v["components"][1]["sections"][0]["cg_aft_of_ea"] = json!(0.4);
        v["components"][1]["sections"][0]["ix"] = json!(100.0);
    });
    assert_names(&e, Some("right_wing"), "sections[0].cg_aft_of_ea", "m d²");
    // The shipped sample wings load, the Goland wing with its offset.
    let goland = plant::sample::goland();
    let s = goland.components[0].section_at(0.5);
    assert!((s.cg_offset_m() - 0.18288).abs() < 1e-12, "{}", s.cg_offset_m());
    assert_eq!(plant::sample::hale_wing().components[0].section_at(0.5).cg_offset_m(), 0.0);
}
