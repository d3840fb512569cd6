//! Issue #29, item 3: worlds the method lost to a late, noisy estimate and to wind, and rules 8
//! (the late estimate flown forward to now) and 9 (the disturbance observer) pass. Flown
//! in-process on the ideal proximity, 60 s, the families' own worlds (`fieldpilot world
//! --scenario corridor --seed S`), under the `uwb` preset (40 ms late) and 2 m/s of gusting
//! wind from the north; judged on the true state.

mod common;

use fieldpilot::control::AvoidParams;
use fieldpilot::control::shaping::ShapingParams;
use fieldpilot::estimate::{EstimateParams, EstimatePreset};
use fieldpilot::sim::{Outcome, Realism};
use fieldpilot::wind::WindParams;
use fieldpilot::world::families::Family;

fn outcomes(family: Family, seed: u64, params: AvoidParams, realism: Realism) -> Vec<(Outcome, f64)> {
    common::fly_family(family, seed, params, realism).iter().map(|v| (v.outcome, v.final_error_m)).collect()
}

/// fieldpilot's method with rules 8 and 9 set as given.
fn method(predict: bool, observe_s: f64) -> AvoidParams {
    AvoidParams {
        shaping: AvoidParams::fieldpilot().shaping.map(|s| ShapingParams { predict, observe_s, ..s }),
        ..AvoidParams::fieldpilot()
    }
}

fn uwb() -> Realism {
    Realism { estimate: EstimateParams::preset(EstimatePreset::Uwb), wind: None }
}

#[test]
fn the_defaults_are_rules_8_and_9_on() {
    let s = AvoidParams::fieldpilot().shaping.expect("the method shapes");
    assert!(s.predict);
    assert_eq!(s.observe_s, 1.0);
}

#[test]
fn rule_8_takes_a_corridor_lost_to_the_uwb_delay_to_its_end() {
    for seed in [101, 104] {
        let (before, _) = outcomes(Family::Corridor, seed, method(false, 0.0), uwb())[0];
        assert!(matches!(before, Outcome::Collided { .. }), "corridor {seed}, rules 8 and 9 off: {before:?}");
        let (after, _) = outcomes(Family::Corridor, seed, method(true, 1.0), uwb())[0];
        assert!(after.is_success(), "corridor {seed}, the method as it is: {after:?}");
    }
}

#[test]
fn rule_9_reaches_a_goal_that_the_wind_held_the_vehicle_off() {
    let realism = Realism { estimate: EstimateParams::TRUTH, wind: Some(WindParams::new(2.0, 0.0)) };
    let family = Family::Wall { doors: 2 };
    let (before, _) = outcomes(family, 109, method(true, 0.0), realism)[0];
    assert!(matches!(before, Outcome::TimedOut), "rule 9 off: {before:?}");
    let (after, _) = outcomes(family, 109, method(true, 1.0), realism)[0];
    assert!(after.is_success(), "the method as it is: {after:?}");
}

#[test]
fn with_the_truth_in_still_air_rules_8_and_9_change_nothing_to_the_bit() {
    // The model is the vehicle there: the observer's one-step flight is the simulator's step
    // and what it sees is exactly zero, and there is no delay to fly through.
    let on = outcomes(Family::Mixed { d_min_m: 0.5, n: 24 }, 101, method(true, 1.0), Realism::OFF);
    let off = outcomes(Family::Mixed { d_min_m: 0.5, n: 24 }, 101, method(false, 0.0), Realism::OFF);
    assert_eq!(on, off);
}
