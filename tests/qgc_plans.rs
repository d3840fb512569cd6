//! QGroundControl's own plans (its repository's test plans, read from `../shared/qgc-plans/`;
//! data, not copied here) flown by `fieldpilot sim`'s autopilot in-process, in the open-sky
//! world, as PX4 would fly them: to the end when read as QGroundControl reads them, and — as
//! MAVSDK's importer sends them, with the terrain-mode altitudes left out (NaN) — up to the
//! first item without an altitude, where PX4's navigator (which can never count such an item
//! reached) keeps the vehicle.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use common::gcs::{Gcs, Item};
use fieldpilot::math::Vec3;
use fieldpilot::mission::{MissionItem, PX4_SITL_HOME, parse_plan};
use fieldpilot::wire::Px4Mode;
use fieldpilot::wire::dialect::std_msgs as m;

const OPEN_SKY: &str = include_str!("../missions/worlds/open_sky.toml");

fn plan_text(name: &str) -> Option<String> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/qgc-plans").join(name);
    match std::fs::read_to_string(&p) {
        Ok(t) => Some(t),
        Err(_) => {
            eprintln!("skipped: {} is not here (QGC's plans are read from ../shared, not copied)", p.display());
            None
        }
    }
}

fn items(plan: &[MissionItem]) -> Vec<Item> {
    plan.iter().map(|i| Item { command: i.command, frame: i.frame, p: i.params, x: i.x, y: i.y, z: i.z }).collect()
}

fn start(items: &[Item]) -> Gcs {
    let mut g = Gcs::new(OPEN_SKY);
    let (r, _) = g.upload(items, m::MavMissionType::MAV_MISSION_TYPE_MISSION);
    assert_eq!(r, m::MavMissionResult::MAV_MISSION_ACCEPTED);
    assert_eq!(g.long(m::MavCmd::MAV_CMD_MISSION_START, [0.0; 7]), m::MavResult::MAV_RESULT_ACCEPTED);
    g
}

/// Local position of an item's latitude/longitude (m from the sim's origin).
fn local(it: &MissionItem) -> Vec3 {
    let g = fieldpilot::mission::Geo { lat_deg: f64::from(it.x) * 1e-7, lon_deg: f64::from(it.y) * 1e-7, alt_m: 488.0 };
    PX4_SITL_HOME.local_of(&g)
}

#[test]
fn qgcs_px4_sitl_plan_as_qgc_reads_it_flies_all_21_km_to_its_landing() {
    let Some(text) = plan_text("PX4SITL-PX4-MultiRotor.plan") else { return };
    let plan = parse_plan(&text).unwrap();
    assert_eq!(plan.notes.len(), 2, "two terrain-mode altitudes resolved: {:?}", plan.notes);
    let mut g = start(&items(&plan.items));
    // 21.7 km at MPC_XY_VEL_MAX (the plan's DO_CHANGE_SPEED asks 10 m/s; this vehicle's bound
    // is 2), climbs to 150 m, a 30 s loiter: about 3 simulated hours.
    let done = g.run_until(30_000.0, |g| g.landed() && !g.armed());
    assert!(done && !g.crashed(), "landed at the end: {:?} at {} after {:.0} s", g.status(), g.pos(), g.sitl.time_s());
    assert_eq!(g.reached(), (0..11).collect::<Vec<u16>>(), "every item, in order");
    let land = local(&plan.items[10]);
    assert!((g.pos() - Vec3::new(land.x, land.y, g.pos().z)).norm() < 1.0, "on the landing item: {}", g.pos());
    assert!(g.max_z > 145.0, "it climbed to item 3 (638 m AMSL, 150 m up): {:.1}", g.max_z);
}

#[test]
fn qgcs_simple_square_flies_to_its_last_waypoint_at_20_m() {
    let Some(text) = plan_text("simple_square.plan") else { return };
    let plan = parse_plan(&text).unwrap();
    let mut g = start(&items(&plan.items));
    assert!(g.run_until(1_500.0, |g| g.has_reached(4)), "reached {:?}", g.reached());
    assert_eq!(g.reached(), vec![0, 1, 2, 3, 4]);
    let last = local(&plan.items[4]);
    assert!((g.pos() - Vec3::new(last.x, last.y, 20.0)).norm() < 1.0, "at the last waypoint: {}", g.pos());
    g.run(2.0);
    assert_eq!(g.sitl.mode(0), Px4Mode::Loiter, "Hold at the end (no landing in the plan)");
}

#[test]
fn qgcs_px4_sitl_plan_as_mavsdk_imports_it_stops_at_its_first_item_without_an_altitude() {
    let Some(text) = plan_text("PX4SITL-PX4-MultiRotor.plan") else { return };
    // MAVSDK's `import_qgroundcontrol_mission`: params as saved, null → NaN (lat/lon → 0).
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let raw: Vec<Item> = v["mission"]["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|it| {
            let p: Vec<f64> = it["params"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect();
            let frame = it["frame"].as_u64().unwrap() as u8;
            let e7 = |x: f64| if x.is_finite() { (x * 1e7).round() as i32 } else { 0 };
            let xy = |x: f64| if frame == 2 { x as i32 } else { e7(x) };
            Item {
                command: it["command"].as_u64().unwrap() as u16,
                frame,
                p: [p[0] as f32, p[1] as f32, p[2] as f32, p[3] as f32],
                x: xy(p[4]),
                y: xy(p[5]),
                z: p[6] as f32,
            }
        })
        .collect();
    assert!(raw[5].z.is_nan() && raw[7].z.is_nan());
    let mut g = start(&raw);
    assert!(g.said("item 6 has no altitude") && g.said("item 8 has no altitude"), "{:?}", g.texts());
    assert!(g.run_until(8_000.0, |g| g.has_reached(4)), "up to the ROI: {:?}", g.reached());
    // Item 5 (3 km south of item 3): flown at the altitude the vehicle had, then held for ever.
    g.run(2_500.0);
    assert_eq!(g.reached(), vec![0, 1, 2, 3, 4], "item 5 is never reached");
    let x = g.heard.iter().rev().find_map(|(_, m)| match m {
        fieldpilot::wire::Msg::Std(m::MavMessage::MISSION_CURRENT(c)) => Some(c.seq),
        _ => None,
    });
    assert_eq!(x, Some(5));
    let five = Item { ..raw[5] };
    let target = PX4_SITL_HOME.local_of(&fieldpilot::mission::Geo {
        lat_deg: f64::from(five.x) * 1e-7,
        lon_deg: f64::from(five.y) * 1e-7,
        alt_m: 488.0,
    });
    assert!((g.pos().xy() - target.xy()).norm() < 1.0, "over item 5: {} vs {}", g.pos(), target);
    assert!((g.pos().z - 150.0).abs() < 2.0, "at item 3's altitude (638 m AMSL): {:.1}", g.pos().z);
    assert_eq!(g.sitl.mode(0), Px4Mode::Mission);
}
