//! Mission files as ground stations write them: QGC `.plan` (JSON, mission version 2) and
//! QGC WPL 110 (tab-separated text; item 0 is the home position).

use super::geo::{Geo, PX4_SITL_HOME};
use super::{ItemError, MissionItem};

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
        item.validate(super::MissionType::Mission).map_err(|error| PlanError::Item { seq, error })?;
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
        item.validate(super::MissionType::Mission).map_err(|error| PlanError::Item { seq: items.len(), error })?;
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
    use crate::mission::{cmd, frame};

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
}
