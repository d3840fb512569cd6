//! The planner's decisions, each on the geometry that sets it off.

use super::*;
use crate::control::local_map::MapParams;
use crate::sensors::ObstacleId;

const DT: f64 = 0.02;

fn flat(x: f64, y: f64) -> ProximityReading {
    ProximityReading {
        id: ObstacleId::Box(0),
        closest_point_m: Vec3::new(x, y, 1.0),
        horizontal_distance_m: 1.0,
        surface_radius_m: f64::INFINITY,
    }
}

/// A wall along x = `x` from y = `y0` to `y1`, as foot points every 5 cm.
fn wall(x: f64, y0: f64, y1: f64) -> Vec<ProximityReading> {
    let n = ((y1 - y0) / 0.05).round() as usize;
    (0..=n).map(|k| flat(x, y0 + (y1 - y0) * k as f64 / n as f64)).collect()
}

/// The walls here are drawn as dense foot points, so each is its point alone (a flat
/// reading's segment is for the one closest point a box gives).
fn planner() -> Planner {
    let map = MapParams { flat_half_m: 0.0, ..MapParams::default() };
    Planner::try_new(PlanParams { map, ..PlanParams::default() }).unwrap()
}

/// `secs` of steps standing at `at` (a stalled field), sensing `r`: the last subgoal.
fn stand(p: &mut Planner, at: (f64, f64), r: &[ProximityReading], goal: &Vec3, secs: f64) -> Vec3 {
    let at = Vec3::new(at.0, at.1, 1.0);
    let mut sub = *goal;
    for _ in 0..(secs / DT).round() as usize {
        sub = p.step(&at, r, 0.0, 2.0, goal, DT);
    }
    sub
}

fn mode(p: &Planner) -> PlanMode {
    p.last().unwrap().mode
}

#[test]
fn while_the_field_makes_progress_the_goal_is_flown_to_directly() {
    // A wall ahead, and the vehicle closing on the goal at 0.5 m/s: the field's business.
    let mut p = planner();
    let goal = Vec3::new(6.0, 0.0, 1.0);
    let r = wall(2.0, -3.0, 3.0);
    for k in 0..150 {
        let at = Vec3::new(-2.0 + 0.5 * DT * f64::from(k), 0.0, 1.0);
        assert_eq!(p.step(&at, &r, 0.0, 2.0, &goal, DT), goal);
    }
    assert_eq!((mode(&p), p.last().unwrap().replans), (PlanMode::Direct, 0));
}

#[test]
fn a_stall_with_nothing_on_the_straight_way_is_left_to_the_field() {
    let mut p = planner();
    let goal = Vec3::new(6.0, 0.0, 1.0);
    assert_eq!(stand(&mut p, (0.0, 0.0), &[], &goal, 10.0), goal);
    assert_eq!(mode(&p), PlanMode::Direct);
}

#[test]
fn a_wall_across_the_way_with_a_door_is_passed_through_the_door() {
    // Wall at x = 2 from y = -6 to 6 with a door from y = 1.0 to 2.2 (1.2 m).
    let mut r = wall(2.0, -6.0, 1.0);
    r.extend(wall(2.0, 2.2, 6.0));
    let mut p = planner();
    let goal = Vec3::new(6.0, 0.0, 1.0);
    let before = stand(&mut p, (0.0, 0.0), &r, &goal, 3.9);
    assert_eq!((before, mode(&p)), (goal, PlanMode::Direct), "not stalled long enough yet");
    let sub = stand(&mut p, (0.0, 0.0), &r, &goal, 0.2);
    assert_eq!(mode(&p), PlanMode::Detour);
    // The path goes through the door: some point of it at x = 2 between the door's posts.
    let through = p.path.iter().any(|q| (q.0 - 2.0).abs() < 0.15 && q.1 > 1.0 && q.1 < 2.2);
    assert!(through, "{:?}", p.path);
    assert!(sub.y > 0.3, "the subgoal leads towards the door: {sub:?}");
    assert!((sub - Vec3::new(0.0, 0.0, 1.0)).norm() <= 1.5 + 1e-9);
}

#[test]
fn a_pocket_is_backed_out_of() {
    // A U open towards -x: back wall x = 1 (y -1.5..1.5), sides y = ±1.5 (x -1..1); the
    // vehicle is inside at the origin, the goal behind the back wall.
    let mut r = wall(1.0, -1.5, 1.5);
    for y in [-1.5, 1.5] {
        for k in 0..=40 {
            r.push(flat(-1.0 + 2.0 * f64::from(k) / 40.0, y));
        }
    }
    let mut p = planner();
    let goal = Vec3::new(5.0, 0.0, 1.0);
    let sub = stand(&mut p, (0.0, 0.0), &r, &goal, 4.2);
    assert_eq!(mode(&p), PlanMode::Detour);
    assert!(sub.x < 0.0, "backs out towards the mouth first: {sub:?}");
    assert!(p.path.iter().any(|q| q.0 < -1.0), "the path leaves by the mouth");
}

#[test]
fn a_detour_is_kept_while_free_against_an_equal_one_on_the_other_side() {
    // A symmetric wall, the vehicle on its axis: whichever side the first search takes is
    // kept when the vehicle drifts towards the other (no dithering).
    let r = wall(2.0, -3.0, 3.0);
    let mut p = planner();
    let goal = Vec3::new(6.0, 0.0, 1.0);
    let first = stand(&mut p, (0.0, 0.0), &r, &goal, 4.2);
    let side = first.y.signum();
    assert!(first.y.abs() > 0.2, "{first:?}");
    // 0.3 m to the other side, replanned a dozen times.
    let sub = stand(&mut p, (0.0, -side * 0.3), &r, &goal, 6.0);
    assert_eq!(sub.y.signum(), side, "kept the first side: {sub:?}");
    assert_eq!(p.last().unwrap().detours, 1);
    assert!(p.last().unwrap().replans >= 10);
}

#[test]
fn a_blocked_detour_is_replaced() {
    let mut p = planner();
    let goal = Vec3::new(6.0, 0.0, 1.0);
    let first = stand(&mut p, (0.0, 0.0), &wall(2.0, -3.0, 3.0), &goal, 4.2);
    // The side it took turns out to be closed (the wall runs on to ±8 m on that side).
    let side = first.y.signum();
    let more = if side > 0.0 { wall(2.0, 3.0, 8.0) } else { wall(2.0, -8.0, -3.0) };
    // Replanned at once, the search run from the next step on (a tenth of a second here).
    let sub = stand(&mut p, (0.0, 0.0), &more, &goal, 0.1);
    assert_eq!(sub.y.signum(), -side, "the shorter way is now the other side: {sub:?}");
    assert_eq!(p.last().unwrap().detours, 2);
}

#[test]
fn an_enclosed_goal_is_left_to_the_field() {
    let goal = Vec3::new(6.0, 0.0, 1.0);
    let mut p = planner();
    let ring: Vec<_> = (0..360)
        .map(|k| {
            let a = f64::from(k).to_radians();
            flat(6.0 + a.cos(), a.sin())
        })
        .collect();
    let sub = stand(&mut p, (0.0, 0.0), &ring, &goal, 5.0);
    assert_eq!((sub, mode(&p)), (goal, PlanMode::Direct));
    assert!(p.last().unwrap().replans > 0, "it searched");
}

#[test]
fn a_detour_ends_nearer_the_goal_than_it_began_with_the_way_clear() {
    let r = wall(2.0, -3.0, 3.0);
    let mut p = planner();
    let goal = Vec3::new(6.0, 0.0, 1.0);
    stand(&mut p, (0.0, 0.0), &r, &goal, 4.2);
    assert_eq!(mode(&p), PlanMode::Detour);
    // Round the wall's end, past it: 4.6 m from the goal (6 m when the detour began).
    let sub = stand(&mut p, (3.0, 3.5), &[], &goal, 0.6);
    assert_eq!((sub, mode(&p)), (goal, PlanMode::Direct));
}

#[test]
fn invalid_settings_are_named() {
    let e = Planner::try_new(PlanParams { lookahead_m: 0.0, ..PlanParams::default() }).unwrap_err();
    assert!(e.to_string().contains("lookahead_m"), "{e}");
    let e = Planner::try_new(PlanParams { inflate_m: f64::NAN, ..PlanParams::default() }).unwrap_err();
    assert!(e.to_string().contains("inflate_m"), "{e}");
}

#[test]
fn a_new_goal_restarts_the_progress_watch_and_keeps_the_map() {
    // A mission's items: the vehicle reached goal A (x = 0), the next goal B lies behind a
    // wall 4 m off. Before the fix the progress watch still measured from A (best 0 m), so
    // B was "stalled" at once and the detour's exit test used A's numbers.
    let mut r = wall(2.0, -6.0, 1.0);
    r.extend(wall(2.0, 2.2, 6.0));
    let mut p = planner();
    let a = Vec3::new(0.0, 0.0, 1.0);
    stand(&mut p, (0.0, 0.0), &r, &a, 1.0);
    let cells = p.map().len();
    assert!(cells > 0);
    let b = Vec3::new(6.0, 0.0, 1.0);
    // The new goal: flown to directly until the field has stalled for stall_s on it.
    assert_eq!(stand(&mut p, (0.0, 0.0), &r, &b, 3.9), b);
    assert_eq!(mode(&p), PlanMode::Direct);
    assert!(p.map().len() >= cells, "the map is kept");
    // Then the search: started, its box marked, then 500 cells a step.
    stand(&mut p, (0.0, 0.0), &r, &b, 0.3);
    assert_eq!(mode(&p), PlanMode::Detour);
    // And a third goal drops that detour at once.
    let c = Vec3::new(-3.0, 0.0, 1.0);
    assert_eq!(p.step(&Vec3::new(0.0, 0.0, 1.0), &r, 0.0, 2.0, &c, DT), c);
    assert_eq!(mode(&p), PlanMode::Direct);
}

#[test]
fn a_search_spread_over_steps_finds_the_path_a_whole_one_finds_and_flies_on_meanwhile() {
    // The door wall again, searched 40 cells per step against the whole search at once: the
    // same path, adopted some steps later; until then the vehicle flies at the goal.
    let mut r = wall(2.0, -6.0, 1.0);
    r.extend(wall(2.0, 2.2, 6.0));
    let goal = Vec3::new(6.0, 0.0, 1.0);
    let map = MapParams { flat_half_m: 0.0, ..MapParams::default() };
    let mut whole = Planner::try_new(PlanParams { map, nodes_per_step: 0, ..PlanParams::default() }).unwrap();
    let mut spread = Planner::try_new(PlanParams { map, nodes_per_step: 40, ..PlanParams::default() }).unwrap();
    stand(&mut whole, (0.0, 0.0), &r, &goal, 4.0);
    stand(&mut spread, (0.0, 0.0), &r, &goal, 4.0);
    let mut steps = 0;
    while mode(&whole) == PlanMode::Direct {
        stand(&mut whole, (0.0, 0.0), &r, &goal, DT);
        stand(&mut spread, (0.0, 0.0), &r, &goal, DT);
    }
    assert_eq!(mode(&spread), PlanMode::Direct, "40 cells are not the whole search");
    assert_eq!(spread.last().unwrap().subgoal_m, goal, "meanwhile the goal itself");
    // The step that started it checked the straight way, the next marks the box: no cell
    // yet; then 40 a step.
    assert!(spread.pending.is_some());
    assert_eq!((spread.scratch.box_.expanded, spread.scratch.box_.marked), (0, false), "the starting step");
    stand(&mut spread, (0.0, 0.0), &r, &goal, DT);
    assert_eq!((spread.scratch.box_.expanded, spread.scratch.box_.marked), (0, true), "the marking step");
    stand(&mut spread, (0.0, 0.0), &r, &goal, DT);
    assert_eq!(spread.scratch.box_.expanded, 40, "then 40 a step");
    steps += 2;
    while mode(&spread) == PlanMode::Direct {
        stand(&mut spread, (0.0, 0.0), &r, &goal, DT);
        steps += 1;
        assert!(steps < 200, "the search ends");
    }
    assert!(steps > 1);
    assert_eq!(spread.path, whole.path);
    assert_eq!(spread.last().unwrap().replans, whole.last().unwrap().replans);
}

#[test]
fn the_estimates_wander_is_not_progress() {
    // A wall across the way, the vehicle stalled before it, its estimate coming 0.3 m nearer
    // for one step every 3 s, each time a little nearer than the last (the records a noisy
    // estimate sets while the vehicle stands still).
    let goal = Vec3::new(6.0, 0.0, 1.0);
    let r = wall(2.0, -3.0, 3.0);
    let fly = |std_m: f64, secs: f64| {
        let mut p = planner();
        for k in 0..(secs / DT).round() as usize {
            let x = if k % 150 == 149 { 0.3 * ((k / 150) + 1) as f64 } else { 0.0 };
            p.step(&Vec3::new(x, 0.0, 1.0), &r, std_m, 2.0, &goal, DT);
        }
        mode(&p)
    };
    // Without a σ every record restarts the watch: still flying at the goal after 9 s.
    assert_eq!(fly(0.0, 9.0), PlanMode::Direct);
    // With PX4 SIH's 0.21 m, progress counts beyond 2 σ = 0.42 m: the stall is planned at 4 s.
    assert_eq!(fly(0.21, 4.5), PlanMode::Detour);
}

#[test]
fn a_restart_keeps_the_map_and_forgets_the_rest() {
    // A detour round a 6 m wall, then a restart (the bridge's next mission item) where only
    // the wall's middle is in view: the whole wall is still mapped; after a reset only what
    // is in view is.
    let goal = Vec3::new(6.0, 0.0, 1.0);
    let mut kept = planner();
    stand(&mut kept, (0.0, 0.0), &wall(2.0, -3.0, 3.0), &goal, 4.5);
    assert_eq!(mode(&kept), PlanMode::Detour);
    let mut wiped = kept.clone();
    let cells = kept.map().len();
    kept.restart_keeping_map();
    wiped.reset();
    assert!(kept.last().is_none() && kept.path.is_empty() && kept.pending.is_none());
    let middle = wall(2.0, -0.5, 0.5);
    stand(&mut kept, (0.0, 0.0), &middle, &goal, DT);
    stand(&mut wiped, (0.0, 0.0), &middle, &goal, DT);
    assert!(kept.map().len() >= cells, "{} of {cells}", kept.map().len());
    assert!(wiped.map().len() < cells / 3, "{} of {cells}", wiped.map().len());
    // And the progress watch starts afresh: flown at the goal until it stalls again.
    assert_eq!(mode(&kept), PlanMode::Direct);
    assert_eq!(kept.last().unwrap().replans, 0);
}
