//! Mission files as ground stations write them: QGC `.plan` (JSON: the mission, the geofence
//! and the rally points) and QGC WPL 110 (tab-separated text; item 0 is the home position).
//!
//! A `.plan` is read as QGroundControl reads it: plan version 1 with mission version 2 (items
//! with a `params` array) and the older item shape (`coordinate` + `param1`..`param4`, QGC's
//! mission version 1 and `.mission` files); complex items (survey, corridor scan) by the
//! simple items QGC saved with them (`TransectStyleComplexItem.Items`). An item whose altitude
//! QGC computes from terrain data (`AltitudeMode` 3, "calculated above terrain") and that was
//! saved without it is given the planned home's altitude plus its `Altitude`: flat ground at
//! the home's height, the only terrain a simulator without a terrain model has. Each such
//! choice is reported in [`Plan::notes`].

use super::geo::{Geo, PX4_SITL_HOME};
use super::{ItemError, MissionItem, MissionType, cmd, frame};
use serde_json::Value;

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
    /// An item an autopilot would refuse (PX4's MISSION_ACK error).
    #[error("{list} item {seq} (command {command}): {error}")]
    Item {
        /// Which list: "mission", "fence" or "rally".
        list: &'static str,
        /// Item index in its list.
        seq: usize,
        /// MAV_CMD.
        command: u16,
        /// Why.
        error: ItemError,
    },
}

fn deg_e7(v: f64) -> i32 {
    (v * 1e7).round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

/// A mission with its planned home, geofence and rally points.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Plan {
    /// Mission items in order.
    pub items: Vec<MissionItem>,
    /// Geofence items (polygon vertices, circles), in upload order.
    pub fence: Vec<MissionItem>,
    /// Rally points.
    pub rally: Vec<MissionItem>,
    /// `plannedHomePosition` (QGC) or WPL item 0, if the file had one.
    pub home: Option<Geo>,
    /// What the reader decided for the file (terrain altitudes, complex items).
    pub notes: Vec<String>,
}

fn list_name(t: MissionType) -> &'static str {
    match t {
        MissionType::Mission => "mission",
        MissionType::Fence => "fence",
        MissionType::Rally => "rally",
    }
}

fn checked(items: Vec<MissionItem>, list: MissionType) -> Result<Vec<MissionItem>, PlanError> {
    for (seq, it) in items.iter().enumerate() {
        it.validate(list).map_err(|error| PlanError::Item {
            list: list_name(list),
            seq,
            command: it.command,
            error,
        })?;
    }
    Ok(items)
}

fn num(v: &Value, k: &str) -> Option<f64> {
    v.get(k).and_then(Value::as_f64)
}

/// `[lat, lon]` or `[lat, lon, alt]` of a JSON array.
fn coords(v: Option<&Value>) -> Option<Vec<f64>> {
    let a = v?.as_array()?;
    let n: Vec<f64> = a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect();
    (n.len() >= 2).then_some(n)
}

/// QGC's AltitudeMode 3: the altitude above terrain, which QGC turns into AMSL itself.
const ALT_MODE_CALC_ABOVE_TERRAIN: f64 = 3.0;

/// One simple item (either item shape), `where_` naming it in errors and notes.
fn simple_item(it: &Value, where_: &str, home: &Geo, notes: &mut Vec<String>) -> Result<MissionItem, PlanError> {
    let command = num(it, "command").ok_or_else(|| PlanError::Format(format!("{where_}: no command")))?;
    let frame_n = num(it, "frame").ok_or_else(|| PlanError::Format(format!("{where_}: no frame")))?;
    let p: Vec<f64> = match it.get("params").and_then(Value::as_array) {
        Some(a) if a.len() == 7 => a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect(),
        Some(a) => return Err(PlanError::Format(format!("{where_}: params has {} entries, not 7", a.len()))),
        None => {
            // The older shape: coordinate [lat, lon, alt] and param1..param4.
            let c = coords(it.get("coordinate"))
                .ok_or_else(|| PlanError::Format(format!("{where_}: neither params nor coordinate")))?;
            let pk = |k: &str| num(it, k).unwrap_or(f64::NAN);
            vec![
                pk("param1"),
                pk("param2"),
                pk("param3"),
                pk("param4"),
                c[0],
                c[1],
                c.get(2).copied().unwrap_or(f64::NAN),
            ]
        }
    };
    let mut z = p[6];
    if z.is_nan()
        && num(it, "AltitudeMode") == Some(ALT_MODE_CALC_ABOVE_TERRAIN)
        && let Some(above) = num(it, "Altitude")
    {
        z = home.alt_m + above;
        notes.push(format!(
            "{where_}: altitude {above} m above terrain (AltitudeMode 3) saved without terrain data: \
             {z:.1} m AMSL over flat ground at the planned home's {:.1} m",
            home.alt_m
        ));
    }
    let global = frame::is_global(frame_n as u8);
    let xy = |v: f64| {
        if !v.is_finite() {
            0
        } else if global {
            deg_e7(v)
        } else {
            v.round() as i32
        }
    };
    Ok(MissionItem {
        command: command as u16,
        frame: frame_n as u8,
        params: [p[0] as f32, p[1] as f32, p[2] as f32, p[3] as f32],
        x: xy(p[4]),
        y: xy(p[5]),
        z: z as f32,
        autocontinue: it.get("autoContinue").and_then(Value::as_bool).unwrap_or(true),
    })
}

/// The mission items of one entry of `mission.items`.
fn mission_entry(
    it: &Value,
    k: usize,
    home: &Geo,
    out: &mut Vec<MissionItem>,
    notes: &mut Vec<String>,
) -> Result<(), PlanError> {
    let kind = it.get("type").and_then(Value::as_str).unwrap_or("");
    match kind {
        "SimpleItem" | "missionItem" => out.push(simple_item(it, &format!("item {k}"), home, notes)?),
        "ComplexItem" => {
            let what = it.get("complexItemType").and_then(Value::as_str).unwrap_or("?");
            let saved = it.get("TransectStyleComplexItem").and_then(|t| t.get("Items")).and_then(Value::as_array);
            let Some(saved) = saved else {
                return Err(PlanError::Format(format!(
                    "item {k}: complex item {what:?} without the items QGC computes for it \
                     (open the plan in QGroundControl and save it again, or flatten it)"
                )));
            };
            for (j, s) in saved.iter().enumerate() {
                out.push(simple_item(s, &format!("item {k} ({what}) sub-item {j}"), home, notes)?);
            }
            notes.push(format!("item {k}: complex item {what:?} flown as the {} items QGC saved with it", saved.len()));
        }
        other => return Err(PlanError::Format(format!("item {k}: type {other:?} is not a QGC mission item"))),
    }
    Ok(())
}

/// The geofence of a plan as fence items (what QGC uploads): each polygon's vertices with
/// param1 = its vertex count, each circle with param1 = its radius.
fn fence_items(geofence: Option<&Value>) -> Result<Vec<MissionItem>, PlanError> {
    let mut out = Vec::new();
    let Some(g) = geofence else { return Ok(out) };
    let item = |command: u16, p1: f64, c: &[f64]| MissionItem {
        command,
        frame: frame::GLOBAL,
        params: [p1 as f32, 0.0, 0.0, 0.0],
        x: deg_e7(c[0]),
        y: deg_e7(c[1]),
        z: 0.0,
        autocontinue: true,
    };
    for (k, poly) in g.get("polygons").and_then(Value::as_array).into_iter().flatten().enumerate() {
        let inclusion = poly.get("inclusion").and_then(Value::as_bool).unwrap_or(true);
        let vertices = poly.get("polygon").and_then(Value::as_array).map(Vec::as_slice).unwrap_or_default();
        let command =
            if inclusion { cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION } else { cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION };
        for v in vertices {
            let c = coords(Some(v)).ok_or_else(|| PlanError::Format(format!("geoFence polygon {k}: a bad vertex")))?;
            out.push(item(command, vertices.len() as f64, &c));
        }
    }
    for (k, circle) in g.get("circles").and_then(Value::as_array).into_iter().flatten().enumerate() {
        let inclusion = circle.get("inclusion").and_then(Value::as_bool).unwrap_or(true);
        let c = circle.get("circle");
        let centre = coords(c.and_then(|c| c.get("center")));
        let radius = c.and_then(|c| num(c, "radius"));
        let (Some(centre), Some(radius)) = (centre, radius) else {
            return Err(PlanError::Format(format!("geoFence circle {k}: no center or radius")));
        };
        let command = if inclusion { cmd::NAV_FENCE_CIRCLE_INCLUSION } else { cmd::NAV_FENCE_CIRCLE_EXCLUSION };
        out.push(item(command, radius, &centre));
    }
    Ok(out)
}

/// Rally points (QGC: altitude above home).
fn rally_items(rally: Option<&Value>) -> Result<Vec<MissionItem>, PlanError> {
    let points = rally.and_then(|r| r.get("points")).and_then(Value::as_array).map(Vec::as_slice).unwrap_or_default();
    points
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let c =
                coords(Some(p)).ok_or_else(|| PlanError::Format(format!("rally point {k}: not [lat, lon, alt]")))?;
            Ok(MissionItem {
                command: cmd::NAV_RALLY_POINT,
                frame: frame::GLOBAL_RELATIVE_ALT,
                params: [0.0; 4],
                x: deg_e7(c[0]),
                y: deg_e7(c[1]),
                z: c.get(2).copied().unwrap_or(0.0) as f32,
                autocontinue: true,
            })
        })
        .collect()
}

/// Reads a QGC `.plan` (or an older QGC `.mission`): mission, geofence and rally points, each
/// item checked as PX4 checks an upload.
///
/// # Errors
/// [`PlanError`] for malformed files or items an autopilot would refuse.
pub fn parse_plan(text: &str) -> Result<Plan, PlanError> {
    let v: Value = serde_json::from_str(text).map_err(|e| PlanError::Format(e.to_string()))?;
    let (mission, geofence, rally) = match v.get("fileType").and_then(Value::as_str) {
        Some("Plan") => {
            let m = v.get("mission").ok_or_else(|| PlanError::Format("no \"mission\"".into()))?;
            (m, v.get("geoFence"), v.get("rallyPoints"))
        }
        // QGC's older mission-only file: the mission at the top level.
        Some("Mission") => (&v, None, None),
        other => return Err(PlanError::Format(format!("fileType is {other:?}, not \"Plan\""))),
    };
    let home = match mission.get("plannedHomePosition") {
        Some(h @ Value::Array(_)) => coords(Some(h)),
        Some(h @ Value::Object(_)) => coords(h.get("coordinate")),
        _ => None,
    }
    .filter(|c| c.len() == 3 && c.iter().all(|x| x.is_finite()))
    .map(|c| Geo { lat_deg: c[0], lon_deg: c[1], alt_m: c[2] });
    let items = mission
        .get("items")
        .and_then(Value::as_array)
        .ok_or_else(|| PlanError::Format("mission.items is not a list".into()))?;
    let (mut out, mut notes) = (Vec::new(), Vec::new());
    let ground = home.unwrap_or(PX4_SITL_HOME);
    for (k, it) in items.iter().enumerate() {
        mission_entry(it, k, &ground, &mut out, &mut notes)?;
    }
    Ok(Plan {
        items: checked(out, MissionType::Mission)?,
        fence: checked(fence_items(geofence)?, MissionType::Fence)?,
        rally: checked(rally_items(rally)?, MissionType::Rally)?,
        home,
        notes,
    })
}

fn json_f(x: f64) -> String {
    if x.is_finite() { format!("{x}") } else { "null".into() }
}

/// The `geoFence` object of a plan (polygons and circles from fence items).
fn geofence_json(fence: &[MissionItem]) -> String {
    let deg = |v: i32| f64::from(v) * 1e-7;
    let (mut polygons, mut circles) = (Vec::new(), Vec::new());
    let mut k = 0;
    while k < fence.len() {
        let it = &fence[k];
        match it.command {
            cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION | cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION => {
                let n = ((it.params[0] + 0.5).floor().max(1.0) as usize).min(fence.len() - k);
                let v: Vec<String> = fence[k..k + n].iter().map(|p| format!("[{}, {}]", deg(p.x), deg(p.y))).collect();
                polygons.push(format!(
                    "{{\"inclusion\": {}, \"polygon\": [{}], \"version\": 1}}",
                    it.command == cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                    v.join(", ")
                ));
                k += n;
            }
            cmd::NAV_FENCE_CIRCLE_INCLUSION | cmd::NAV_FENCE_CIRCLE_EXCLUSION => {
                circles.push(format!(
                    "{{\"circle\": {{\"center\": [{}, {}], \"radius\": {}}}, \"inclusion\": {}, \"version\": 1}}",
                    deg(it.x),
                    deg(it.y),
                    it.params[0],
                    it.command == cmd::NAV_FENCE_CIRCLE_INCLUSION
                ));
                k += 1;
            }
            _ => k += 1,
        }
    }
    format!("{{\"circles\": [{}], \"polygons\": [{}], \"version\": 2}}", circles.join(", "), polygons.join(", "))
}

/// Writes a QGC `.plan` that QGroundControl and MAVSDK import (mission, geofence, rally
/// points).
pub fn write_plan(plan: &Plan) -> String {
    let home = plan.home.unwrap_or(PX4_SITL_HOME);
    let items: Vec<String> = plan
        .items
        .iter()
        .enumerate()
        .map(|(i, it)| {
            let p = it.params.map(f64::from);
            let global = frame::is_global(it.frame);
            let xy = |v: i32| if global { f64::from(v) * 1e-7 } else { f64::from(v) };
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
                json_f(xy(it.x)),
                json_f(xy(it.y)),
                json_f(f64::from(it.z))
            )
        })
        .collect();
    let rally: Vec<String> =
        plan.rally.iter().map(|r| format!("[{}, {}, {}]", f64::from(r.x) * 1e-7, f64::from(r.y) * 1e-7, r.z)).collect();
    format!(
        "{{\n  \"fileType\": \"Plan\", \"version\": 1, \"groundStation\": \"fieldpilot\",\n  \"geoFence\": {},\n  \"rallyPoints\": {{\"points\": [{}], \"version\": 2}},\n  \"mission\": {{\n    \"version\": 2, \"firmwareType\": 12, \"vehicleType\": 2, \"cruiseSpeed\": 15, \"hoverSpeed\": 5, \"globalPlanAltitudeMode\": 1,\n    \"plannedHomePosition\": [{}, {}, {}],\n    \"items\": [\n{}\n    ]\n  }}\n}}\n",
        geofence_json(&plan.fence),
        rally.join(", "),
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
        items.push(item);
    }
    Ok(Plan { items: checked(items, MissionType::Mission)?, home, ..Plan::default() })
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
        let plan = Plan {
            items: vec![wp(47.3978, 8.5456, 2.5), wp(47.39785, 8.54565, 3.0)],
            home: Some(PX4_SITL_HOME),
            ..Plan::default()
        };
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
            Err(PlanError::Item { seq: 1, error: ItemError::Unsupported, .. })
        ));
    }

    #[test]
    fn qgc_shapes_terrain_altitudes_complex_items_fences_and_rally_points() {
        // Mission version 2 items, an older-shape item, a terrain-mode item saved without its
        // AMSL altitude, a survey with its saved items, a fence and a rally point.
        let text = r#"{"fileType": "Plan", "version": 1,
          "geoFence": {"version": 2, "circles": [{"circle": {"center": [47.3977, 8.5456], "radius": 50}, "inclusion": true, "version": 1}],
                       "polygons": [{"inclusion": false, "polygon": [[47.39, 8.54], [47.391, 8.54], [47.391, 8.541]], "version": 1}]},
          "rallyPoints": {"version": 2, "points": [[47.398, 8.546, 12]]},
          "mission": {"version": 2, "plannedHomePosition": [47.3977, 8.5456, 488],
            "items": [
              {"type": "SimpleItem", "command": 22, "frame": 3, "autoContinue": true, "params": [0, 0, 0, null, 47.3977, 8.5456, 10]},
              {"type": "missionItem", "command": 16, "frame": 3, "autoContinue": true, "param1": 0, "param2": 0, "param3": 0, "param4": 0, "coordinate": [47.3978, 8.5456, 10]},
              {"type": "SimpleItem", "command": 16, "frame": 0, "autoContinue": true, "AltitudeMode": 3, "Altitude": 40, "params": [0, 0, 0, null, 47.3979, 8.5456, null]},
              {"type": "ComplexItem", "complexItemType": "survey", "version": 5,
               "TransectStyleComplexItem": {"Items": [
                  {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": true, "params": [0, 0, 0, null, 47.3980, 8.5457, 10]},
                  {"type": "SimpleItem", "command": 206, "frame": 2, "autoContinue": true, "params": [5, 0, 1, 0, 0, 0, 0]}]}}
            ]}}"#;
        let p = parse_plan(text).unwrap();
        assert_eq!(p.items.iter().map(|i| i.command).collect::<Vec<_>>(), vec![22, 16, 16, 16, 206]);
        assert_eq!(p.items[1].y, deg_e7(8.5456), "the older item shape");
        assert!((p.items[2].z - 528.0).abs() < 1e-3, "terrain altitude over flat ground: {}", p.items[2].z);
        assert_eq!(p.items[4].x, 0, "mission-frame params are not degrees");
        assert_eq!(p.notes.len(), 2, "{:?}", p.notes);
        assert_eq!(p.fence.len(), 4);
        assert_eq!(p.fence[0].command, cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION);
        assert_eq!(p.fence[0].params[0], 3.0);
        assert_eq!(p.fence[3].command, cmd::NAV_FENCE_CIRCLE_INCLUSION);
        assert_eq!(p.rally.len(), 1);
        // What we write reads back the same.
        let back = parse_plan(&write_plan(&p)).unwrap();
        // (NaN params make `==` false: compare what they print.)
        let show = |p: &Plan| format!("{:?} {:?} {:?}", p.items, p.fence, p.rally);
        assert_eq!(show(&back), show(&p));
        // A structure scan has no saved items: a clear error, no panic.
        let scan = text.replace(
            "\"survey\", \"version\": 5,\n               \"TransectStyleComplexItem\"",
            "\"StructureScan\", \"NoItems\"",
        );
        let e = parse_plan(&scan).unwrap_err().to_string();
        assert!(e.contains("StructureScan"), "{e}");
    }
}
