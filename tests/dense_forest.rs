//! Issue #15: a seeded (0.7, 15) forest — the paper's densest — where the paper's controller
//! 1 parks all three vehicles in Eq. (21) equilibria in front of gaps, and fieldpilot's method
//! gets all three through without a collision. World seed 1434932655048627015 is trial 2 of
//! `fieldpilot eval --table 2 --env 0.7,15 --controller 1 --controller fieldpilot` (seed 1).

use fieldpilot::control::DrlCascade;
use fieldpilot::control::apf::{ApfParams, ApfVariant};
use fieldpilot::eval::experiment::{Cell, Method, Scenario, SensorChoice, fly, records_of};
use fieldpilot::sim::{Outcome, SimConfig};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};

const WORLD_SEED: u64 = 1434932655048627015;

fn outcomes(params: ApfParams) -> Vec<(Outcome, f64)> {
    let model = Quadrotor::new(VehicleParams::cf2x());
    let cascade = DrlCascade::shipped(model.clone());
    let scenario = Scenario::Crossing { d_min_m: 0.7, n: 15 };
    let world = scenario.world(WORLD_SEED).expect("the world generates");
    let cell =
        Cell { label: "t".into(), scenario, method: Method::Apf(params), sensor: SensorChoice::Ideal, max_steps: 3000 };
    let r = fly(&model, &cascade, &cell, &world, WORLD_SEED).expect("APF needs no path");
    records_of(&world, &r, SimConfig::default().control_dt()).iter().map(|v| (v.outcome, v.final_speed_mps)).collect()
}

#[test]
fn controller_1_stalls_all_three_vehicles_and_fieldpilots_method_gets_them_through() {
    let paper = outcomes(ApfParams { variant: ApfVariant::Full, ..ApfParams::default() });
    for (k, (o, speed)) in paper.iter().enumerate() {
        assert!(matches!(o, Outcome::TimedOut), "controller 1, vehicle {k}: {o:?}");
        assert!(*speed < 0.05, "controller 1, vehicle {k} stands still ({speed} m/s)");
    }
    let ours = outcomes(ApfParams::fieldpilot());
    for (k, (o, _)) in ours.iter().enumerate() {
        assert!(o.is_success(), "fieldpilot, vehicle {k}: {o:?}");
    }
}
