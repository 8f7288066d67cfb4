//! The free GTM's flutter search about its trim at 9144 m (docs/model.md §16), with the
//! paper's quasi-steady strips and with unsteady ones (docs/model.md §17).

use plant::aero::StripTheory;
use plant::data::AircraftData;
use plant::dynamics::StateLayout;
use plant::flutter::{flutter_sweep, FlutterRequest};
use plant::{Model, ModelOptions};

#[test]
fn the_gtm_is_clear_of_flutter_from_150_to_290_m_s_at_9144_m_with_either_strip_theory() {
    for theory in [StripTheory::QuasiSteady, StripTheory::Unsteady] {
        let data = AircraftData::from_file_or_gtm(None).unwrap();
        let model =
            Model::build(data, ModelOptions { strip_theory: theory, ..ModelOptions::default() }).unwrap();
        let started = std::time::Instant::now();
        let a = flutter_sweep(&model, &FlutterRequest::trimmed(9144.0, 150.0, 290.0, 10.0)).unwrap();
        println!(
            "GTM, {} strips, {} states: swept in {:.2} s; crossings {:?}, divergence (body held) {:?} m/s",
            theory.name(),
            StateLayout::of(&model).len(),
            started.elapsed().as_secs_f64(),
            a.crossings,
            a.divergence_speed_m_s
        );
        for b in a.branches.iter().take(4) {
            let (first, last) = (b.roots[0], b.roots[b.roots.len() - 1]);
            println!(
                "  mode {} ({:.2} rad/s, {}): {:.3}{:+.3}i at 150 m/s, {:.3}{:+.3}i at 290 m/s",
                b.vacuum_mode, b.vacuum_rad_s, b.description, first.re, first.im, last.re, last.im
            );
        }
        assert!(a.crossings.is_empty() && a.unstable_at_lowest_speed.is_empty(), "{:?}", a.crossings);
        // Every elastic root is damped over the whole range, and the first ones more at speed.
        for b in &a.branches {
            assert!(b.roots.iter().all(|r| r.re < 0.0), "mode {}: {:?}", b.vacuum_mode, b.roots);
        }
        for b in a.branches.iter().take(4) {
            assert!(b.roots[b.roots.len() - 1].re < b.roots[0].re, "mode {}", b.vacuum_mode);
        }
        assert!(a.divergence_speed_m_s.is_some_and(|v| v > 290.0));
    }
}
