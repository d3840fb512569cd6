//! Helpers shared by the integration tests.
#![allow(dead_code)]
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

pub mod copter;
pub mod gcs;

use fieldpilot::wire::MavId;

use fieldpilot::bridge::{Bridge, BridgeConfig};
use fieldpilot::link::loopback::{Loopback, LoopbackConfig};
use fieldpilot::mission::{MissionItem, parse_plan};
use fieldpilot::sitl::{Sitl, SitlConfig};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use fieldpilot::wire::Msg;
use fieldpilot::wire::dialect::std_msgs as m;
use fieldpilot::wire::frame::Frame;
use fieldpilot::world::World;
use mavlink::{MavHeader, MavlinkVersion};
use std::path::PathBuf;
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A fresh, empty directory under the target directory for one test.
pub fn scratch_dir(name: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let k = N.fetch_add(1, Ordering::SeqCst);
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}-{k}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

/// Runs the `fieldpilot` binary with arguments.
pub fn fieldpilot(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fieldpilot")).args(args).output().expect("run fieldpilot")
}

/// A parsed trajectory CSV: header names and rows of numbers.
pub struct Csv {
    pub header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Csv {
    pub fn read(path: &std::path::Path) -> Self {
        let text = std::fs::read_to_string(path).expect("read csv");
        let mut lines = text.lines();
        let header = lines.next().expect("header").split(',').map(str::to_owned).collect();
        let rows = lines.map(|l| l.split(',').map(|v| v.parse().expect("number")).collect()).collect();
        Self { header, rows }
    }

    pub fn col(&self, name: &str) -> usize {
        self.header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name} in {:?}", self.header))
    }

    pub fn last(&self, name: &str) -> f64 {
        let c = self.col(name);
        self.rows.last().expect("rows")[c]
    }
}

/// A frame from `system_id`/`component_id`, as it arrives over a link.
pub fn frame(system_id: u8, component_id: u8, msg: Msg) -> Frame {
    let header = MavHeader { system_id: u32::from(system_id), component_id, sequence: 0 };
    Frame { header, version: MavlinkVersion::V2, msg, signed: false }
}

/// `missions/forest_crossing.plan` (take-off, a waypoint, land) uploaded to a sim whose
/// vehicle starts in the air, and one bridge, wired in-process; the bridge's clock runs at
/// `bridge_clock_per_sim_s` of simulated time, it ticks every 25th control period.
pub fn forest_crossing_in_the_air(bridge_clock_per_sim_s: f64) -> Loopback {
    let world = World::from_file(std::path::Path::new("missions/worlds/forest_crossing.toml")).unwrap().only_vehicle(0);
    let mut cfg = SitlConfig::new(world, Quadrotor::new(VehicleParams::cf2x()));
    cfg.start_on_ground = false;
    let mut sitl = Sitl::try_new(cfg).unwrap();
    let plan = parse_plan(&std::fs::read_to_string("missions/forest_crossing.plan").unwrap()).unwrap();
    upload_over_gcs_link(&mut sitl, &plan.items);
    let bridge = Bridge::try_new(BridgeConfig::new(1), Quadrotor::new(VehicleParams::cf2x())).unwrap();
    let cfg = LoopbackConfig { bridge_clock_per_sim_s, bridge_tick_every: 25, resend_tries: 3 };
    Loopback::new(sitl, vec![bridge], cfg)
}

/// MAV_CMD_MISSION_START addressed to the bridge of vehicle 1, as a ground station sends it.
pub fn mission_start() -> Msg {
    Msg::Std(m::MavMessage::COMMAND_LONG(m::COMMAND_LONG_DATA {
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        command: m::MavCmd::MAV_CMD_MISSION_START,
        target_system: 1,
        target_component: 196,
        confirmation: 0,
    }))
}

/// Uploads `items` over the sim's GCS link (link 1) the way a ground station does.
pub fn upload_over_gcs_link(sitl: &mut Sitl, items: &[MissionItem]) {
    let mut out = Vec::new();
    let count = m::MISSION_COUNT_DATA {
        count: items.len() as u16,
        target_system: 1,
        target_component: 1,
        mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    };
    sitl.handle(1, &frame(245, 190, Msg::Std(m::MavMessage::MISSION_COUNT(count))), &mut out);
    for _ in 0..=items.len() {
        let Some(seq) = out.iter().find_map(|o| match &o.msg {
            Msg::Std(m::MavMessage::MISSION_REQUEST_INT(r)) => Some(r.seq),
            _ => None,
        }) else {
            break;
        };
        out.clear();
        let it = items[usize::from(seq)];
        let item = it.to_item_int(seq, MavId::new(1, 1), seq == 0, m::MavMissionType::MAV_MISSION_TYPE_MISSION);
        sitl.handle(1, &frame(245, 190, Msg::Std(m::MavMessage::MISSION_ITEM_INT(item))), &mut out);
    }
    let accepted = out.iter().any(|o| {
        matches!(&o.msg, Msg::Std(m::MavMessage::MISSION_ACK(a)) if a.mavtype == m::MavMissionResult::MAV_MISSION_ACCEPTED)
    });
    assert!(accepted, "the sim accepted the mission");
}

/// One trial of a world family's world `seed` (`fieldpilot world --scenario F --seed S`),
/// in-process on the ideal proximity, 60 s: each vehicle's record.
pub fn fly_family(
    family: fieldpilot::world::families::Family,
    seed: u64,
    params: fieldpilot::control::AvoidParams,
    realism: fieldpilot::sim::Realism,
) -> Vec<fieldpilot::eval::experiment::VehicleRecord> {
    use fieldpilot::eval::experiment::{Cell, Method, Scenario, SensorChoice, fly, records_of};
    let model = Quadrotor::new(VehicleParams::cf2x());
    let cascade = fieldpilot::control::DrlCascade::shipped(model.clone());
    let world = family.world(seed).expect("the world generates");
    let cell = Cell {
        label: "t".into(),
        scenario: Scenario::Family(family),
        method: Method::Apf(params),
        sensor: SensorChoice::Ideal,
        max_steps: 3000,
        realism,
    };
    let r = fly(&model, &cascade, &cell, &world, seed).expect("APF needs no path");
    records_of(&world, &r, fieldpilot::sim::SimConfig::default().control_dt())
}
