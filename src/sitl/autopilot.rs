//! One simulated PX4-like autopilot: its state (mode, arming, home, failsafe, parameters, the
//! offboard input, the mission, the flight reference) and the dispatch of incoming
//! messages to the parts that own them — [`super::setpoints`], [`super::mission_server`],
//! the commands (`commands.rs`), the parameter service — plus the bookkeeping after each
//! physics step. Flying the modes is `flight.rs`. Inputs are decoded messages and the physics
//! state; outputs are [`Event`]s and the motor command of each control period.
//!
//! SET_MODE (superseded by DO_SET_MODE) is still sent by older QGC and PX4 still accepts it,
//! so it is handled here on purpose.
#![allow(deprecated)]

use super::arming::{Arming, AutoDisarm, DisarmAfter};
use super::failsafe::Failsafes;
use super::messages::{Command, Event, say};
use super::mission_server::{Change, MissionStore};
use super::nav::Nav;
use super::params::Params;
use super::progress::{Auto, Phase};
use super::setpoints::{self, Offboard, Offered};
use super::stats::SitlStats;
use super::telemetry::{self, Status, Streams};
use crate::control::{Controller, DrlCascade, Se3Controller};
use crate::estimate::Estimate;
use crate::math::Vec3;
use crate::mission::Geo;
use crate::mission::feasibility::{self, Verdict};
use crate::mission::geofence::{Geofence, within_limits};
use crate::rng::ComponentRng;
use crate::sim::{CollisionEvent, Sim};
use crate::vehicle::{Quadrotor, RigidBodyState};
use crate::wire::MavId;
use crate::wire::dialect::{own, std_msgs as m};
use crate::wire::{Msg, Px4Mode};
use crate::world::Hit;

/// Which controller the simulated autopilot flies its own modes with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InnerLoop {
    /// The paper's DRL cascade (shipped policies).
    #[default]
    Drl,
    /// The SE(3) geometric controller.
    Se3,
}

/// Where a message came from and the time it arrived.
pub(super) struct Ctx {
    pub link: usize,
    pub peer_sys: u8,
    pub peer_comp: u8,
    pub time_s: f64,
    pub origin: Geo,
    pub unix_boot_us: u64,
}

/// One autopilot: a dispatch over the parts that own their state. The parts in sibling files
/// (`commands.rs`, `flight.rs`, `mission_exec.rs`, `rtl.rs`) extend it.
#[derive(Debug)]
pub(super) struct Autopilot {
    pub(super) index: usize,
    /// The vehicle's tracing span (`vehicle{system=N}`): what it logs is logged inside it.
    pub(super) span: tracing::Span,
    pub(super) params: Params,
    /// The controllers it flies its own modes with.
    pub(super) ctl: Controllers,
    pub(super) arming: Arming,
    pub(super) mode: Px4Mode,
    pub(super) home: Vec3,
    /// The offboard input (and whether lockstep waits for it).
    pub(super) offboard: Offboard,
    /// The reference the position modes fly.
    pub(super) nav: Option<Nav>,
    /// The mission, fence and rally lists (the mission protocol's store).
    pub(super) mission: MissionStore,
    /// What the auto modes are flying: the mission item, the return, takeoff, ROI, speed.
    pub(super) auto: Auto,
    /// Height of the room's ceiling (world z; infinite in open sky).
    pub(super) ceiling_z: f64,
    pub(super) failsafes: Failsafes,
    /// UNIX time at boot (µs), for NAV_DELAY's time of day.
    pub(super) unix_boot_us: u64,
    /// The streams of the onboard and the ground-station link.
    pub(super) streams: [Streams; 2],
    /// What the autopilot believes its state is (issue #28): the simulator's truth, or its
    /// estimate; everything it does and reports about itself uses this, its proximity sensor
    /// and FIELDPILOT_GROUND_TRUTH the truth.
    pub(super) est: Estimate,
}

/// The controllers the autopilot flies its own modes with (SIM_CONTROLLER picks one).
#[derive(Debug)]
pub(super) struct Controllers {
    pub(super) drl: DrlCascade,
    pub(super) se3: Se3Controller,
    pub(super) model: Quadrotor,
}

impl Autopilot {
    pub(super) fn new(
        index: usize,
        model: &Quadrotor,
        inner: InnerLoop,
        home: Vec3,
        ceiling_z: f64,
        in_air: bool,
    ) -> Self {
        let hover = (1.0 / model.params().rotor.thrust_to_weight) as f32;
        let mut params = Params::new((index + 1) as u8, hover);
        if inner == InnerLoop::Se3 {
            let _ = params.set("SIM_CONTROLLER", 1.0);
        }
        Self {
            index,
            span: tracing::info_span!(target: "fieldpilot::sim", "vehicle", system = index + 1),
            params,
            ctl: Controllers {
                drl: DrlCascade::shipped(model.clone()),
                se3: Se3Controller::new(model.clone()),
                model: model.clone(),
            },
            arming: Arming::new(in_air),
            mode: Px4Mode::Loiter,
            home,
            offboard: Offboard::default(),
            nav: None,
            mission: MissionStore::new(),
            auto: Auto::default(),
            ceiling_z,
            failsafes: Failsafes::default(),
            unix_boot_us: 0,
            streams: [Streams::onboard(), Streams::gcs()],
            est: Estimate::truth(&RigidBodyState::at_rest(home, 0.0, 0.0)),
        }
    }

    pub(super) fn mode(&self) -> Px4Mode {
        self.mode
    }

    pub(super) fn armed(&self) -> bool {
        self.arming.armed()
    }

    pub(super) fn setpoint_stamp_ms(&self) -> u32 {
        self.offboard.stamp_ms()
    }

    pub(super) fn max_thrust_n(&self) -> f64 {
        self.ctl.model.params().rotor.thrust_to_weight * self.ctl.model.params().weight_n()
    }

    /// The offboard proof of life (COM_OF_LOSS_T) holds at `t`.
    pub(super) fn offboard_fresh(&self, t: f64) -> bool {
        self.offboard.fresh(t, f64::from(self.params.get("COM_OF_LOSS_T")))
    }

    pub(super) fn set_mode(&mut self, mode: Px4Mode, why: &str, ev: &mut Vec<Event>) {
        if self.mode != mode {
            self.mode = mode;
            self.failsafes.mode_changed();
            // Hold keeps the reference where it is now (after a takeoff or a waypoint the
            // carrot is on the target); every other mode starts its own.
            self.nav = match (mode, self.nav) {
                (Px4Mode::Loiter, Some(n)) => Some(Nav { target: n.carrot, yaw_target: None, ..n }),
                _ => None,
            };
            self.auto.rtl = None;
            // A mission resumes at its current item, which is flown afresh.
            self.auto.run.next_item();
            self.offboard.rate_attitude = None;
            if mode != Px4Mode::Takeoff {
                self.auto.takeoff_target = None;
            }
            if mode == Px4Mode::Mission {
                self.mission.complete = false;
            }
            tracing::info!(target: "fieldpilot::sim", mode = mode.name(), why, "mode changed");
            say(ev, m::MavSeverity::MAV_SEVERITY_INFO, &format!("{} mode{why}", mode.name()));
        }
    }

    pub(super) fn arm(&mut self, t: f64, ev: &mut Vec<Event>) {
        if self.arming.arm(t) {
            tracing::info!(target: "fieldpilot::sim", time_s = t, "armed");
            say(ev, m::MavSeverity::MAV_SEVERITY_INFO, "Armed");
        }
    }

    pub(super) fn disarm(&mut self, why: &str, ev: &mut Vec<Event>) {
        if self.arming.disarm() {
            self.failsafes.disarmed();
            self.ctl.drl.reset();
            self.ctl.se3.reset();
            tracing::info!(target: "fieldpilot::sim", why, "disarmed");
            say(ev, m::MavSeverity::MAV_SEVERITY_INFO, &format!("Disarmed{why}"));
        }
    }

    /// Can the vehicle be armed? (PX4's pre-arm checks, reduced to what the sim knows.)
    pub(super) fn armable(&self) -> bool {
        !self.arming.crashed()
    }

    /// HEARTBEAT.system_status as PX4's `HEARTBEAT.hpp` sets it: STANDBY disarmed, ACTIVE
    /// armed, CRITICAL armed with a failsafe in force; EMERGENCY after a crash.
    fn system_status(&self) -> m::MavState {
        if self.arming.crashed() {
            m::MavState::MAV_STATE_EMERGENCY
        } else if self.armed() && self.failsafes.active() {
            m::MavState::MAV_STATE_CRITICAL
        } else if self.armed() {
            m::MavState::MAV_STATE_ACTIVE
        } else {
            m::MavState::MAV_STATE_STANDBY
        }
    }

    /// What telemetry reports now (`s` the vehicle's state, `landed` its contact).
    pub(super) fn status(&self, s: &RigidBodyState, landed: bool) -> Status {
        Status {
            mode: self.mode,
            base_mode: self.base_mode(),
            system_status: self.system_status(),
            armable: self.armable(),
            home: self.home,
            mission_current: self.mission.current,
            mission_count: self.mission.items.len() as u16,
            mission_state: self.mission_state(),
            landed_state: self.landed_state(landed),
            throttle: self.throttle(s),
            battery: self.arming.battery(),
            proximity_noise_m: f64::from(self.params.get("SIM_PRX_NOISE")),
            proximity_failed: self.failsafes.proximity_failed,
            geofence: self.geofence_active().then_some(!self.failsafes.breached()),
            list_ids: [
                super::mission_server::list_id(&self.mission.items),
                super::mission_server::list_id(&self.mission.fence),
                super::mission_server::list_id(&self.mission.rally),
            ],
        }
    }

    /// Appends the telemetry due now on both links.
    pub(super) fn telemetry_due(
        &mut self,
        sim: &Sim,
        ctx: &telemetry::Ctx,
        rng: &mut ComponentRng,
        ev: &mut Vec<Event>,
    ) {
        let v = &sim.vehicles()[self.index];
        let status = self.status(&self.est.state, v.status() == crate::sim::VehicleStatus::Landed);
        let est = self.est;
        let v = telemetry::Vehicle { status: &status, i: self.index, sim, est: &est };
        telemetry::due(&mut self.streams, &mut self.mission.dirty, &v, ctx, rng, ev);
    }

    /// Message `id` built now (REQUEST_MESSAGE, lockstep publishing), or `None`.
    pub(super) fn build(&self, id: u32, sim: &Sim, origin: Geo, unix_boot_us: u64, t: f64) -> Option<Vec<Msg>> {
        let v = &sim.vehicles()[self.index];
        let status = self.status(&self.est.state, v.status() == crate::sim::VehicleStatus::Landed);
        telemetry::build(id, &telemetry::View::new(&status, self.index, sim, &self.est, origin, unix_boot_us, t))
    }

    // ---------------------------------------------------------------- incoming messages

    pub(super) fn handle(&mut self, ctx: &Ctx, msg: &Msg, sim: &Sim, ev: &mut Vec<Event>, st: &mut SitlStats) {
        let peer = MavId::new(ctx.peer_sys, ctx.peer_comp);
        let t = ctx.time_s;
        match msg {
            Msg::Std(m::MavMessage::HEARTBEAT(h)) if h.mavtype == m::MavType::MAV_TYPE_GCS => {
                if self.failsafes.on_gcs_heartbeat(t) {
                    say(ev, m::MavSeverity::MAV_SEVERITY_INFO, "Data link regained");
                }
            }
            Msg::Std(m::MavMessage::COMMAND_LONG(c)) => {
                self.command_and_ack(&Command::long(c), ctx, sim, ev, st);
            }
            Msg::Std(m::MavMessage::COMMAND_INT(c)) => match Command::int(c) {
                Some(cmd) => self.command_and_ack(&cmd, ctx, sim, ev, st),
                None => {
                    st.refused_commands += 1;
                    let peer = MavId::new(ctx.peer_sys, ctx.peer_comp);
                    let ack = super::messages::command_ack(c.command, m::MavResult::MAV_RESULT_DENIED, peer);
                    ev.push(Event::Send { link: ctx.link, msg: ack });
                }
            },
            Msg::Std(m::MavMessage::SET_MODE(s)) => {
                // Superseded by DO_SET_MODE, still sent by older QGC; no ACK exists for it.
                if let Some(mode) = Px4Mode::from_custom_mode(s.custom_mode) {
                    let _ = self.request_mode(mode, t, ctx.origin, sim, ev);
                }
            }
            Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(s)) => {
                self.offer_setpoint(setpoints::attitude(s), s.time_boot_ms, t, ev, st);
            }
            Msg::Std(m::MavMessage::SET_POSITION_TARGET_LOCAL_NED(s)) => {
                let r = setpoints::position(s, &self.est.state, self.home);
                self.offer_setpoint(r, s.time_boot_ms, t, ev, st);
            }
            Msg::Own(own::MavMessage::FIELDPILOT_MOTOR_SETPOINT(s)) => {
                self.offer_setpoint(setpoints::motors(s), s.time_boot_ms, t, ev, st);
            }
            Msg::Std(
                m::MavMessage::PARAM_REQUEST_LIST(_)
                | m::MavMessage::PARAM_REQUEST_READ(_)
                | m::MavMessage::PARAM_SET(_),
            ) => {
                let mut out = Vec::new();
                self.params.handle(msg, &mut out, st);
                ev.extend(out.into_iter().map(|msg| Event::Send { link: ctx.link, msg }));
            }
            Msg::Std(m::MavMessage::FILE_TRANSFER_PROTOCOL(f)) => {
                if let Some(reply) = ftp_reply(f, peer) {
                    ev.push(Event::Send { link: ctx.link, msg: reply });
                }
            }
            Msg::Std(m::MavMessage::TIMESYNC(ts)) if ts.tc1 == 0 => {
                let now_ns = (t * 1e9) as i64;
                ev.push(Event::Send {
                    link: ctx.link,
                    msg: Msg::Std(m::MavMessage::TIMESYNC(m::TIMESYNC_DATA {
                        tc1: now_ns,
                        ts1: ts.ts1,
                        target_system: peer.system,
                        target_component: peer.component,
                    })),
                });
            }
            _ => {
                let mut out = Vec::new();
                let change = self.mission.handle(msg, ctx.link, peer, &mut out, st);
                ev.extend(out.into_iter().map(|msg| Event::Send { link: ctx.link, msg }));
                self.mission_changed(change, ctx, sim, ev);
            }
        }
    }

    /// What a mission-protocol message changed, acted on.
    fn mission_changed(&mut self, change: Option<Change>, ctx: &Ctx, sim: &Sim, ev: &mut Vec<Event>) {
        match change {
            Some(Change::Replaced) => {
                self.mission_moved(true);
                let landed = sim.vehicles()[self.index].status() == crate::sim::VehicleStatus::Landed;
                let v = self.feasibility(landed, &ctx.origin);
                for w in &v.warnings {
                    say(ev, m::MavSeverity::MAV_SEVERITY_WARNING, w);
                }
                if let Some(e) = &v.error {
                    say(ev, m::MavSeverity::MAV_SEVERITY_CRITICAL, e);
                }
            }
            Some(Change::Cleared) => {
                self.mission_moved(true);
                if self.mode == Px4Mode::Mission && self.armed() {
                    self.set_mode(Px4Mode::Loiter, " (mission cleared)", ev);
                }
            }
            Some(Change::CurrentSet) => self.mission_moved(false),
            Some(Change::Fence) => {
                // Checked at upload (the polygons group); nothing can fail here.
                self.failsafes.set_fence(Geofence::from_items(&self.mission.fence, &ctx.origin).unwrap_or_default());
            }
            Some(Change::Rally) | None => {}
        }
    }

    /// PX4's feasibility check of the stored mission (see [`feasibility`]).
    pub(super) fn feasibility(&self, landed: bool, origin: &Geo) -> Verdict {
        let cx = feasibility::Context {
            landed,
            home: origin.offset(&self.home),
            acceptance_radius_m: f64::from(self.params.get("NAV_ACC_RAD")),
            max_first_waypoint_m: f64::from(self.params.get("MIS_DIST_1WP")),
            takeoff_land_required: self.params.get("MIS_TKO_LAND_REQ") as u8,
            fence: Some(self.failsafes.geofence()),
        };
        feasibility::check(&self.mission.items, &cx)
    }

    /// The geofence is in force: an action is set and there is a fence or a distance limit.
    pub(super) fn geofence_active(&self) -> bool {
        self.params.get("GF_ACTION") as u8 != 0
            && (!self.failsafes.geofence().is_empty()
                || self.params.get("GF_MAX_HOR_DIST") > 0.0
                || self.params.get("GF_MAX_VER_DIST") > 0.0)
    }

    /// True when `p` (world ENU) is inside the fence and the distance limits.
    pub(super) fn fence_allows(&self, p: &Vec3) -> bool {
        let hor = f64::from(self.params.get("GF_MAX_HOR_DIST"));
        let ver = f64::from(self.params.get("GF_MAX_VER_DIST"));
        !self.geofence_active() || (self.failsafes.geofence().contains(p) && within_limits(p, &self.home, hor, ver))
    }

    /// PX4's geofence breach check (every 200 ms while flying): on leaving the fence, GF_ACTION
    /// once — 1 a warning, 2 Hold, 3 Return, 4 flight termination, 5 Land (a failsafe: the
    /// HEARTBEAT says CRITICAL); back inside, the check is armed again.
    pub(super) fn geofence_check(&mut self, s: &RigidBodyState, t: f64, ev: &mut Vec<Event>) {
        if !self.failsafes.fence_due(t) {
            return;
        }
        let inside = self.fence_allows(&s.position_m);
        let Some(a) = self.failsafes.fence_seen(inside, self.params.get("GF_ACTION") as u8) else { return };
        tracing::warn!(target: "fieldpilot::sim", time_s = t, action = a.what, "geofence breached");
        say(ev, m::MavSeverity::MAV_SEVERITY_CRITICAL, &format!("Geofence breached: {}", a.what));
        if let Some(mode) = a.mode {
            self.set_mode(mode, " (geofence)", ev);
        }
        self.failsafes.fired(&a);
    }

    fn offer_setpoint(
        &mut self,
        r: Result<setpoints::Setpoint, setpoints::SetpointRejection>,
        stamp: u32,
        t: f64,
        ev: &mut Vec<Event>,
        st: &mut SitlStats,
    ) {
        match self.offboard.offer(r, stamp, t) {
            Offered::Stale => st.stale_setpoints += 1,
            Offered::Taken => {
                // An answer to this tick's state or the one before (the sim did not wait
                // for it) puts the vehicle back under lockstep after a timeout: its companion
                // is answering again.
                if f64::from(stamp) + 20.5 >= (t * 1000.0).round() {
                    self.offboard.lockstep_paused = false;
                }
            }
            Offered::Rejected(why) => {
                st.rejected_setpoints += 1;
                // Rate-limited: the first rejection and then every 50th.
                if st.rejected_setpoints % 50 == 1 {
                    say(
                        ev,
                        m::MavSeverity::MAV_SEVERITY_WARNING,
                        &format!("Setpoint rejected: {why:?} ({} so far)", st.rejected_setpoints),
                    );
                }
            }
        }
    }

    // ---------------------------------------------------------------- after the physics

    /// After the physics step: landed-state bookkeeping and auto-disarm.
    pub(super) fn after_step(&mut self, landed: bool, t: f64, ev: &mut Vec<Event>) {
        let after = DisarmAfter {
            landed_s: f64::from(self.params.get("COM_DISARM_LAND")),
            preflight_s: f64::from(self.params.get("COM_DISARM_PRFLT")),
            taking_off: matches!(self.mode, Px4Mode::Takeoff | Px4Mode::Mission | Px4Mode::Offboard),
        };
        match self.arming.after_step(landed, t, &after) {
            Some(AutoDisarm::Landed) => {
                self.disarm(" (landed)", ev);
                if matches!(self.mode, Px4Mode::Land | Px4Mode::Rtl | Px4Mode::Mission) {
                    self.nav = None;
                }
            }
            Some(AutoDisarm::NoTakeoff) => self.disarm(" (no takeoff)", ev),
            None => {}
        }
    }

    /// A collision: disarm, report on both links.
    pub(super) fn crashed(&mut self, h: &CollisionEvent, sim: &Sim, ev: &mut Vec<Event>) {
        self.arming.crash();
        let s = sim.vehicles()[self.index].state();
        let (hit, index) = match h.hit {
            Hit::Floor => (own::FieldpilotHit::FIELDPILOT_HIT_FLOOR, 0),
            Hit::Ceiling => (own::FieldpilotHit::FIELDPILOT_HIT_CEILING, 0),
            Hit::Cylinder(k) => (own::FieldpilotHit::FIELDPILOT_HIT_CYLINDER, k as u16),
            Hit::Box(k) => (own::FieldpilotHit::FIELDPILOT_HIT_BOX, k as u16),
            Hit::Prism(k) => (own::FieldpilotHit::FIELDPILOT_HIT_PRISM, k as u16),
            Hit::Vehicle(k) => (own::FieldpilotHit::FIELDPILOT_HIT_VEHICLE, k as u16),
        };
        let ned = crate::frames::enu_to_ned(&(s.position_m - self.home));
        tracing::warn!(target: "fieldpilot::sim", time_s = h.time_s, hit = %h.hit, "collision");
        say(ev, m::MavSeverity::MAV_SEVERITY_CRITICAL, &format!("Collision with {}: vehicle stopped", h.hit));
        ev.push(Event::Both(Msg::Own(own::MavMessage::FIELDPILOT_COLLISION(own::FIELDPILOT_COLLISION_DATA {
            time_boot_ms: (h.time_s * 1000.0).round() as u32,
            index,
            position: [ned.x as f32, ned.y as f32, ned.z as f32],
            speed: s.velocity_mps.norm() as f32,
            hit,
        }))));
    }

    fn landed_state(&self, landed: bool) -> m::MavLandedState {
        use m::MavLandedState as L;
        if landed {
            L::MAV_LANDED_STATE_ON_GROUND
        } else if matches!(self.mode, Px4Mode::Land)
            || (matches!(self.mode, Px4Mode::Rtl | Px4Mode::Mission)
                && self.auto.rtl.is_some_and(|r| r.phase == Phase::Land))
            || (self.mode == Px4Mode::Mission && self.auto.run.landing)
        {
            L::MAV_LANDED_STATE_LANDING
        } else if self.mode == Px4Mode::Takeoff {
            L::MAV_LANDED_STATE_TAKEOFF
        } else {
            L::MAV_LANDED_STATE_IN_AIR
        }
    }

    fn mission_state(&self) -> m::MissionState {
        use m::MissionState as S;
        if self.mission.items.is_empty() {
            S::MISSION_STATE_NO_MISSION
        } else if self.mission.complete {
            S::MISSION_STATE_COMPLETE
        } else if self.mode == Px4Mode::Mission && self.mission.started {
            S::MISSION_STATE_ACTIVE
        } else if self.mission.started {
            S::MISSION_STATE_PAUSED
        } else {
            S::MISSION_STATE_NOT_STARTED
        }
    }

    fn base_mode(&self) -> m::MavModeFlag {
        use m::MavModeFlag as F;
        let mut f = F::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.armed() {
            f |= F::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        if self.mode.is_auto() {
            f |= F::MAV_MODE_FLAG_AUTO_ENABLED | F::MAV_MODE_FLAG_GUIDED_ENABLED | F::MAV_MODE_FLAG_STABILIZE_ENABLED;
        } else if self.mode == Px4Mode::Offboard {
            f |= F::MAV_MODE_FLAG_GUIDED_ENABLED | F::MAV_MODE_FLAG_STABILIZE_ENABLED;
        }
        f
    }

    /// Mean commanded thrust as a fraction of the maximum (VFR_HUD throttle).
    fn throttle(&self, s: &RigidBodyState) -> f64 {
        let kf = self.ctl.model.params().rotor.thrust_coefficient_n_per_rpm2;
        let thrust: f64 = s.rotor_rpm.iter().map(|w| kf * w * w).sum();
        (thrust / self.max_thrust_n()).clamp(0.0, 1.0)
    }
}

/// MAVLink FTP (mavlink.io "File Transfer Protocol") without files: every request is answered
/// at once — TerminateSession and ResetSessions with ACK, opening or listing with NAK
/// FileNotFound, anything else with NAK InvalidSession — so that clients that try FTP first
/// (MAVProxy's parameter download, MAVSDK's component metadata) fall back without waiting
/// for their timeout. Payload: seq (u16), session, opcode, size, req_opcode, burst_complete,
/// padding, offset (u32), data.
fn ftp_reply(f: &m::FILE_TRANSFER_PROTOCOL_DATA, peer: MavId) -> Option<Msg> {
    const ACK: u8 = 128;
    const NAK: u8 = 129;
    const FILE_NOT_FOUND: u8 = 10;
    const INVALID_SESSION: u8 = 4;
    let p = &f.payload;
    let opcode = p[3];
    if opcode == ACK || opcode == NAK || opcode == 0 {
        return None;
    }
    let seq = u16::from_le_bytes([p[0], p[1]]).wrapping_add(1);
    let mut out = [0u8; 251];
    out[..2].copy_from_slice(&seq.to_le_bytes());
    out[2] = p[2];
    out[5] = opcode;
    match opcode {
        1 | 2 => out[3] = ACK,
        // ListDirectory, OpenFileRO, CreateFile, OpenFileWO, CalcFileCRC32.
        3 | 4 | 6 | 11 | 14 => {
            (out[3], out[4], out[12]) = (NAK, 1, FILE_NOT_FOUND);
        }
        _ => {
            (out[3], out[4], out[12]) = (NAK, 1, INVALID_SESSION);
        }
    }
    Some(Msg::Std(m::MavMessage::FILE_TRANSFER_PROTOCOL(m::FILE_TRANSFER_PROTOCOL_DATA {
        target_network: 0,
        target_system: peer.system,
        target_component: peer.component,
        payload: out,
    })))
}
