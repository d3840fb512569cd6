//! Missions as the MAVLink mission protocol carries them (MISSION_ITEM_INT), checked the way
//! an autopilot checks an upload, and the two file formats ground stations use: QGC `.plan`
//! (JSON) and QGC WPL 110 (tab-separated text). No MAVLink types here: commands and frames
//! are their MAVLink numbers.

use crate::math::Vec3;

/// MAV_CMD numbers this simulator flies.
pub mod cmd {
    /// MAV_CMD_NAV_WAYPOINT: p1 hold (s), p2 acceptance radius (m), p4 yaw (deg), x/y/z.
    pub const NAV_WAYPOINT: u16 = 16;
    /// MAV_CMD_NAV_RETURN_TO_LAUNCH.
    pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
    /// MAV_CMD_NAV_LAND: x/y where to land (0/NaN = here).
    pub const NAV_LAND: u16 = 21;
    /// MAV_CMD_NAV_TAKEOFF: z = altitude.
    pub const NAV_TAKEOFF: u16 = 22;
    /// MAV_CMD_DO_CHANGE_SPEED: p2 = speed (m/s; −1 = no change).
    pub const DO_CHANGE_SPEED: u16 = 178;
}

/// MAV_FRAME numbers accepted in missions.
pub mod frame {
    /// MAV_FRAME_GLOBAL: altitude above mean sea level.
    pub const GLOBAL: u8 = 0;
    /// MAV_FRAME_MISSION: for commands without a position (DO_*).
    pub const MISSION: u8 = 2;
    /// MAV_FRAME_GLOBAL_RELATIVE_ALT: altitude above home.
    pub const GLOBAL_RELATIVE_ALT: u8 = 3;
    /// MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (superseded, still sent by MAVSDK).
    pub const GLOBAL_RELATIVE_ALT_INT: u8 = 6;
}

/// Most items accepted in one mission (a MISSION_COUNT above it gets MAV_MISSION_NO_SPACE).
pub const MAX_ITEMS: u16 = 1000;

/// One mission item, MISSION_ITEM_INT's fields.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionItem {
    /// MAV_CMD.
    pub command: u16,
    /// MAV_FRAME.
    pub frame: u8,
    /// param1..param4.
    pub params: [f32; 4],
    /// Latitude (degE7) or local x.
    pub x: i32,
    /// Longitude (degE7) or local y.
    pub y: i32,
    /// Altitude (m), per `frame`.
    pub z: f32,
    /// Continue automatically to the next item.
    pub autocontinue: bool,
}

/// Why an item was refused, as MAV_MISSION_RESULT values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ItemError {
    /// MAV_MISSION_UNSUPPORTED_FRAME (2).
    UnsupportedFrame,
    /// MAV_MISSION_UNSUPPORTED (3): a command this vehicle does not fly.
    Unsupported,
    /// MAV_MISSION_INVALID_PARAM1 (6)…4 (9) by index 0–3.
    InvalidParam(u8),
    /// MAV_MISSION_INVALID_PARAM5_X (10).
    InvalidX,
    /// MAV_MISSION_INVALID_PARAM6_Y (11).
    InvalidY,
    /// MAV_MISSION_INVALID_PARAM7 (12).
    InvalidZ,
}

impl ItemError {
    /// The MAV_MISSION_RESULT number.
    pub fn code(&self) -> u8 {
        match self {
            Self::UnsupportedFrame => 2,
            Self::Unsupported => 3,
            Self::InvalidParam(k) => 6 + k,
            Self::InvalidX => 10,
            Self::InvalidY => 11,
            Self::InvalidZ => 12,
        }
    }
}

impl std::fmt::Display for ItemError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::UnsupportedFrame => write!(f, "unsupported frame"),
            Self::Unsupported => write!(f, "unsupported command"),
            Self::InvalidParam(k) => write!(f, "invalid param{}", k + 1),
            Self::InvalidX => write!(f, "invalid latitude"),
            Self::InvalidY => write!(f, "invalid longitude"),
            Self::InvalidZ => write!(f, "invalid altitude"),
        }
    }
}

fn has_position(command: u16) -> bool {
    matches!(command, cmd::NAV_WAYPOINT | cmd::NAV_LAND | cmd::NAV_TAKEOFF)
}

impl MissionItem {
    /// Checks the item as an upload is checked: a command this vehicle flies, a frame it
    /// understands, finite parameters where they matter, latitude/longitude in range.
    ///
    /// # Errors
    /// The [`ItemError`] the MISSION_ACK carries.
    pub fn validate(&self) -> Result<(), ItemError> {
        let known = matches!(
            self.command,
            cmd::NAV_WAYPOINT | cmd::NAV_RETURN_TO_LAUNCH | cmd::NAV_LAND | cmd::NAV_TAKEOFF | cmd::DO_CHANGE_SPEED
        );
        if !known {
            return Err(ItemError::Unsupported);
        }
        let global = matches!(self.frame, frame::GLOBAL | frame::GLOBAL_RELATIVE_ALT | frame::GLOBAL_RELATIVE_ALT_INT);
        if has_position(self.command) && !global {
            return Err(ItemError::UnsupportedFrame);
        }
        if !(has_position(self.command) || global || self.frame == frame::MISSION) {
            return Err(ItemError::UnsupportedFrame);
        }
        // NaN means "unset" for param3/param4 in MAVLink; hold time and radius must be
        // numbers where a waypoint uses them.
        if self.command == cmd::NAV_WAYPOINT {
            for k in 0..2u8 {
                let p = self.params[usize::from(k)];
                if !(p.is_nan() || p.is_finite() && p >= 0.0) {
                    return Err(ItemError::InvalidParam(k));
                }
            }
        }
        if self.command == cmd::DO_CHANGE_SPEED && !(self.params[1].is_finite()) {
            return Err(ItemError::InvalidParam(1));
        }
        if self.params.iter().any(|p| p.is_infinite()) {
            let k = self.params.iter().position(|p| p.is_infinite()).unwrap_or(0);
            return Err(ItemError::InvalidParam(k as u8));
        }
        if has_position(self.command) {
            let land_here = self.command == cmd::NAV_LAND && self.x == 0 && self.y == 0;
            if !land_here && !(-900_000_000..=900_000_000).contains(&self.x) {
                return Err(ItemError::InvalidX);
            }
            if !land_here && !(-1_800_000_000..=1_800_000_000).contains(&self.y) {
                return Err(ItemError::InvalidY);
            }
            if !self.z.is_finite() {
                return Err(ItemError::InvalidZ);
            }
        }
        Ok(())
    }
}

/// A geodetic point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geo {
    /// Latitude (deg).
    pub lat_deg: f64,
    /// Longitude (deg).
    pub lon_deg: f64,
    /// Altitude above mean sea level (m).
    pub alt_m: f64,
}

/// PX4 SITL's default home (Zurich): 47.397742 N, 8.545594 E, 488 m.
pub const PX4_SITL_HOME: Geo = Geo { lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0 };

/// Mean Earth radius used for the local tangent plane (m).
const EARTH_RADIUS_M: f64 = 6_371_000.0;

impl Geo {
    /// The point at local ENU offset `p` (m) from `self`, by the azimuthal equidistant
    /// projection (PX4's map projection); exact enough over the few hundred metres of a
    /// simulated world (error < 1 mm at 1 km).
    pub fn offset(&self, p: &Vec3) -> Geo {
        let (lat0, lon0) = (self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let (x, y) = (p.x / EARTH_RADIUS_M, p.y / EARTH_RADIUS_M);
        let c = x.hypot(y);
        let (lat, lon) = if c < 1e-15 {
            (lat0, lon0)
        } else {
            let (sc, cc) = (c.sin(), c.cos());
            let lat = (cc * lat0.sin() + y * sc * lat0.cos() / c).asin();
            let lon = lon0 + (x * sc).atan2(c * lat0.cos() * cc - y * lat0.sin() * sc);
            (lat, lon)
        };
        Geo { lat_deg: lat.to_degrees(), lon_deg: lon.to_degrees(), alt_m: self.alt_m + p.z }
    }

    /// Local ENU offset (m) of `g` from `self` (inverse of [`Geo::offset`]).
    pub fn local_of(&self, g: &Geo) -> Vec3 {
        let (lat0, lon0) = (self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let (lat, lon) = (g.lat_deg.to_radians(), g.lon_deg.to_radians());
        let cos_c = lat0.sin() * lat.sin() + lat0.cos() * lat.cos() * (lon - lon0).cos();
        let c = cos_c.clamp(-1.0, 1.0).acos();
        let k = if c < 1e-15 { 1.0 } else { c / c.sin() };
        let x = k * lat.cos() * (lon - lon0).sin() * EARTH_RADIUS_M;
        let y = k * (lat0.cos() * lat.sin() - lat0.sin() * lat.cos() * (lon - lon0).cos()) * EARTH_RADIUS_M;
        Vec3::new(x, y, g.alt_m - self.alt_m)
    }
}

/// A mission file could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// Not JSON, or not the shape of a QGC plan.
    #[error("not a QGC plan: {0}")]
    Format(String),
    /// A WPL line could not be read.
    #[error("WPL line {line}: {reason}")]
    Wpl {
        /// 1-based line number.
        line: usize,
        /// Why.
        reason: String,
    },
    /// An item is not one this vehicle flies.
    #[error("item {seq}: {error}")]
    Item {
        /// Item index.
        seq: usize,
        /// Why.
        error: ItemError,
    },
}

fn deg_e7(v: f64) -> i32 {
    (v * 1e7).round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

/// A mission with its planned home.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Items in order.
    pub items: Vec<MissionItem>,
    /// `plannedHomePosition` (QGC) or WPL item 0, if the file had one.
    pub home: Option<Geo>,
}

/// Reads a QGC `.plan` (JSON, `fileType: "Plan"`, mission version 2; SimpleItems only).
///
/// # Errors
/// [`PlanError`] for malformed files or items this vehicle does not fly.
pub fn parse_plan(text: &str) -> Result<Plan, PlanError> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| PlanError::Format(e.to_string()))?;
    if v.get("fileType").and_then(|t| t.as_str()) != Some("Plan") {
        return Err(PlanError::Format("fileType is not \"Plan\"".into()));
    }
    let mission = v.get("mission").ok_or_else(|| PlanError::Format("no \"mission\"".into()))?;
    let home = mission.get("plannedHomePosition").and_then(|h| h.as_array()).and_then(|h| {
        let n: Vec<f64> = h.iter().filter_map(serde_json::Value::as_f64).collect();
        (n.len() == 3).then(|| Geo { lat_deg: n[0], lon_deg: n[1], alt_m: n[2] })
    });
    let items = mission
        .get("items")
        .and_then(|i| i.as_array())
        .ok_or_else(|| PlanError::Format("mission.items is not a list".into()))?;
    let mut out = Vec::new();
    for (seq, it) in items.iter().enumerate() {
        let kind = it.get("type").and_then(|t| t.as_str()).unwrap_or("");
        if kind != "SimpleItem" {
            return Err(PlanError::Format(format!("item {seq}: type {kind:?} (only SimpleItem is supported)")));
        }
        let num = |k: &str| it.get(k).and_then(serde_json::Value::as_f64);
        let command = num("command").ok_or_else(|| PlanError::Format(format!("item {seq}: no command")))?;
        let frame = num("frame").ok_or_else(|| PlanError::Format(format!("item {seq}: no frame")))?;
        let params = it
            .get("params")
            .and_then(|p| p.as_array())
            .filter(|p| p.len() == 7)
            .ok_or_else(|| PlanError::Format(format!("item {seq}: params must have 7 entries")))?;
        let p: Vec<f64> = params.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect();
        let item = MissionItem {
            command: command as u16,
            frame: frame as u8,
            params: [p[0] as f32, p[1] as f32, p[2] as f32, p[3] as f32],
            x: if p[4].is_finite() { deg_e7(p[4]) } else { 0 },
            y: if p[5].is_finite() { deg_e7(p[5]) } else { 0 },
            z: p[6] as f32,
            autocontinue: it.get("autoContinue").and_then(serde_json::Value::as_bool).unwrap_or(true),
        };
        item.validate().map_err(|error| PlanError::Item { seq, error })?;
        out.push(item);
    }
    Ok(Plan { items: out, home })
}

fn json_f(x: f64) -> String {
    if x.is_finite() { format!("{x}") } else { "null".into() }
}

/// Writes a QGC `.plan` that QGroundControl and MAVSDK import.
pub fn write_plan(plan: &Plan) -> String {
    let home = plan.home.unwrap_or(PX4_SITL_HOME);
    let items: Vec<String> = plan
        .items
        .iter()
        .enumerate()
        .map(|(i, it)| {
            let p = it.params.map(f64::from);
            format!(
                "      {{\"type\": \"SimpleItem\", \"doJumpId\": {}, \"command\": {}, \"frame\": {}, \"autoContinue\": {}, \"params\": [{}, {}, {}, {}, {}, {}, {}]}}",
                i + 1,
                it.command,
                it.frame,
                it.autocontinue,
                json_f(p[0]),
                json_f(p[1]),
                json_f(p[2]),
                json_f(p[3]),
                json_f(f64::from(it.x) * 1e-7),
                json_f(f64::from(it.y) * 1e-7),
                json_f(f64::from(it.z))
            )
        })
        .collect();
    format!(
        "{{\n  \"fileType\": \"Plan\", \"version\": 1, \"groundStation\": \"fieldpilot\",\n  \"geoFence\": {{\"circles\": [], \"polygons\": [], \"version\": 2}},\n  \"rallyPoints\": {{\"points\": [], \"version\": 2}},\n  \"mission\": {{\n    \"version\": 2, \"firmwareType\": 12, \"vehicleType\": 2, \"cruiseSpeed\": 15, \"hoverSpeed\": 5, \"globalPlanAltitudeMode\": 1,\n    \"plannedHomePosition\": [{}, {}, {}],\n    \"items\": [\n{}\n    ]\n  }}\n}}\n",
        home.lat_deg,
        home.lon_deg,
        home.alt_m,
        items.join(",\n")
    )
}

/// Reads a QGC WPL 110 file. Item 0 with command 16 in frame 0 is the home position (the
/// ArduPilot / Mission Planner convention) and is not a mission item.
///
/// # Errors
/// [`PlanError::Wpl`] for malformed lines, [`PlanError::Item`] for items not flown here.
pub fn parse_wpl(text: &str) -> Result<Plan, PlanError> {
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    match lines.next() {
        Some((_, l)) if l.trim().starts_with("QGC WPL 110") => {}
        _ => return Err(PlanError::Wpl { line: 1, reason: "first line must be `QGC WPL 110`".into() }),
    }
    let (mut items, mut home) = (Vec::new(), None);
    for (n, l) in lines {
        let f: Vec<&str> = l.split('\t').map(str::trim).collect();
        if f.len() != 12 {
            return Err(PlanError::Wpl { line: n + 1, reason: format!("{} columns, expected 12", f.len()) });
        }
        let num = |k: usize| -> Result<f64, PlanError> {
            f[k].parse::<f64>()
                .map_err(|_| PlanError::Wpl { line: n + 1, reason: format!("column {} is not a number", k + 1) })
        };
        let (seq, frame, command) = (num(0)?, num(2)?, num(3)?);
        let (lat, lon, alt) = (num(8)?, num(9)?, num(10)?);
        if seq == 0.0 && frame == 0.0 && command == 16.0 {
            home = Some(Geo { lat_deg: lat, lon_deg: lon, alt_m: alt });
            continue;
        }
        let item = MissionItem {
            command: command as u16,
            frame: frame as u8,
            params: [num(4)? as f32, num(5)? as f32, num(6)? as f32, num(7)? as f32],
            x: deg_e7(lat),
            y: deg_e7(lon),
            z: alt as f32,
            autocontinue: num(11)? != 0.0,
        };
        item.validate().map_err(|error| PlanError::Item { seq: items.len(), error })?;
        items.push(item);
    }
    Ok(Plan { items, home })
}

/// Writes QGC WPL 110 (item 0 = home, then the items).
pub fn write_wpl(plan: &Plan) -> String {
    let h = plan.home.unwrap_or(PX4_SITL_HOME);
    let mut s =
        format!("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t{:.7}\t{:.7}\t{:.3}\t1\n", h.lat_deg, h.lon_deg, h.alt_m);
    for (i, it) in plan.items.iter().enumerate() {
        let p = it.params.map(f64::from);
        s.push_str(&format!(
            "{}\t0\t{}\t{}\t{}\t{}\t{}\t{}\t{:.7}\t{:.7}\t{:.3}\t{}\n",
            i + 1,
            it.frame,
            it.command,
            p[0],
            p[1],
            p[2],
            p[3],
            f64::from(it.x) * 1e-7,
            f64::from(it.y) * 1e-7,
            it.z,
            u8::from(it.autocontinue)
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wp(lat: f64, lon: f64, alt: f32) -> MissionItem {
        MissionItem {
            command: cmd::NAV_WAYPOINT,
            frame: frame::GLOBAL_RELATIVE_ALT,
            params: [0.0, 0.3, 0.0, f32::NAN],
            x: deg_e7(lat),
            y: deg_e7(lon),
            z: alt,
            autocontinue: true,
        }
    }

    #[test]
    fn geodetic_offsets_round_trip_and_scale() {
        let h = PX4_SITL_HOME;
        for p in [Vec3::new(10.0, 0.0, 0.0), Vec3::new(-3.0, 250.0, 5.0), Vec3::new(700.0, -400.0, -2.0)] {
            let g = h.offset(&p);
            assert!((h.local_of(&g) - p).norm() < 1e-6, "{p} -> {g:?}");
        }
        // 1e-5 deg of latitude is 1.112 m on a 6371 km sphere.
        let north = h.local_of(&Geo { lat_deg: h.lat_deg + 1e-5, ..h });
        assert!((north.y - 1.11195).abs() < 1e-4 && north.x.abs() < 1e-9, "{north}");
    }

    #[test]
    fn plan_and_wpl_round_trip_and_bad_files_are_refused() {
        let plan =
            Plan { items: vec![wp(47.3978, 8.5456, 2.5), wp(47.39785, 8.54565, 3.0)], home: Some(PX4_SITL_HOME) };
        let back = parse_plan(&write_plan(&plan)).unwrap();
        assert_eq!(back.items.len(), 2);
        assert_eq!(back.items[0].x, plan.items[0].x);
        assert!(back.items[0].params[3].is_nan(), "null → NaN");
        assert_eq!(back.home, plan.home);
        let w = parse_wpl(&write_wpl(&plan)).unwrap();
        assert_eq!(w.items.len(), 2);
        assert_eq!((w.items[1].x, w.items[1].y), (plan.items[1].x, plan.items[1].y));
        assert!(matches!(parse_plan("{}"), Err(PlanError::Format(_))));
        assert!(matches!(parse_wpl("QGC WPL 110\n1\t0\t3\t16\t0\t0\n"), Err(PlanError::Wpl { line: 2, .. })));
        let mut bad = plan.clone();
        bad.items[1].command = 31000;
        assert!(matches!(
            parse_plan(&write_plan(&bad)),
            Err(PlanError::Item { seq: 1, error: ItemError::Unsupported })
        ));
    }

    #[test]
    fn item_checks_give_the_mission_ack_codes() {
        let ok = wp(47.0, 8.0, 2.0);
        assert_eq!(ok.validate(), Ok(()));
        assert_eq!(MissionItem { frame: 1, ..ok }.validate().unwrap_err().code(), 2);
        assert_eq!(MissionItem { command: 31000, ..ok }.validate().unwrap_err().code(), 3);
        assert_eq!(MissionItem { x: 950_000_000, ..ok }.validate().unwrap_err().code(), 10);
        assert_eq!(MissionItem { y: -1_900_000_000, ..ok }.validate().unwrap_err().code(), 11);
        assert_eq!(MissionItem { z: f32::NAN, ..ok }.validate().unwrap_err().code(), 12);
        assert_eq!(MissionItem { params: [-1.0, 0.0, 0.0, 0.0], ..ok }.validate().unwrap_err().code(), 6);
        let speed = MissionItem {
            command: cmd::DO_CHANGE_SPEED,
            frame: frame::MISSION,
            params: [1.0, 2.0, -1.0, 0.0],
            x: 0,
            y: 0,
            z: 0.0,
            autocontinue: true,
        };
        assert_eq!(speed.validate(), Ok(()));
    }
}
