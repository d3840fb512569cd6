//! Issue #29: worlds fieldpilot's method alone fails and the planning layer above it passes —
//! a wall across the way with its one door out of sensing range of where the vehicle meets
//! the wall, and U and L pockets open towards the vehicle. The worlds are the families' own
//! (`fieldpilot world --scenario wall --doors 1 --seed 102`, `--scenario pocket --pocket u
//! --seed 101`, `--pocket l --seed 103`), flown in-process on the ideal proximity, truth, 60 s.

mod common;

use fieldpilot::control::AvoidParams;
use fieldpilot::control::planner::PlanParams;
use fieldpilot::sim::{Outcome, Realism};
use fieldpilot::world::families::{Family, PocketShape};

fn outcome(family: Family, seed: u64, params: AvoidParams) -> (Outcome, f64) {
    let v = common::fly_family(family, seed, params, Realism::OFF);
    (v[0].outcome, v[0].min_clearance_m)
}

fn planned() -> AvoidParams {
    AvoidParams { plan: Some(PlanParams::default()), ..AvoidParams::fieldpilot() }
}

fn check(family: Family, seed: u64) {
    let (alone, _) = outcome(family, seed, AvoidParams::fieldpilot());
    assert!(matches!(alone, Outcome::TimedOut), "{family:?} seed {seed}: the method alone: {alone:?}");
    let (with, clearance) = outcome(family, seed, planned());
    assert!(with.is_success(), "{family:?} seed {seed}: with the planner: {with:?}");
    assert!(clearance > 0.1, "{family:?} seed {seed}: clearance {clearance} m");
}

#[test]
fn the_door_of_a_wall_is_found() {
    check(Family::Wall { doors: 1 }, 102);
}

#[test]
fn a_u_pocket_is_backed_out_of() {
    check(Family::Pocket { shape: PocketShape::U }, 101);
}

#[test]
fn an_l_pocket_is_backed_out_of() {
    check(Family::Pocket { shape: PocketShape::L }, 103);
}

#[test]
fn in_an_l_buildings_notch_both_faces_are_read_and_nothing_is_hit() {
    // Held-out buildings world 1 of seed 9's table (`fieldpilot world --scenario buildings
    // --seed 5795254307287872594`): vehicle 0 entered the notch of an L-shaped building,
    // bounced between its two faces faster each time and hit one at 14.67 s while the ideal
    // sensor read only the nearer face. Read both, no vehicle hits anything, with the planner
    // or without; the planner takes vehicle 0 out of the notch to its goal (alone it times out
    // there, 8.9 m short).
    let family = Family::Buildings { n: 8, d_min_m: 0.7 };
    for (params, planner) in [(planned(), true), (AvoidParams::fieldpilot(), false)] {
        let v = common::fly_family(family, 5795254307287872594, params, Realism::OFF);
        let outcomes: Vec<_> = v.iter().map(|r| r.outcome).collect();
        assert!(v.iter().all(|r| r.min_clearance_m > 0.0), "{outcomes:?}");
        assert!(!planner || outcomes.iter().all(|o| o.is_success()), "{outcomes:?}");
    }
}
