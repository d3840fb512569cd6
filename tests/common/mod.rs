//! Helpers shared by the integration tests.
#![allow(dead_code)]
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

pub mod gcs;

use fieldpilot::mission::MissionItem;
use fieldpilot::sitl::Sitl;
use fieldpilot::wire::Msg;
use fieldpilot::wire::dialect::std_msgs as m;
use fieldpilot::wire::frame::Frame;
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
        let item = m::MISSION_ITEM_INT_DATA {
            param1: it.params[0],
            param2: it.params[1],
            param3: it.params[2],
            param4: it.params[3],
            x: it.x,
            y: it.y,
            z: it.z,
            seq,
            command: num_traits::FromPrimitive::from_u16(it.command).unwrap(),
            target_system: 1,
            target_component: 1,
            frame: num_traits::FromPrimitive::from_u8(it.frame).unwrap(),
            current: u8::from(seq == 0),
            autocontinue: u8::from(it.autocontinue),
            mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
        };
        sitl.handle(1, &frame(245, 190, Msg::Std(m::MavMessage::MISSION_ITEM_INT(item))), &mut out);
    }
    let accepted = out.iter().any(|o| {
        matches!(&o.msg, Msg::Std(m::MavMessage::MISSION_ACK(a)) if a.mavtype == m::MavMissionResult::MAV_MISSION_ACCEPTED)
    });
    assert!(accepted, "the sim accepted the mission");
}
