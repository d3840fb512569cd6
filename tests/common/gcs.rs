//! A scripted ground station wired in-process to `fieldpilot sim`'s autopilot ([`Sitl`]): it
//! sends what QGroundControl, MAVProxy or a pymavlink script send on the GCS link (link 1,
//! from system 255, component 190), steps simulated time and keeps everything the vehicle
//! said. No sockets, no wall clock: a test of autopilot behaviour runs in milliseconds and the
//! same way every time.
#![allow(dead_code)]
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use fieldpilot::math::Vec3;
use fieldpilot::mission::{Geo, PX4_SITL_HOME};
use fieldpilot::sim::VehicleStatus;
use fieldpilot::sitl::{Outgoing, Sitl, SitlConfig};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use fieldpilot::wire::MavId;
use fieldpilot::wire::Msg;
use fieldpilot::wire::dialect::std_msgs as m;
use fieldpilot::wire::frame::Frame;
use fieldpilot::world::World;
use mavlink::{MavHeader, MavlinkVersion};
use num_traits::FromPrimitive;

/// The paper's room (5 m ceiling), one vehicle at the origin.
pub const ROOM: &str = r#"
format = "fieldpilot-world"
version = 1
name = "room"
[room]
floor_m = 0.0
ceiling_m = 5.0
[[vehicles]]
name = "uav0"
start_m = [0.0, 0.0, 1.5]
target_m = [0.0, 0.0, 1.5]
"#;

/// Open ground (a 1 km ceiling, so that the world also loads where the ceiling must be
/// finite), one vehicle at the origin.
pub const OPEN: &str = r#"
format = "fieldpilot-world"
version = 1
name = "open"
[room]
floor_m = 0.0
ceiling_m = 1000.0
[[vehicles]]
name = "uav0"
start_m = [0.0, 0.0, 1.5]
target_m = [0.0, 0.0, 1.5]
"#;

/// GCS link of vehicle 1.
pub const LINK: usize = 1;
/// The ground station's ids (QGC's).
pub const GCS: MavId = MavId::new(255, 190);

/// One item of an upload: MISSION_ITEM_INT's fields.
#[derive(Debug, Clone, Copy)]
pub struct Item {
    pub command: u16,
    pub frame: u8,
    pub p: [f32; 4],
    pub x: i32,
    pub y: i32,
    pub z: f32,
}

impl Item {
    /// A position item at local ENU `(e, n)` (m from the origin) and altitude `z` in `frame`
    /// (3 = above home, 0 = AMSL).
    pub fn at(command: u16, frame: u8, e: f64, n: f64, z: f32) -> Self {
        let g = PX4_SITL_HOME.offset(&Vec3::new(e, n, 0.0));
        Self {
            command,
            frame,
            p: [0.0, 0.0, 0.0, f32::NAN],
            x: (g.lat_deg * 1e7).round() as i32,
            y: (g.lon_deg * 1e7).round() as i32,
            z,
        }
    }

    /// An item without a position (MAV_FRAME_MISSION).
    pub fn cmd(command: u16, p: [f32; 4]) -> Self {
        Self { command, frame: 2, p, x: 0, y: 0, z: 0.0 }
    }
}

/// The ground station and the simulator it talks to.
pub struct Gcs {
    pub sitl: Sitl,
    /// What the vehicle sent on the GCS link, with the simulated time it went out: everything
    /// but the high-rate streams (attitude, positions, odometry, proximity, GPS, VFR_HUD),
    /// which a test reads from the physics instead; of those only the last of each is kept.
    pub heard: Vec<(f64, Msg)>,
    /// Sequence numbers of every MISSION_ITEM_REACHED heard, in order.
    reached: Vec<u16>,
    /// Highest altitude (world z, m) seen while stepping.
    pub max_z: f64,
}

/// Ids of the streams not kept in [`Gcs::heard`].
const STREAMS: [u32; 9] = [30, 31, 32, 33, 331, 330, 24, 74, 2];

fn frame(msg: Msg) -> Frame {
    let header = MavHeader { system_id: u32::from(GCS.system), component_id: GCS.component, sequence: 0 };
    Frame { header, version: MavlinkVersion::V2, msg, signed: false }
}

impl Gcs {
    /// A simulator on `world_toml`, vehicles on the ground (PX4 SITL).
    pub fn new(world_toml: &str) -> Self {
        let world = World::from_toml_str(world_toml, "test world").unwrap();
        let cfg = SitlConfig::new(world, Quadrotor::new(VehicleParams::cf2x()));
        Self { sitl: Sitl::try_new(cfg).unwrap(), heard: Vec::new(), reached: Vec::new(), max_z: f64::NEG_INFINITY }
    }

    fn keep(&mut self, out: Vec<Outgoing>) {
        use mavlink::Message as _;
        let t = self.sitl.time_s();
        for o in out.into_iter().filter(|o| o.link == LINK) {
            if let Msg::Std(m::MavMessage::MISSION_ITEM_REACHED(r)) = &o.msg {
                self.reached.push(r.seq);
            }
            if STREAMS.contains(&o.msg.message_id()) {
                continue;
            }
            self.heard.push((t, o.msg));
        }
    }

    /// Sends `msg` on the GCS link and returns what came back at once.
    pub fn send(&mut self, msg: Msg) -> Vec<Msg> {
        let mut out = Vec::new();
        self.sitl.handle(LINK, &frame(msg), &mut out);
        let now: Vec<Msg> = out.iter().filter(|o| o.link == LINK).map(|o| o.msg.clone()).collect();
        self.keep(out);
        now
    }

    /// COMMAND_LONG → the COMMAND_ACK result.
    pub fn long(&mut self, command: m::MavCmd, p: [f32; 7]) -> m::MavResult {
        let msg = Msg::Std(m::MavMessage::COMMAND_LONG(m::COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command,
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        }));
        ack_of(&self.send(msg), command)
    }

    /// COMMAND_INT → the COMMAND_ACK result.
    pub fn int(&mut self, command: m::MavCmd, frame: u8, p: [f32; 4], x: i32, y: i32, z: f32) -> m::MavResult {
        let msg = Msg::Std(m::MavMessage::COMMAND_INT(m::COMMAND_INT_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            x,
            y,
            z,
            command,
            target_system: 1,
            target_component: 1,
            frame: m::MavFrame::from_u8(frame).unwrap(),
            current: 0,
            autocontinue: 0,
        }));
        ack_of(&self.send(msg), command)
    }

    /// Uploads `items` as mission type `ty` the way a ground station does; returns the final
    /// MISSION_ACK (result and the mission type it carries).
    pub fn upload(&mut self, items: &[Item], ty: m::MavMissionType) -> (m::MavMissionResult, m::MavMissionType) {
        let count = Msg::Std(m::MavMessage::MISSION_COUNT(m::MISSION_COUNT_DATA {
            count: items.len() as u16,
            target_system: 1,
            target_component: 1,
            mission_type: ty,
            opaque_id: 0,
        }));
        let mut reply = self.send(count);
        for _ in 0..=items.len() {
            if let Some(a) = reply.iter().find_map(|x| match x {
                Msg::Std(m::MavMessage::MISSION_ACK(a)) => Some((a.mavtype, a.mission_type)),
                _ => None,
            }) {
                return a;
            }
            let Some(seq) = reply.iter().find_map(|x| match x {
                Msg::Std(m::MavMessage::MISSION_REQUEST_INT(r)) => Some(r.seq),
                _ => None,
            }) else {
                panic!("neither a request nor an ack: {reply:?}");
            };
            let it = items[usize::from(seq)];
            let msg = Msg::Std(m::MavMessage::MISSION_ITEM_INT(m::MISSION_ITEM_INT_DATA {
                param1: it.p[0],
                param2: it.p[1],
                param3: it.p[2],
                param4: it.p[3],
                x: it.x,
                y: it.y,
                z: it.z,
                seq,
                command: m::MavCmd::from_u16(it.command).unwrap(),
                target_system: 1,
                target_component: 1,
                frame: m::MavFrame::from_u8(it.frame).unwrap(),
                current: u8::from(seq == 0),
                autocontinue: 1,
                mission_type: ty,
            }));
            reply = self.send(msg);
        }
        panic!("upload did not end");
    }

    /// PARAM_SET `name` = `value` (REAL32).
    pub fn param(&mut self, name: &str, value: f32) -> Vec<Msg> {
        let mut id = [0u8; 16];
        id[..name.len()].copy_from_slice(name.as_bytes());
        self.send(Msg::Std(m::MavMessage::PARAM_SET(m::PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: id.into(),
            param_type: m::MavParamType::MAV_PARAM_TYPE_REAL32,
        })))
    }

    /// Steps the simulator until `done` holds (true) or `max_s` simulated seconds pass (false).
    pub fn run_until(&mut self, max_s: f64, mut done: impl FnMut(&Gcs) -> bool) -> bool {
        let end = self.sitl.time_s() + max_s;
        while self.sitl.time_s() < end {
            if done(self) {
                return true;
            }
            let mut out = Vec::new();
            self.sitl.step(&mut out);
            self.keep(out);
            self.max_z = self.max_z.max(self.pos().z);
        }
        done(self)
    }

    /// Steps `s` simulated seconds.
    pub fn run(&mut self, s: f64) {
        self.run_until(s, |_| false);
    }

    /// Vehicle 1's position (world ENU, m).
    pub fn pos(&self) -> Vec3 {
        self.sitl.sim().vehicles()[0].state().position_m
    }

    /// Vehicle 1's physical status.
    pub fn status(&self) -> VehicleStatus {
        self.sitl.sim().vehicles()[0].status()
    }

    pub fn landed(&self) -> bool {
        self.status() == VehicleStatus::Landed
    }

    pub fn crashed(&self) -> bool {
        matches!(self.status(), VehicleStatus::Crashed { .. })
    }

    pub fn armed(&self) -> bool {
        self.sitl.armed(0)
    }

    /// The geodetic position of local ENU `p`.
    pub fn geo(&self, p: Vec3) -> Geo {
        PX4_SITL_HOME.offset(&p)
    }

    /// Every STATUSTEXT heard, chunks put together (by id, in chunk order), in order.
    pub fn texts(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        let mut open: Vec<(u16, String)> = Vec::new();
        for (_, msg) in &self.heard {
            let Msg::Std(m::MavMessage::STATUSTEXT(s)) = msg else { continue };
            let bytes: Vec<u8> = s.text.iter().copied().take_while(|b| *b != 0).collect();
            let text = String::from_utf8_lossy(&bytes).to_string();
            let last = bytes.len() < 50;
            if s.id == 0 {
                out.push(text);
                continue;
            }
            match open.iter_mut().find(|(id, _)| *id == s.id) {
                Some((_, acc)) => acc.push_str(&text),
                None => open.push((s.id, text)),
            }
            if last && let Some(k) = open.iter().position(|(id, _)| *id == s.id) {
                out.push(open.remove(k).1);
            }
        }
        out.extend(open.into_iter().map(|(_, t)| t));
        out
    }

    /// True when some STATUSTEXT contains `needle`.
    pub fn said(&self, needle: &str) -> bool {
        self.texts().iter().any(|t| t.contains(needle))
    }

    /// The last EXTENDED_SYS_STATE.landed_state heard.
    pub fn landed_state(&self) -> Option<m::MavLandedState> {
        self.heard.iter().rev().find_map(|(_, x)| match x {
            Msg::Std(m::MavMessage::EXTENDED_SYS_STATE(e)) => Some(e.landed_state),
            _ => None,
        })
    }

    /// Sequence numbers of every MISSION_ITEM_REACHED heard.
    pub fn reached(&self) -> Vec<u16> {
        self.reached.clone()
    }

    /// True when MISSION_ITEM_REACHED `seq` was heard.
    pub fn has_reached(&self, seq: u16) -> bool {
        self.reached.contains(&seq)
    }

    /// Custom mode of the last HEARTBEAT heard.
    pub fn custom_mode(&self) -> Option<u32> {
        self.heard.iter().rev().find_map(|(_, x)| match x {
            Msg::Std(m::MavMessage::HEARTBEAT(h)) => Some(h.custom_mode),
            _ => None,
        })
    }
}

/// The result of the COMMAND_ACK for `command` in `msgs` (panics without one: every command
/// must be answered).
pub fn ack_of(msgs: &[Msg], command: m::MavCmd) -> m::MavResult {
    msgs.iter()
        .find_map(|x| match x {
            Msg::Std(m::MavMessage::COMMAND_ACK(a)) if a.command == command => Some(a.result),
            _ => None,
        })
        .unwrap_or_else(|| panic!("no COMMAND_ACK for {command:?} in {msgs:?}"))
}

/// AMSL altitude of world height `z` (m).
pub fn amsl(z: f64) -> f32 {
    (PX4_SITL_HOME.alt_m + z) as f32
}

/// (lat, lon) ×1e7 of local ENU (e, n).
pub fn latlon_e7(e: f64, n: f64) -> (i32, i32) {
    let g = PX4_SITL_HOME.offset(&Vec3::new(e, n, 0.0));
    ((g.lat_deg * 1e7).round() as i32, (g.lon_deg * 1e7).round() as i32)
}
