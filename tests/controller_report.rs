//! Acceptance of the shipped DRL policies through `fieldpilot eval controllers`' core:
//! 100 seeded point-to-point flights (≤ 5 m horizontal, ≤ 2 m vertical, from hover) reach
//! and stay within 0.1 m in under 10 s with under 0.3 m overshoot, 100 of 100, and pitch
//! steps settle within 1 s; the SE(3) baseline is reported on the same targets.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use fieldpilot::control::DrlCascade;
use fieldpilot::eval::controllers::{Which, run};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};

#[test]
fn shipped_policies_meet_the_acceptance_targets() {
    let model = Quadrotor::new(VehicleParams::cf2x());
    let drl = DrlCascade::shipped(model.clone());
    let report = run(&model, &drl, 1, 20, 100);
    let get = |prefix: &str, which: Which| {
        report.sections.iter().find(|(t, w, _, _)| t.starts_with(prefix) && *w == which).map(|s| s.3.clone()).unwrap()
    };
    let pitch = get("pitch", Which::Drl);
    assert_eq!(pitch.passed, pitch.n, "pitch steps settling within 1 s: {pitch:?}");
    for which in [Which::Drl, Which::DrlAxes, Which::Se3] {
        let flights = get("3-D", which);
        assert_eq!(flights.n, 100);
        assert_eq!(flights.passed, 100, "{which:?}: {flights:?}");
        assert!(flights.settling_max_s < 10.0 && flights.overshoot_max < 0.3);
        for sec in ["vertical", "horizontal"] {
            let s = get(sec, which);
            assert_eq!(s.passed, s.n, "{which:?} {sec}: {s:?}");
        }
    }
    // The same seed gives the same report.
    let again = run(&model, &drl, 1, 20, 100);
    assert_eq!(report.to_json(), again.to_json());
}
