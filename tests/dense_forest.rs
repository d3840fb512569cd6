//! Issue #15: a seeded (0.7, 15) forest — the paper's densest — where the paper's controller
//! 1 parks all three vehicles in Eq. (21) equilibria in front of gaps, and fieldpilot's method
//! gets all three through without a collision. World seed 1434932655048627015 is trial 2 of
//! `fieldpilot eval --table 2 --env 0.7,15 --controller 1 --controller fieldpilot` (seed 1).

use fieldpilot::control::apf::{ApfParams, ApfVariant};
use fieldpilot::control::shaping::ShapingParams;
use fieldpilot::control::{AvoidParams, DrlCascade};
use fieldpilot::eval::experiment::{Cell, Method, Scenario, SensorChoice, fly, records_of};
use fieldpilot::sim::{Outcome, SimConfig};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};

const WORLD_SEED: u64 = 1434932655048627015;
/// Trial 10 of the same run: with the method as it was before rule 6 (the bound; escapes of
/// 2 s, not 4; a sideways gain of 0.5, not 1) vehicle 0 comes within 0.12 m of
/// cylinder 7, Eq. (23)'s repulsion pushes its target 5 m away, and it hits cylinder 13 on
/// the other side of the gap at 1.9 m/s.
const REBOUND_SEED: u64 = 3357280363461350603;

fn outcomes(params: AvoidParams) -> Vec<(Outcome, f64)> {
    outcomes_in(WORLD_SEED, params)
}

fn outcomes_in(seed: u64, params: AvoidParams) -> Vec<(Outcome, f64)> {
    let model = Quadrotor::new(VehicleParams::cf2x());
    let cascade = DrlCascade::shipped(model.clone());
    let scenario = Scenario::Crossing { d_min_m: 0.7, n: 15 };
    let world = scenario.world(0, seed).expect("the world generates");
    let cell = Cell {
        label: "t".into(),
        scenario,
        method: Method::Apf(params),
        sensor: SensorChoice::Ideal,
        max_steps: 3000,
        realism: fieldpilot::sim::Realism::OFF,
    };
    let r = fly(&model, &cascade, &cell, &world, seed).expect("APF needs no path");
    records_of(&world, &r, SimConfig::default().control_dt()).iter().map(|v| (v.outcome, v.final_speed_mps)).collect()
}

#[test]
fn controller_1_stalls_all_three_vehicles_and_fieldpilots_method_gets_them_through() {
    let paper = outcomes(AvoidParams::paper(ApfParams { variant: ApfVariant::Full, ..ApfParams::default() }));
    for (k, (o, speed)) in paper.iter().enumerate() {
        assert!(matches!(o, Outcome::TimedOut), "controller 1, vehicle {k}: {o:?}");
        assert!(*speed < 0.05, "controller 1, vehicle {k} stands still ({speed} m/s)");
    }
    let ours = outcomes(AvoidParams::fieldpilot());
    for (k, (o, _)) in ours.iter().enumerate() {
        assert!(o.is_success(), "fieldpilot, vehicle {k}: {o:?}");
    }
}

#[test]
fn rule_6_the_bound_stops_a_rebound_across_a_gap() {
    let unbounded = AvoidParams {
        shaping: AvoidParams::fieldpilot().shaping.map(|fp| ShapingParams {
            bound_share: 0.0,
            target_speed_max_mps: 0.0,
            brake_max_share: 1.0,
            escape_time_s: 2.0,
            side_gain: 0.5,
            // (and before rule 7)
            cruise_clip_m: 0.0,
            ..fp
        }),
        ..AvoidParams::fieldpilot()
    };
    let before = outcomes_in(REBOUND_SEED, unbounded);
    assert!(matches!(before[0].0, Outcome::Collided { .. }), "without the bound vehicle 0 rebounds: {:?}", before[0]);
    let ours = outcomes_in(REBOUND_SEED, AvoidParams::fieldpilot());
    for (k, (o, _)) in ours.iter().enumerate() {
        assert!(o.is_success(), "fieldpilot, vehicle {k}: {o:?}");
    }
}
