//! `fieldpilot mission FILE`: reads a mission file (QGC .plan or WPL 110) as the simulator and
//! the tools read it, and says what PX4 would say of it: every item checked as PX4 checks an
//! upload, then PX4's feasibility check as a vehicle on the ground at the planned home would
//! run it. `--json` prints the items as MISSION_ITEM_INT fields (what `tools/` upload).

use super::common::parse_home;
use anyhow::Result;
use clap::Args;
use fieldpilot::mission::feasibility::{self, Context};
use fieldpilot::mission::geofence::Geofence;
use fieldpilot::mission::{MissionItem, PX4_SITL_HOME, Plan, parse_plan, parse_wpl, write_wpl};
use fieldpilot::wire::dialect::std_msgs as m;
use num_traits::FromPrimitive;
use std::path::PathBuf;
use std::process::ExitCode;

/// `fieldpilot mission`: read and check a mission file.
#[derive(Args, Debug)]
pub(crate) struct MissionArgs {
    /// A QGC `.plan` (or older `.mission`) or a QGC WPL 110 file.
    file: PathBuf,
    /// Print JSON: home, mission, fence and rally items (MISSION_ITEM_INT fields), the
    /// reader's notes and PX4's verdict.
    #[arg(long)]
    json: bool,
    /// Home for the checks, LAT,LON,ALT (default: the file's planned home, else PX4 SITL's).
    #[arg(long, value_name = "LAT,LON,ALT")]
    home: Option<String>,
    /// NAV_ACC_RAD for the checks (m; fieldpilot sim's default).
    #[arg(long, default_value_t = 0.3)]
    acceptance_radius: f64,
    /// Also write the mission as QGC WPL 110 here (row 0 the home, as MAVProxy's `wp load`
    /// and Mission Planner read it).
    #[arg(long, value_name = "FILE")]
    wpl: Option<PathBuf>,
}

fn read(path: &std::path::Path) -> Result<Plan, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let parsed = if text.trim_start().starts_with("QGC WPL") { parse_wpl(&text) } else { parse_plan(&text) };
    parsed.map_err(|e| format!("{}: {e}", path.display()))
}

fn name(command: u16) -> String {
    m::MavCmd::from_u16(command).map_or_else(|| format!("command {command}"), |c| format!("{c:?}"))
}

fn json_num(x: f64) -> String {
    if x.is_finite() { format!("{x}") } else { "null".into() }
}

fn item_json(seq: usize, it: &MissionItem) -> String {
    format!(
        "{{\"seq\": {seq}, \"command\": {}, \"frame\": {}, \"param1\": {}, \"param2\": {}, \"param3\": {}, \"param4\": {}, \"x\": {}, \"y\": {}, \"z\": {}, \"autocontinue\": {}}}",
        it.command,
        it.frame,
        json_num(f64::from(it.params[0])),
        json_num(f64::from(it.params[1])),
        json_num(f64::from(it.params[2])),
        json_num(f64::from(it.params[3])),
        it.x,
        it.y,
        json_num(f64::from(it.z)),
        u8::from(it.autocontinue)
    )
}

fn quote(s: &str) -> String {
    serde_json::Value::String(s.to_string()).to_string()
}

pub(crate) fn mission(a: MissionArgs) -> Result<ExitCode> {
    let plan = match read(&a.file) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("fieldpilot mission: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    let home = match &a.home {
        Some(h) => parse_home(h)?,
        None => plan.home.unwrap_or(PX4_SITL_HOME),
    };
    let fence = Geofence::from_items(&plan.fence, &home).unwrap_or_default();
    let cx = Context {
        landed: true,
        home,
        acceptance_radius_m: a.acceptance_radius,
        max_first_waypoint_m: 10_000.0,
        takeoff_land_required: 0,
        fence: Some(&fence),
    };
    let verdict = feasibility::check(&plan.items, &cx);
    if let Some(out) = &a.wpl {
        let wpl = write_wpl(&Plan { home: Some(home), ..plan.clone() });
        std::fs::write(out, wpl).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", out.display()))?;
    }
    if a.json {
        let list = |items: &[MissionItem]| {
            items.iter().enumerate().map(|(k, i)| item_json(k, i)).collect::<Vec<_>>().join(", ")
        };
        let strings = |v: &[String]| v.iter().map(|s| quote(s)).collect::<Vec<_>>().join(", ");
        println!(
            "{{\"home\": [{}, {}, {}], \"mission\": [{}], \"fence\": [{}], \"rally\": [{}], \"notes\": [{}], \"px4\": {{\"error\": {}, \"warnings\": [{}]}}}}",
            home.lat_deg,
            home.lon_deg,
            home.alt_m,
            list(&plan.items),
            list(&plan.fence),
            list(&plan.rally),
            strings(&plan.notes),
            verdict.error.as_deref().map_or_else(|| "null".to_string(), quote),
            strings(&verdict.warnings)
        );
    } else {
        println!(
            "fieldpilot mission: {}: {} mission items, {} fence items, {} rally points; home {:.7} {:.7} {:.1} m",
            a.file.display(),
            plan.items.len(),
            plan.fence.len(),
            plan.rally.len(),
            home.lat_deg,
            home.lon_deg,
            home.alt_m
        );
        for n in &plan.notes {
            println!("note: {n}");
        }
        for (k, it) in plan.items.iter().enumerate() {
            println!(
                "{k:>4}  {:<36} frame {} p [{}, {}, {}, {}] x {} y {} z {}",
                name(it.command),
                it.frame,
                it.params[0],
                it.params[1],
                it.params[2],
                it.params[3],
                it.x,
                it.y,
                it.z
            );
        }
        for w in &verdict.warnings {
            println!("PX4 would warn: {w}");
        }
        match &verdict.error {
            Some(e) => println!("PX4 would refuse to fly it: {e}"),
            None => println!("PX4 would fly it (feasibility check passed, on the ground at home)"),
        }
    }
    Ok(if verdict.error.is_some() { ExitCode::from(1) } else { ExitCode::SUCCESS })
}
