//! The bridge's mission client: it downloads the autopilot's mission (MISSION_REQUEST_LIST /
//! MISSION_REQUEST_INT, an unanswered request repeated), has the autopilot arm and take off
//! when the vehicle is on the ground, turns each NAV_WAYPOINT / NAV_TAKEOFF / NAV_LAND into a
//! goal flown with avoidance, reports progress (MISSION_ITEM_REACHED, MISSION_SET_CURRENT
//! until the autopilot's MISSION_CURRENT shows it) and at the end hands the vehicle back
//! (land, return or hold) in a way that cannot lose against the offboard-loss failsafe.
//!
//! Pure: it reads what the bridge knows ([`Vehicle`], the estimate, the goal) and answers
//! with messages and [`Action`]s for the bridge to apply.
#![allow(deprecated)] // MISSION_SET_CURRENT: superseded, still taken by PX4 and ArduPilot

use super::inputs::Vehicle;
use super::profile::{Commander, FlightMode};
use crate::math::Vec3;
use crate::mission::{Geo, MissionItem, cmd as mcmd, frame as mframe};
use crate::vehicle::RigidBodyState;
use crate::wire::Msg;
use crate::wire::dialect::std_msgs as m;
use crate::wire::ids;
use crate::wire::messages::statustext;

/// The mission protocol's per-request timeout (mavlink.io: "timeout"; 0.5 s here, well above
/// a loopback round trip) and the retries before the download starts over.
const DOWNLOAD_TIMEOUT_S: f64 = 0.5;
const DOWNLOAD_RETRIES: u32 = 5;
/// Repeat period of the hand-back command (s, of the bridge's or the autopilot's clock),
/// well under PX4's COM_OF_LOSS_T default of 1 s.
const HANDBACK_REPEAT_S: f64 = 0.25;
/// Hand-back commands sent before a Land or Return that never shows falls back to Hold.
const HANDBACK_TRIES: u32 = 20;

/// How a finished mission hands the vehicle back to the autopilot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Handover {
    /// NAV_LAND: PX4 AUTO.LAND.
    Land,
    /// NAV_RETURN_TO_LAUNCH: PX4 AUTO.RTL.
    ReturnToLaunch,
    /// DO_SET_MODE Hold: PX4 AUTO.LOITER.
    Hold,
}

impl Handover {
    /// The mode the autopilot shows once it has taken the vehicle back.
    pub(super) fn mode(self) -> FlightMode {
        match self {
            Self::Land => FlightMode::Land,
            Self::ReturnToLaunch => FlightMode::ReturnToLaunch,
            Self::Hold => FlightMode::Hold,
        }
    }

    fn command_id(self) -> m::MavCmd {
        match self {
            Self::Land => m::MavCmd::MAV_CMD_NAV_LAND,
            Self::ReturnToLaunch => m::MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
            Self::Hold => m::MavCmd::MAV_CMD_DO_SET_MODE,
        }
    }

    /// The command that asks for it.
    pub(super) fn command(self, c: &Commander) -> Msg {
        match self {
            Self::Hold => c.set_mode(FlightMode::Hold).unwrap_or_else(|| c.command(self.command_id(), [f32::NAN; 7])),
            _ => c.command(self.command_id(), [f32::NAN; 7]),
        }
    }

    /// A short name for messages.
    pub(super) fn name(self) -> &'static str {
        match self {
            Self::Land => "land",
            Self::ReturnToLaunch => "return",
            Self::Hold => "hold",
        }
    }
}

/// A hand-back in progress.
#[derive(Debug, Clone, Copy)]
pub(super) struct Handback {
    pub(super) how: Handover,
    /// The bridge's clock (s) and the autopilot's (time_boot_ms of the newest state) when the
    /// command was last sent: it is repeated after [`HANDBACK_REPEAT_S`] of either, so a run
    /// faster than real time (lockstep) repeats in simulated time, not only in wall time.
    sent_s: f64,
    sent_ms: Option<u32>,
    tries: u32,
    /// The failsafe's mode was seen and said so (once).
    failsafe_noted: bool,
}

/// A mission download from the autopilot in progress.
#[derive(Debug, Clone)]
struct Download {
    count: Option<u16>,
    items: Vec<MissionItem>,
    /// When the last answer (count or item) arrived, or the download started.
    progress_s: f64,
    /// Requests repeated since that answer.
    retries: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Arming and the autopilot's own takeoff (AUTO.TAKEOFF), from the ground.
    TakeOff,
    /// Flying items with avoidance.
    Items,
    /// Handed back to the autopilot (land / RTL / hold): done.
    Done,
}

/// Flying a downloaded mission with avoidance.
#[derive(Debug, Clone)]
struct Run {
    items: Vec<MissionItem>,
    current: usize,
    phase: Phase,
    hold_until_s: Option<f64>,
}

/// What the bridge should do after a mission step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct Action {
    /// Fly to this goal (local ENU, heading).
    pub(super) goal: Option<(Vec3, f64)>,
    /// The mission is done: hand the vehicle back this way.
    pub(super) hand_back: Option<Handover>,
}

impl Action {
    fn hand_back(how: Handover) -> Self {
        Self { goal: None, hand_back: Some(how) }
    }
}

/// How a hand-back went, seen in the autopilot's mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum HandbackEnd {
    /// The autopilot shows the mode asked for.
    Done,
    /// Someone else chose another mode (not a failsafe): leave it.
    Elsewhere,
}

/// What the mission step needs to know.
pub(super) struct StepInput<'a> {
    pub(super) vehicle: &'a Vehicle,
    pub(super) here: &'a RigidBodyState,
    pub(super) goal: Option<(Vec3, f64)>,
    pub(super) reach_radius_m: f64,
    /// The autopilot's own waypoint radius (NAV_ACC_RAD, WPNAV_RADIUS) for waypoints without
    /// param2, when the settings go by profile; else `reach_radius_m`.
    pub(super) waypoint_radius_m: Option<f64>,
    pub(super) cmd: &'a Commander,
    pub(super) now_s: f64,
}

/// The mission client of one bridge.
#[derive(Debug, Clone, Default)]
pub(super) struct MissionClient {
    download: Option<Download>,
    run: Option<Run>,
    /// The hand-back in progress.
    pub(super) handback: Option<Handback>,
    last_step_request_s: f64,
    last_set_current_s: f64,
    /// The mission's LAND item, handed to the autopilot and reported reached on touchdown.
    land_pending: Option<usize>,
}

impl MissionClient {
    pub(super) fn new() -> Self {
        Self { last_step_request_s: f64::NEG_INFINITY, last_set_current_s: f64::NEG_INFINITY, ..Self::default() }
    }

    /// A download is under way.
    pub(super) fn downloading(&self) -> bool {
        self.download.is_some()
    }

    /// A mission is being flown (or handed back).
    pub(super) fn active(&self) -> bool {
        self.run.is_some()
    }

    /// A mission is being flown and has not been handed back.
    pub(super) fn flying(&self) -> bool {
        self.run.as_ref().is_some_and(|r| r.phase != Phase::Done)
    }

    /// Waiting for the autopilot's take-off: no goal to fly yet.
    pub(super) fn taking_off(&self) -> bool {
        self.run.as_ref().is_some_and(|r| r.phase == Phase::TakeOff)
    }

    /// Stops flying the mission (preemption); a download under way goes on.
    pub(super) fn drop_run(&mut self) {
        self.run = None;
    }

    /// EXTENDED_SYS_STATE or HEARTBEAT: a LAND item handed over is reached once the vehicle
    /// is on the ground (or disarmed).
    pub(super) fn on_landed(&mut self, v: &Vehicle, out: &mut Vec<Msg>) {
        let down = v.landed == Some(m::MavLandedState::MAV_LANDED_STATE_ON_GROUND) || !v.armed;
        if let (Some(seq), true) = (self.land_pending, down) {
            self.land_pending = None;
            out.push(Msg::Std(m::MavMessage::MISSION_ITEM_REACHED(m::MISSION_ITEM_REACHED_DATA { seq: seq as u16 })));
            out.extend(statustext(m::MavSeverity::MAV_SEVERITY_INFO, "fieldpilot: landed, mission done"));
        }
    }

    /// Forgets the mission, the download and any hand-back (a reboot).
    pub(super) fn abandon(&mut self) {
        self.run = None;
        self.download = None;
        self.handback = None;
        self.land_pending = None;
    }

    fn request_item(c: &Commander, seq: u16) -> Msg {
        Msg::Std(m::MavMessage::MISSION_REQUEST_INT(m::MISSION_REQUEST_INT_DATA {
            seq,
            target_system: c.target_system,
            target_component: 1,
            mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
        }))
    }

    fn request_list(c: &Commander) -> Msg {
        Msg::Std(m::MavMessage::MISSION_REQUEST_LIST(m::MISSION_REQUEST_LIST_DATA {
            target_system: c.target_system,
            target_component: 1,
            mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
        }))
    }

    fn set_current(c: &Commander, seq: usize) -> Msg {
        Msg::Std(m::MavMessage::MISSION_SET_CURRENT(m::MISSION_SET_CURRENT_DATA {
            seq: seq as u16,
            target_system: c.target_system,
            target_component: 1,
        }))
    }

    /// Starts a download (MISSION_START, or the autopilot entering its mission mode).
    ///
    /// Idempotent, as MAVLink asks of commands that a lossy link or a sender's retry (its ACK
    /// lost) can deliver twice: while a download is under way a repeat changes nothing, and a
    /// mission being flown is flown on while the list is fetched again — if the list is the
    /// same the flight goes on at its own current item (see `on_item`). A repeat used to drop
    /// the flight and resume at the autopilot's MISSION_CURRENT, which lags the bridge's
    /// (MISSION_SET_CURRENT has no answer): the vehicle turned back to the item just reached.
    pub(super) fn start_download(&mut self, c: &Commander, now_s: f64, out: &mut Vec<Msg>) {
        if self.download.is_some() {
            return;
        }
        self.restart_download(c, now_s, out);
    }

    /// A download from the start, whatever was under way.
    fn restart_download(&mut self, c: &Commander, now_s: f64, out: &mut Vec<Msg>) {
        self.download = Some(Download { count: None, items: Vec::new(), progress_s: now_s, retries: 0 });
        if !self.flying() {
            self.run = None;
            self.handback = None;
            self.land_pending = None;
        }
        out.extend(statustext(m::MavSeverity::MAV_SEVERITY_INFO, "fieldpilot: downloading the mission"));
        out.push(c.request_message(ids::HOME_POSITION));
        out.push(Self::request_list(c));
    }

    /// MISSION_COUNT from the autopilot.
    pub(super) fn on_count(&mut self, count: u16, c: &Commander, now_s: f64, out: &mut Vec<Msg>) {
        let Some(d) = self.download.as_mut() else { return };
        d.count = Some(count);
        d.items.clear();
        (d.progress_s, d.retries) = (now_s, 0);
        if count == 0 {
            self.download = None;
            out.extend(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, "fieldpilot: the autopilot has no mission"));
        } else {
            out.push(Self::request_item(c, 0));
        }
    }

    /// MISSION_ITEM_INT from the autopilot: the next item, or the last one (the mission
    /// starts, with the take-off phase first).
    pub(super) fn on_item(&mut self, it: &m::MISSION_ITEM_INT_DATA, c: &Commander, now_s: f64, out: &mut Vec<Msg>) {
        let Some(d) = self.download.as_mut() else { return };
        let Some(count) = d.count else { return };
        if usize::from(it.seq) != d.items.len() {
            return;
        }
        (d.progress_s, d.retries) = (now_s, 0);
        d.items.push(MissionItem::from(it));
        if d.items.len() < usize::from(count) {
            out.push(Self::request_item(c, d.items.len() as u16));
            return;
        }
        let items = std::mem::take(&mut d.items);
        self.download = None;
        out.push(Msg::Std(m::MavMessage::MISSION_ACK(m::MISSION_ACK_DATA {
            target_system: c.target_system,
            target_component: 1,
            mavtype: m::MavMissionResult::MAV_MISSION_ACCEPTED,
            mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        })));
        if let Some(r) = self.run.as_ref().filter(|r| r.phase != Phase::Done && same_items(&r.items, &items)) {
            // The mission being flown, fetched again (a repeated MISSION_START): flown on.
            out.extend(statustext(
                m::MavSeverity::MAV_SEVERITY_INFO,
                &format!("fieldpilot: mission unchanged, flying on at item {}", r.current),
            ));
            return;
        }
        out.extend(statustext(
            m::MavSeverity::MAV_SEVERITY_INFO,
            &format!("fieldpilot: flying {} mission items with avoidance", items.len()),
        ));
        // TakeOff first: it passes straight to the items (resuming at the autopilot's current
        // one) once the vehicle is known to be airborne, or takes off from the ground.
        self.run = Some(Run { items, current: 0, phase: Phase::TakeOff, hold_until_s: None });
        self.last_step_request_s = f64::NEG_INFINITY;
    }

    /// A download that stalled (a lost request or answer): asks again for what is missing,
    /// and after DOWNLOAD_RETRIES unanswered requests starts it over.
    pub(super) fn tick_download(&mut self, c: &Commander, now_s: f64, out: &mut Vec<Msg>) {
        let Some(d) = self.download.as_mut() else { return };
        if now_s - d.progress_s <= DOWNLOAD_TIMEOUT_S * f64::from(d.retries + 1) {
            return;
        }
        d.retries += 1;
        if d.retries > DOWNLOAD_RETRIES {
            out.extend(statustext(
                m::MavSeverity::MAV_SEVERITY_WARNING,
                "fieldpilot: mission download timed out, starting over",
            ));
            self.restart_download(c, now_s, out);
        } else {
            out.push(match d.count.map(|_| d.items.len() as u16) {
                Some(seq) => Self::request_item(c, seq),
                None => Self::request_list(c),
            });
        }
    }

    /// The take-off altitude above home (m) where the autopilot needs one (ArduCopter's
    /// NAV_TAKEOFF param7): the mission's first NAV_TAKEOFF, else its first positional item,
    /// else PX4's MIS_TAKEOFF_ALT default (2.5 m); at least 1 m.
    fn takeoff_alt(items: &[MissionItem], home: Option<(Geo, Vec3)>, first: usize) -> f32 {
        let above_home = |it: &MissionItem| match it.frame {
            mframe::GLOBAL | mframe::GLOBAL_INT => home.map(|(g, _)| it.z - g.alt_m as f32),
            f if mframe::is_global(f) => Some(it.z),
            _ => None,
        };
        let items = items.get(first..).unwrap_or_default();
        let takeoff = items.iter().find(|it| it.command == mcmd::NAV_TAKEOFF);
        let positional = items.iter().find(|it| it.command == mcmd::NAV_WAYPOINT);
        takeoff.or(positional).and_then(above_home).filter(|z| z.is_finite()).unwrap_or(2.5).max(1.0)
    }

    /// Local ENU position of a mission item, from the autopilot's home.
    fn item_local(home: Option<(Geo, Vec3)>, it: &MissionItem, here: &Vec3) -> Option<Vec3> {
        let (geo, home) = home?;
        let mut p = if it.command == mcmd::NAV_LAND && it.x == 0 && it.y == 0 {
            *here
        } else {
            let g = Geo { lat_deg: f64::from(it.x) * 1e-7, lon_deg: f64::from(it.y) * 1e-7, alt_m: geo.alt_m };
            home + geo.local_of(&g)
        };
        p.z = if matches!(it.frame, mframe::GLOBAL | mframe::GLOBAL_INT) {
            home.z + f64::from(it.z) - geo.alt_m
        } else {
            home.z + f64::from(it.z)
        };
        Some(p)
    }

    /// MISSION_ITEM_REACHED for the ground station, and MISSION_SET_CURRENT so the
    /// autopilot's mission progress (and QGC's) follows.
    fn item_reached(&mut self, c: &Commander, seq: usize, out: &mut Vec<Msg>) {
        out.push(Msg::Std(m::MavMessage::MISSION_ITEM_REACHED(m::MISSION_ITEM_REACHED_DATA { seq: seq as u16 })));
        out.push(Self::set_current(c, seq + 1));
        if let Some(r) = self.run.as_mut() {
            r.current = seq + 1;
            r.hold_until_s = None;
        }
    }

    /// Advances the mission: the goal of the current item, item completion, the end.
    pub(super) fn step(&mut self, i: &StepInput, out: &mut Vec<Msg>) -> Action {
        let Some(run) = self.run.clone() else { return Action::default() };
        let (v, c, now_s) = (i.vehicle, i.cmd, i.now_s);
        let here = i.here.position_m;
        match run.phase {
            Phase::Done => {
                // Handed back at the last item (a landing): the autopilot's progress must show
                // it too, or a lost MISSION_SET_CURRENT leaves the ground station one item
                // behind for good (PX4 resets the mission when it disarms).
                if v.armed {
                    self.sync_current(&run, v, c, now_s, out);
                }
                Action::default()
            }
            Phase::TakeOff => {
                let in_air = v.in_air();
                // PX4 shows AUTO.TAKEOFF; ArduCopter takes off in GUIDED and says so only in
                // EXTENDED_SYS_STATE (`GCS_MAVLink_Copter.cpp`, landed_state()).
                let taking_off =
                    v.mode.kind == FlightMode::Takeoff || v.landed == Some(m::MavLandedState::MAV_LANDED_STATE_TAKEOFF);
                if in_air && v.armed && !taking_off && v.current_item.is_some() {
                    // Airborne (a restarted bridge, or the autopilot's takeoff is done): fly the
                    // items from the autopilot's current one — never ArduPilot's item 0, which
                    // is home (flying it descended to the ground at home, issue #14).
                    let first = c.profile.first_item();
                    let resume =
                        v.current_item.map_or(0, usize::from).min(run.items.len().saturating_sub(1)).max(first);
                    if resume > first {
                        out.extend(statustext(
                            m::MavSeverity::MAV_SEVERITY_INFO,
                            &format!("fieldpilot: resuming the mission at item {resume}"),
                        ));
                    }
                    if let Some(r) = self.run.as_mut() {
                        r.phase = Phase::Items;
                        r.current = resume;
                    }
                } else if v.landed.is_some() && now_s - self.last_step_request_s > 0.3 {
                    self.last_step_request_s = now_s;
                    if taking_off || in_air {
                        if !v.armed {
                            out.push(c.arm());
                        }
                    } else {
                        out.extend(c.takeoff(v.armed, Self::takeoff_alt(&run.items, v.home, c.profile.first_item())));
                    }
                }
                Action::default()
            }
            Phase::Items => {
                self.sync_current(&run, v, c, now_s, out);
                let Some(it) = run.items.get(run.current).copied() else {
                    return Action::hand_back(Handover::Hold);
                };
                match it.command {
                    mcmd::NAV_WAYPOINT | mcmd::NAV_TAKEOFF | mcmd::NAV_LAND => self.fly_item(&run, &it, i, here, out),
                    mcmd::NAV_RETURN_TO_LAUNCH => {
                        self.item_reached(c, run.current, out);
                        Action::hand_back(Handover::ReturnToLaunch)
                    }
                    _ => {
                        self.item_reached(c, run.current, out);
                        Action::default()
                    }
                }
            }
        }
    }

    /// The autopilot's MISSION_CURRENT lags ours: MISSION_SET_CURRENT has no answer, so it is
    /// repeated every 0.5 s until the autopilot shows it (a lost one would leave the ground
    /// station's progress behind).
    fn sync_current(&mut self, run: &Run, v: &Vehicle, c: &Commander, now_s: f64, out: &mut Vec<Msg>) {
        if run.current < run.items.len()
            && v.current_item.is_some_and(|k| usize::from(k) != run.current)
            && now_s - self.last_set_current_s > 0.5
        {
            self.last_set_current_s = now_s;
            out.push(Self::set_current(c, run.current));
        }
    }

    /// A positional item: its goal, and whether it is reached (after its hold time).
    fn fly_item(&mut self, run: &Run, it: &MissionItem, i: &StepInput, here: Vec3, out: &mut Vec<Msg>) -> Action {
        let (v, c, now_s) = (i.vehicle, i.cmd, i.now_s);
        let Some(mut goal) = Self::item_local(v.home, it, &here) else {
            if now_s - self.last_step_request_s > 1.0 {
                self.last_step_request_s = now_s;
                out.push(c.request_message(ids::HOME_POSITION));
            }
            return Action::default();
        };
        if it.command == mcmd::NAV_TAKEOFF {
            goal.x = here.x;
            goal.y = here.y;
        }
        if it.command == mcmd::NAV_LAND {
            goal.z = here.z;
        }
        let yaw = i.goal.map_or(i.here.attitude.euler_angles().2, |g| g.1);
        let new_goal = i.goal.is_none_or(|(g, _)| (g - goal).norm() > 1e-6);
        let radius = match (it.command == mcmd::NAV_WAYPOINT, i.waypoint_radius_m) {
            (true, _) if it.params[1] > 0.0 => f64::from(it.params[1]),
            (true, Some(r)) => r,
            _ => i.reach_radius_m.max(0.1),
        };
        let close = if it.command == mcmd::NAV_LAND {
            (here - goal).xy().norm() <= radius
        } else {
            (here - goal).norm() <= radius
        };
        let mut action = Action { goal: new_goal.then_some((goal, yaw)), hand_back: None };
        if close && v.mode.kind == FlightMode::Offboard {
            let hold = if it.command == mcmd::NAV_WAYPOINT && it.params[0].is_finite() {
                f64::from(it.params[0]).max(0.0)
            } else {
                0.0
            };
            let until = run.hold_until_s.unwrap_or(now_s + hold);
            if let Some(r) = self.run.as_mut() {
                r.hold_until_s = Some(until);
            }
            if now_s >= until {
                if it.command == mcmd::NAV_LAND {
                    // Reached on touchdown, as PX4's own mission reports it (`mission.cpp`:
                    // a land item is done when the land detector says landed), not when the
                    // descent is handed over.
                    self.land_pending = Some(run.current);
                    action.hand_back = Some(Handover::Land);
                } else {
                    self.item_reached(c, run.current, out);
                }
            }
        }
        action
    }

    // ---------------------------------------------------------------- hand-back

    /// Hands the vehicle back `how`, now: the mission is done, the command goes out.
    pub(super) fn hand_back(
        &mut self,
        how: Handover,
        c: &Commander,
        autopilot_ms: Option<u32>,
        now_s: f64,
        out: &mut Vec<Msg>,
    ) {
        if let Some(r) = self.run.as_mut() {
            r.phase = Phase::Done;
        }
        self.handback =
            Some(Handback { how, sent_s: f64::NEG_INFINITY, sent_ms: None, tries: 0, failsafe_noted: false });
        self.handback_send(c, autopilot_ms, now_s, out);
    }

    /// Sends the hand-back command now.
    fn handback_send(&mut self, c: &Commander, autopilot_ms: Option<u32>, now_s: f64, out: &mut Vec<Msg>) {
        let Some(mut h) = self.handback else { return };
        h.sent_s = now_s;
        h.sent_ms = autopilot_ms;
        h.tries += 1;
        self.handback = Some(h);
        out.push(h.how.command(c));
    }

    /// Repeats the hand-back command when it is due: [`HANDBACK_REPEAT_S`] after the last one
    /// by the bridge's clock or by the autopilot's, while the autopilot shows the offboard
    /// mode or the mode of a failsafe. After [`HANDBACK_TRIES`] a Land or Return that never
    /// shows falls back to Hold.
    pub(super) fn handback_due(
        &mut self,
        v: &Vehicle,
        c: &Commander,
        autopilot_ms: Option<u32>,
        now_s: f64,
        out: &mut Vec<Msg>,
    ) {
        let Some(h) = self.handback else { return };
        if !(v.mode.kind == FlightMode::Offboard || v.failsafe) {
            return;
        }
        let by_wall = now_s - h.sent_s >= HANDBACK_REPEAT_S;
        let by_autopilot = match (h.sent_ms, autopilot_ms) {
            (Some(t0), Some(t)) => f64::from(t.saturating_sub(t0)) / 1000.0 >= HANDBACK_REPEAT_S,
            _ => false,
        };
        if !(by_wall || by_autopilot) {
            return;
        }
        if h.tries >= HANDBACK_TRIES && h.how != Handover::Hold {
            out.extend(statustext(
                m::MavSeverity::MAV_SEVERITY_WARNING,
                &format!("fieldpilot: {} not taken after {} tries, holding", h.how.name(), h.tries),
            ));
            self.handback = Some(Handback { how: Handover::Hold, tries: 0, ..h });
        }
        self.handback_send(c, autopilot_ms, now_s, out);
    }

    /// The autopilot's mode during a hand-back: the mode asked for ends it; a failsafe's mode
    /// (PX4: HEARTBEAT system_status CRITICAL) does not — the command is sent again so the
    /// vehicle lands (or returns) as the mission asked instead of hovering in the failsafe's
    /// Hold; any other mode is a pilot's or a ground station's choice, left alone.
    pub(super) fn handback_progress(
        &mut self,
        v: &Vehicle,
        mode_name: &str,
        c: &Commander,
        autopilot_ms: Option<u32>,
        now_s: f64,
        out: &mut Vec<Msg>,
    ) -> Option<HandbackEnd> {
        let mut h = self.handback?;
        if v.mode.kind == h.how.mode() && !v.failsafe {
            self.handback = None;
            out.extend(statustext(
                m::MavSeverity::MAV_SEVERITY_INFO,
                &format!("fieldpilot: handed back ({}), idle", h.how.name()),
            ));
            Some(HandbackEnd::Done)
        } else if v.mode.kind == FlightMode::Offboard {
            // Still ours: keep holding the goal and repeating the command.
            None
        } else if v.failsafe {
            if h.failsafe_noted {
                self.handback_due(v, c, autopilot_ms, now_s, out);
            } else {
                h.failsafe_noted = true;
                self.handback = Some(h);
                out.extend(statustext(
                    m::MavSeverity::MAV_SEVERITY_WARNING,
                    &format!(
                        "fieldpilot: failsafe mode {mode_name} during the hand-back, asking {} again",
                        h.how.name()
                    ),
                ));
                self.handback_send(c, autopilot_ms, now_s, out);
            }
            None
        } else {
            self.handback = None;
            out.extend(statustext(
                m::MavSeverity::MAV_SEVERITY_INFO,
                &format!("fieldpilot: hand-back ended in mode {mode_name} chosen elsewhere, idle"),
            ));
            Some(HandbackEnd::Elsewhere)
        }
    }

    /// COMMAND_ACK `result` for `command`: a refusal that will not change (DENIED,
    /// UNSUPPORTED, FAILED) of the Land or Return of a hand-back falls back to Hold at once;
    /// TEMPORARILY_REJECTED is retried when due. Returns false when `command` is not the
    /// hand-back's.
    pub(super) fn handback_ack(&mut self, command: m::MavCmd, result: m::MavResult, out: &mut Vec<Msg>) -> bool {
        use m::MavResult as R;
        let Some(h) = self.handback.filter(|h| h.how.command_id() == command) else { return false };
        if matches!(result, R::MAV_RESULT_DENIED | R::MAV_RESULT_UNSUPPORTED | R::MAV_RESULT_FAILED)
            && h.how != Handover::Hold
        {
            out.extend(statustext(
                m::MavSeverity::MAV_SEVERITY_WARNING,
                &format!("fieldpilot: the autopilot refused {} ({result:?}), holding", h.how.name()),
            ));
            self.handback =
                Some(Handback { how: Handover::Hold, sent_s: f64::NEG_INFINITY, sent_ms: None, tries: 0, ..h });
        }
        true
    }
}

/// The same mission: every field equal, floats bit for bit (PX4 missions carry NaN params,
/// which `==` never finds equal).
fn same_items(a: &[MissionItem], b: &[MissionItem]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            x.command == y.command
                && x.frame == y.frame
                && x.x == y.x
                && x.y == y.y
                && x.z.to_bits() == y.z.to_bits()
                && x.autocontinue == y.autocontinue
                && x.params.iter().zip(&y.params).all(|(p, q)| p.to_bits() == q.to_bits())
        })
}
