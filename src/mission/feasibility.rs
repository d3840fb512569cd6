//! PX4's mission feasibility check (`src/modules/navigator/MissionFeasibility/FeasibilityChecker.cpp`)
//! for a multicopter: run on an uploaded mission before it may be flown. An upload PX4 parsed is
//! always ACCEPTED; an infeasible mission is then refused when Mission mode is asked for, with
//! the reason as a critical STATUSTEXT. Messages are PX4's. Checks here: commands a
//! multicopter does not fly, a first landing while on the ground, the takeoff altitude against
//! the acceptance radius, a takeoff after a waypoint, MIS_TKO_LAND_REQ, and waypoints outside
//! the geofence; warnings (the mission stays valid): waypoints below home, a first waypoint
//! farther than MIS_DIST_1WP, and items without an altitude.

use super::geofence::Geofence;
use super::{Geo, MissionItem, cmd, frame};
use crate::math::Vec3;

/// Commands PX4's checker lets a mission hold (`checkMissionItemValidity`; NAV_ROI is stored as
/// DO_SET_ROI). CONDITION_DELAY, CONDITION_DISTANCE, DO_SET_ACTUATOR and SET_CAMERA_SOURCE
/// pass the parser but not this list.
const VALID: [u16; 38] = [
    cmd::NAV_WAYPOINT,
    cmd::NAV_LOITER_UNLIM,
    cmd::NAV_LOITER_TIME,
    cmd::NAV_RETURN_TO_LAUNCH,
    cmd::NAV_LAND,
    cmd::NAV_TAKEOFF,
    cmd::NAV_LOITER_TO_ALT,
    cmd::NAV_VTOL_TAKEOFF,
    cmd::NAV_VTOL_LAND,
    cmd::NAV_DELAY,
    cmd::CONDITION_GATE,
    cmd::DO_WINCH,
    cmd::DO_GRIPPER,
    cmd::DO_JUMP,
    cmd::DO_CHANGE_SPEED,
    cmd::DO_SET_HOME,
    cmd::DO_SET_SERVO,
    cmd::DO_LAND_START,
    cmd::DO_TRIGGER_CONTROL,
    cmd::DO_DIGICAM_CONTROL,
    cmd::IMAGE_START_CAPTURE,
    cmd::IMAGE_STOP_CAPTURE,
    cmd::VIDEO_START_CAPTURE,
    cmd::VIDEO_STOP_CAPTURE,
    cmd::DO_CONTROL_VIDEO,
    cmd::DO_MOUNT_CONFIGURE,
    cmd::DO_MOUNT_CONTROL,
    cmd::DO_GIMBAL_MANAGER_PITCHYAW,
    cmd::DO_GIMBAL_MANAGER_CONFIGURE,
    cmd::DO_SET_ROI,
    cmd::NAV_ROI,
    cmd::DO_SET_ROI_LOCATION,
    cmd::DO_SET_ROI_WPNEXT_OFFSET,
    cmd::DO_SET_ROI_NONE,
    cmd::DO_SET_CAM_TRIGG_DIST,
    cmd::OBLIQUE_SURVEY,
    cmd::DO_SET_CAM_TRIGG_INTERVAL,
    cmd::SET_CAMERA_MODE,
];

/// Also valid (PX4's list is longer than one array literal is readable).
const VALID_MORE: [u16; 3] = [cmd::SET_CAMERA_ZOOM, cmd::SET_CAMERA_FOCUS, cmd::DO_VTOL_TRANSITION];

/// Items that do not count as "an item with a position" for the takeoff-first rule (PX4's
/// `checkTakeoff` list; everything else, RTL and LAND included, does).
const NO_POSITION: [u16; 27] = [
    cmd::NAV_DELAY,
    cmd::DO_JUMP,
    cmd::DO_CHANGE_SPEED,
    cmd::DO_SET_HOME,
    cmd::DO_SET_SERVO,
    cmd::DO_LAND_START,
    cmd::DO_TRIGGER_CONTROL,
    cmd::DO_DIGICAM_CONTROL,
    cmd::IMAGE_START_CAPTURE,
    cmd::IMAGE_STOP_CAPTURE,
    cmd::VIDEO_START_CAPTURE,
    cmd::VIDEO_STOP_CAPTURE,
    cmd::DO_CONTROL_VIDEO,
    cmd::DO_MOUNT_CONFIGURE,
    cmd::DO_MOUNT_CONTROL,
    cmd::DO_GIMBAL_MANAGER_PITCHYAW,
    cmd::DO_GIMBAL_MANAGER_CONFIGURE,
    cmd::DO_SET_ROI,
    cmd::NAV_ROI,
    cmd::DO_SET_ROI_LOCATION,
    cmd::DO_SET_ROI_WPNEXT_OFFSET,
    cmd::DO_SET_ROI_NONE,
    cmd::DO_SET_CAM_TRIGG_DIST,
    cmd::OBLIQUE_SURVEY,
    cmd::DO_SET_CAM_TRIGG_INTERVAL,
    cmd::SET_CAMERA_MODE,
    cmd::DO_VTOL_TRANSITION,
];

/// What the checker knows about the vehicle.
#[derive(Debug, Clone)]
pub struct Context<'a> {
    /// On the ground.
    pub landed: bool,
    /// Home, geodetic (its altitude is the home altitude).
    pub home: Geo,
    /// NAV_ACC_RAD (m).
    pub acceptance_radius_m: f64,
    /// MIS_DIST_1WP (m; ≤ 0 = off).
    pub max_first_waypoint_m: f64,
    /// MIS_TKO_LAND_REQ (0..4).
    pub takeoff_land_required: u8,
    /// The geofence, local to `home` horizontally (`None` or empty = no fence).
    pub fence: Option<&'a Geofence>,
}

/// The verdict: the first error (the mission may not be flown) and every warning.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Verdict {
    /// The reason the mission is refused, as PX4 words it.
    pub error: Option<String>,
    /// Warnings, as PX4 words them.
    pub warnings: Vec<String>,
}

/// Altitude of `it` above mean sea level (NaN stays NaN).
pub fn amsl(it: &MissionItem, home_alt_m: f64) -> f64 {
    if frame::is_relative(it.frame) { f64::from(it.z) + home_alt_m } else { f64::from(it.z) }
}

/// Runs PX4's multicopter checks over `items`.
pub fn check(items: &[MissionItem], cx: &Context) -> Verdict {
    let mut v = Verdict::default();
    let fail = |v: &mut Verdict, why: String| {
        if v.error.is_none() {
            v.error = Some(why);
        }
    };
    let mut found_position = false;
    let mut first_checked = false;
    let (mut has_takeoff, mut has_land) = (false, false);
    for (i, it) in items.iter().enumerate() {
        let n = i + 1;
        if !VALID.contains(&it.command) && !VALID_MORE.contains(&it.command) {
            fail(&mut v, format!("Mission rejected: item {n}: unsupported cmd: {}", it.command));
        }
        if i == 0 && it.command == cmd::NAV_LAND && cx.landed {
            fail(&mut v, "Mission rejected: starts with landing".into());
        }
        if it.has_position() && !first_checked {
            first_checked = true;
            if cx.max_first_waypoint_m > 0.0 {
                let g = Geo { lat_deg: f64::from(it.x) * 1e-7, lon_deg: f64::from(it.y) * 1e-7, alt_m: cx.home.alt_m };
                let d = cx.home.local_of(&g).xy().norm();
                if d >= cx.max_first_waypoint_m {
                    v.warnings.push(format!(
                        "First waypoint too far away: {}m, {} max",
                        d as i64, cx.max_first_waypoint_m as i64
                    ));
                }
            }
        }
        let alt = amsl(it, cx.home.alt_m);
        if it.has_position() && cx.home.alt_m > alt {
            v.warnings.push(format!("Warning: Waypoint {n} below home"));
        }
        if it.has_position() && alt.is_nan() && it.command != cmd::NAV_LAND {
            v.warnings.push(format!("Warning: item {n} has no altitude, flown at the current one"));
        }
        if matches!(it.command, cmd::NAV_TAKEOFF | cmd::NAV_VTOL_TAKEOFF) {
            let rel = alt - cx.home.alt_m;
            if rel - 1.0 < cx.acceptance_radius_m {
                fail(&mut v, "Mission rejected: Takeoff altitude too low!".into());
            }
            has_takeoff = true;
            if found_position {
                fail(&mut v, "Mission rejected: takeoff not first waypoint item".into());
            }
        }
        has_land |= it.command == cmd::NAV_LAND;
        found_position |=
            !NO_POSITION.contains(&it.command) && !matches!(it.command, cmd::SET_CAMERA_ZOOM | cmd::SET_CAMERA_FOCUS);
        if let Some(f) = cx.fence.filter(|f| !f.is_empty())
            && it.has_position()
        {
            let g = Geo { lat_deg: f64::from(it.x) * 1e-7, lon_deg: f64::from(it.y) * 1e-7, alt_m: cx.home.alt_m };
            let p = cx.home.local_of(&g);
            if !f.contains(&Vec3::new(p.x, p.y, 0.0)) {
                fail(&mut v, format!("Geofence violation for waypoint {n}"));
            }
        }
    }
    let required = match cx.takeoff_land_required {
        1 if !has_takeoff => Some("Mission rejected: Takeoff waypoint required."),
        2 if !has_land => Some("Mission rejected: Landing waypoint/pattern required."),
        3 if !(has_takeoff && has_land) => Some("Mission rejected: Takeoff or Landing item missing."),
        4 if has_takeoff && !has_land => Some("Mission rejected: Add Landing item or remove Takeoff."),
        4 if has_land && !has_takeoff => Some("Mission rejected: Add Takeoff item or remove Landing."),
        _ => None,
    };
    if let Some(why) = required {
        fail(&mut v, why.into());
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::PX4_SITL_HOME;

    fn at(command: u16, e: f64, n: f64, rel_alt: f32) -> MissionItem {
        let g = PX4_SITL_HOME.offset(&Vec3::new(e, n, 0.0));
        MissionItem {
            command,
            frame: frame::GLOBAL_RELATIVE_ALT,
            params: [0.0; 4],
            x: (g.lat_deg * 1e7).round() as i32,
            y: (g.lon_deg * 1e7).round() as i32,
            z: rel_alt,
            autocontinue: true,
        }
    }

    fn cx(landed: bool) -> Context<'static> {
        Context {
            landed,
            home: PX4_SITL_HOME,
            acceptance_radius_m: 0.3,
            max_first_waypoint_m: 10_000.0,
            takeoff_land_required: 0,
            fence: None,
        }
    }

    #[test]
    fn px4s_reasons_for_refusing_a_mission() {
        let good = [
            at(cmd::NAV_TAKEOFF, 0.0, 0.0, 3.0),
            at(cmd::NAV_WAYPOINT, 5.0, 0.0, 3.0),
            at(cmd::NAV_LAND, 5.0, 0.0, 0.0),
        ];
        assert_eq!(check(&good, &cx(true)), Verdict::default());
        let low = [at(cmd::NAV_TAKEOFF, 0.0, 0.0, 1.0)];
        assert_eq!(check(&low, &cx(true)).error.as_deref(), Some("Mission rejected: Takeoff altitude too low!"));
        let late = [at(cmd::NAV_WAYPOINT, 0.0, 0.0, 3.0), at(cmd::NAV_TAKEOFF, 0.0, 0.0, 3.0)];
        assert_eq!(check(&late, &cx(true)).error.as_deref(), Some("Mission rejected: takeoff not first waypoint item"));
        let land = [at(cmd::NAV_LAND, 0.0, 0.0, 0.0)];
        assert_eq!(check(&land, &cx(true)).error.as_deref(), Some("Mission rejected: starts with landing"));
        assert_eq!(check(&land, &cx(false)).error, None, "in the air a first landing is fine");
        let mut delay = good;
        delay[1].command = cmd::CONDITION_DELAY;
        assert_eq!(check(&delay, &cx(true)).error.as_deref(), Some("Mission rejected: item 2: unsupported cmd: 112"));
        let req = Context { takeoff_land_required: 3, ..cx(true) };
        assert_eq!(
            check(&good[..2], &req).error.as_deref(),
            Some("Mission rejected: Takeoff or Landing item missing.")
        );
        // Warnings only.
        let far = [at(cmd::NAV_WAYPOINT, 20_000.5, 0.0, 10.0), at(cmd::NAV_WAYPOINT, 0.0, 0.0, -5.0)];
        let v = check(&far, &cx(false));
        assert_eq!(v.error, None);
        assert_eq!(
            v.warnings,
            vec!["First waypoint too far away: 20000m, 10000 max", "Warning: Waypoint 2 below home"]
        );
    }

    #[test]
    fn a_waypoint_outside_the_fence_refuses_the_mission() {
        let circle = MissionItem {
            command: cmd::NAV_FENCE_CIRCLE_INCLUSION,
            params: [10.0, 0.0, 0.0, 0.0],
            ..at(0, 0.0, 0.0, 0.0)
        };
        let fence = Geofence::from_items(&[circle], &PX4_SITL_HOME).unwrap();
        let c = Context { fence: Some(&fence), ..cx(true) };
        let items = [at(cmd::NAV_TAKEOFF, 0.0, 0.0, 3.0), at(cmd::NAV_WAYPOINT, 30.0, 0.0, 3.0)];
        assert_eq!(check(&items, &c).error.as_deref(), Some("Geofence violation for waypoint 2"));
    }
}
