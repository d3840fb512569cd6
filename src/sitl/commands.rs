//! MAV_CMD_* commands (COMMAND_LONG and COMMAND_INT) and mode requests, with PX4's entry
//! conditions and COMMAND_ACK results (`src/modules/commander/Commander.cpp`), and the data
//! link loss failsafe (COM_DL_LOSS_T, NAV_DLL_ACT).
//!
//! MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES (superseded by REQUEST_MESSAGE) is still sent by
//! MAVSDK as a fallback, so it is answered on purpose.
#![allow(deprecated)]

use crate::wire::MavId;

use super::autopilot::{Autopilot, Ctx};
use super::messages::{Command, Event, command_ack, say};
use super::nav::Nav;
use super::stats::SitlStats;
use super::telemetry;
use crate::math::Vec3;
use crate::mission::Geo;
use crate::sim::Sim;
use crate::wire::Px4Mode;
use crate::wire::dialect::std_msgs as m;
use m::MavResult as R;

/// A command family's handler: what runs the command and the result its COMMAND_ACK carries.
type Handler = fn(&mut Autopilot, &Command, &Ctx, &Sim, &mut Vec<Event>) -> R;

impl Autopilot {
    /// Runs a command and answers it with COMMAND_ACK on the link it came on (refusals
    /// counted).
    pub(super) fn command_and_ack(
        &mut self,
        c: &Command,
        ctx: &Ctx,
        sim: &Sim,
        ev: &mut Vec<Event>,
        st: &mut SitlStats,
    ) {
        let r = self.command(c, ctx, sim, ev);
        if r != m::MavResult::MAV_RESULT_ACCEPTED {
            st.refused_commands += 1;
        }
        ev.push(Event::Send { link: ctx.link, msg: command_ack(c.id, r, MavId::new(ctx.peer_sys, ctx.peer_comp)) });
    }

    /// Tries to switch mode; PX4's entry conditions.
    /// PX4's data link loss failsafe: a ground station that has sent heartbeats and then none
    /// for COM_DL_LOSS_T (simulated time) triggers NAV_DLL_ACT — 0 nothing (PX4's default:
    /// the flight, offboard or mission, goes on), 1 Hold, 2 Return, 3 Land — once, until a
    /// GCS heartbeat comes back. Called while armed and flying.
    pub(super) fn data_link_check(&mut self, t: f64, ev: &mut Vec<Event>) {
        let (loss_s, act) = (f64::from(self.params.get("COM_DL_LOSS_T")), self.params.get("NAV_DLL_ACT") as u8);
        let Some(a) = self.failsafes.data_link(t, loss_s, act) else { return };
        tracing::warn!(target: "fieldpilot::sim", time_s = t, action = a.what, "failsafe: data link lost");
        say(ev, m::MavSeverity::MAV_SEVERITY_WARNING, &format!("Failsafe: data link lost, {}", a.what));
        if let Some(mode) = a.mode {
            self.set_mode(mode, " (data link lost)", ev);
        }
        self.failsafes.fired(&a);
    }

    pub(super) fn request_mode(
        &mut self,
        mode: Px4Mode,
        t: f64,
        origin: Geo,
        sim: &Sim,
        ev: &mut Vec<Event>,
    ) -> m::MavResult {
        use m::MavResult as R;
        let landed = sim.vehicles()[self.index].status() == crate::sim::VehicleStatus::Landed;
        match mode {
            Px4Mode::Manual | Px4Mode::Altctl | Px4Mode::Posctl | Px4Mode::Stabilized => {
                say(ev, m::MavSeverity::MAV_SEVERITY_WARNING, "Mode needs manual control input (no RC)");
                R::MAV_RESULT_TEMPORARILY_REJECTED
            }
            Px4Mode::Offboard => {
                if !self.offboard_fresh(t) {
                    say(ev, m::MavSeverity::MAV_SEVERITY_WARNING, "Offboard: no fresh setpoint");
                    return R::MAV_RESULT_TEMPORARILY_REJECTED;
                }
                self.set_mode(Px4Mode::Offboard, "", ev);
                R::MAV_RESULT_ACCEPTED
            }
            Px4Mode::Mission => {
                if self.mission.items.is_empty() {
                    say(ev, m::MavSeverity::MAV_SEVERITY_WARNING, "Mission: no mission");
                    return R::MAV_RESULT_TEMPORARILY_REJECTED;
                }
                if let Some(why) = self.feasibility(landed, &origin).error {
                    say(ev, m::MavSeverity::MAV_SEVERITY_CRITICAL, &why);
                    return R::MAV_RESULT_TEMPORARILY_REJECTED;
                }
                if self.mission.complete {
                    self.mission.restart_at(0);
                }
                self.set_mode(Px4Mode::Mission, "", ev);
                R::MAV_RESULT_ACCEPTED
            }
            Px4Mode::Takeoff => {
                if !self.armed() {
                    return R::MAV_RESULT_TEMPORARILY_REJECTED;
                }
                self.set_mode(Px4Mode::Takeoff, "", ev);
                R::MAV_RESULT_ACCEPTED
            }
            Px4Mode::Land | Px4Mode::Rtl | Px4Mode::Loiter => {
                if landed && mode != Px4Mode::Loiter && !self.armed() {
                    return R::MAV_RESULT_ACCEPTED;
                }
                self.set_mode(mode, "", ev);
                R::MAV_RESULT_ACCEPTED
            }
        }
    }

    /// Hold at `target` (kept in the room; refused with PX4's message when the geofence does
    /// not allow it), at `speed` (param1, m/s; ≤ 0 or NaN: the default) and heading `yaw_ned`
    /// (param4, rad; NaN: towards the target, per MPC_YAW_MODE).
    fn reposition(
        &mut self,
        target: Vec3,
        speed: f32,
        yaw_ned: f32,
        s: &crate::vehicle::RigidBodyState,
        ev: &mut Vec<Event>,
    ) {
        let entering = self.mode != Px4Mode::Loiter;
        self.set_mode(Px4Mode::Loiter, "", ev);
        if !self.fence_allows(&target) {
            say(ev, m::MavSeverity::MAV_SEVERITY_CRITICAL, "Reposition is outside geofence");
            return;
        }
        if speed.is_finite() && speed > 0.0 {
            self.auto.cruise_mps = Some(f64::from(speed));
        } else if entering {
            self.auto.cruise_mps = None;
        }
        let z = self.limit_altitude(target.z, ev);
        let target = self.in_room(Vec3::new(target.x, target.y, z));
        let yaw = if yaw_ned.is_finite() {
            Some(super::nav::wrap_pi(std::f64::consts::FRAC_PI_2 - f64::from(yaw_ned)))
        } else {
            self.heading_to(&target, s)
        };
        let mut n = self.nav.unwrap_or_else(|| Nav::here(s));
        n.target = target;
        n.yaw_target = yaw;
        self.nav = Some(n);
    }

    fn command(&mut self, c: &Command, ctx: &Ctx, sim: &Sim, ev: &mut Vec<Event>) -> m::MavResult {
        use m::MavCmd as C;
        let run: Handler = match c.id {
            C::MAV_CMD_COMPONENT_ARM_DISARM => Self::arm_disarm,
            C::MAV_CMD_NAV_TAKEOFF => Self::takeoff,
            C::MAV_CMD_NAV_LAND => Self::land,
            C::MAV_CMD_NAV_RETURN_TO_LAUNCH => Self::return_to_launch,
            C::MAV_CMD_DO_SET_MODE => Self::do_set_mode,
            C::MAV_CMD_MISSION_START => Self::mission_start,
            C::MAV_CMD_DO_LAND_START => Self::land_start,
            C::MAV_CMD_DO_SET_MISSION_CURRENT => Self::set_mission_current,
            C::MAV_CMD_DO_REPOSITION => Self::do_reposition,
            C::MAV_CMD_DO_CHANGE_ALTITUDE => Self::change_altitude,
            C::MAV_CMD_REQUEST_MESSAGE => Self::request_message,
            C::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => Self::request_capabilities,
            C::MAV_CMD_SET_MESSAGE_INTERVAL => Self::set_message_interval,
            C::MAV_CMD_INJECT_FAILURE => Self::inject_failure,
            C::MAV_CMD_DO_MOTOR_TEST | C::MAV_CMD_ACTUATOR_TEST => Self::motor_test,
            _ => return R::MAV_RESULT_UNSUPPORTED,
        };
        run(self, c, ctx, sim, ev)
    }

    /// Whether the vehicle rests on the ground.
    fn landed(&self, sim: &Sim) -> bool {
        sim.vehicles()[self.index].status() == crate::sim::VehicleStatus::Landed
    }

    /// MAV_CMD_COMPONENT_ARM_DISARM: arm (param1 1) or disarm (0; param2 21196 forces it in the air).
    fn arm_disarm(&mut self, c: &Command, ctx: &Ctx, sim: &Sim, ev: &mut Vec<Event>) -> R {
        let p = &c.p;
        let t = ctx.time_s;
        let landed = self.landed(sim);
        let force = p[1] == 21196.0;
        if p[0] == 1.0 {
            if !self.armable() {
                say(ev, m::MavSeverity::MAV_SEVERITY_CRITICAL, "Arming denied: vehicle crashed");
                return R::MAV_RESULT_TEMPORARILY_REJECTED;
            }
            self.arm(t, ev);
            R::MAV_RESULT_ACCEPTED
        } else if p[0] == 0.0 {
            if !landed && self.armed() && !force {
                say(ev, m::MavSeverity::MAV_SEVERITY_WARNING, "Disarming denied: not landed");
                return R::MAV_RESULT_TEMPORARILY_REJECTED;
            }
            self.disarm("", ev);
            R::MAV_RESULT_ACCEPTED
        } else {
            R::MAV_RESULT_DENIED
        }
    }

    /// MAV_CMD_NAV_TAKEOFF.
    fn takeoff(&mut self, c: &Command, ctx: &Ctx, _sim: &Sim, ev: &mut Vec<Event>) -> R {
        let p = &c.p;
        if !self.arming.live() {
            return R::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        // PX4 `navigator/takeoff.cpp`: param7 AMSL if given, else MIS_TAKEOFF_ALT up;
        // never down ("Already higher than takeoff altitude"); lat/lon from param5/6.
        let here = self.est.state.position_m;
        let mut target = here;
        if c.lat_lon.iter().all(|v| v.is_finite()) {
            let g = Geo { lat_deg: c.lat_lon[0], lon_deg: c.lat_lon[1], alt_m: ctx.origin.alt_m };
            let l = ctx.origin.local_of(&g);
            (target.x, target.y) = (l.x, l.y);
        }
        if p[6].is_finite() {
            target.z = f64::from(p[6]) - ctx.origin.alt_m;
        } else {
            let alt = f64::from(self.params.get("MIS_TAKEOFF_ALT"));
            say(ev, m::MavSeverity::MAV_SEVERITY_INFO, &format!("Using default takeoff altitude: {alt:.1} m"));
            target.z = here.z + alt;
        }
        if target.z < here.z {
            target.z = here.z;
            say(ev, m::MavSeverity::MAV_SEVERITY_CRITICAL, "Already higher than takeoff altitude");
        }
        self.set_mode(Px4Mode::Takeoff, "", ev);
        self.nav = None;
        self.auto.takeoff_target = Some(target);
        R::MAV_RESULT_ACCEPTED
    }

    /// MAV_CMD_NAV_LAND: the Land mode.
    fn land(&mut self, _c: &Command, ctx: &Ctx, sim: &Sim, ev: &mut Vec<Event>) -> R {
        let t = ctx.time_s;
        self.request_mode(Px4Mode::Land, t, ctx.origin, sim, ev)
    }

    /// MAV_CMD_NAV_RETURN_TO_LAUNCH: the RTL mode.
    fn return_to_launch(&mut self, _c: &Command, ctx: &Ctx, sim: &Sim, ev: &mut Vec<Event>) -> R {
        let t = ctx.time_s;
        self.request_mode(Px4Mode::Rtl, t, ctx.origin, sim, ev)
    }

    /// MAV_CMD_DO_SET_MODE.
    fn do_set_mode(&mut self, c: &Command, ctx: &Ctx, sim: &Sim, ev: &mut Vec<Event>) -> R {
        let p = &c.p;
        let t = ctx.time_s;
        // param1 = base mode (CUSTOM_MODE_ENABLED), param2/param3 = main/sub as small floats.
        if (p[0] as u32) & 1 == 0 {
            return R::MAV_RESULT_DENIED;
        }
        match Px4Mode::from_px4(p[1] as u8, p[2] as u8) {
            Some(mode) => self.request_mode(mode, t, ctx.origin, sim, ev),
            None => R::MAV_RESULT_DENIED,
        }
    }

    /// MAV_CMD_MISSION_START.
    fn mission_start(&mut self, c: &Command, ctx: &Ctx, sim: &Sim, ev: &mut Vec<Event>) -> R {
        let p = &c.p;
        let t = ctx.time_s;
        let landed = self.landed(sim);
        if self.mission.items.is_empty() || self.arming.crashed() {
            return R::MAV_RESULT_DENIED;
        }
        let first = if p[0].is_finite() && p[0] >= 0.0 { p[0] as u16 } else { self.mission.current };
        if usize::from(first) >= self.mission.items.len() {
            return R::MAV_RESULT_DENIED;
        }
        if let Some(why) = self.feasibility(landed, &ctx.origin).error {
            say(ev, m::MavSeverity::MAV_SEVERITY_CRITICAL, &why);
            return R::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        self.mission.restart_at(first);
        self.mission_moved(true);
        self.arm(t, ev);
        self.set_mode(Px4Mode::Mission, "", ev);
        R::MAV_RESULT_ACCEPTED
    }

    /// MAV_CMD_DO_LAND_START.
    fn land_start(&mut self, _c: &Command, _ctx: &Ctx, sim: &Sim, ev: &mut Vec<Event>) -> R {
        let landed = self.landed(sim);
        // PX4 `navigator_main.cpp`: fly the mission's landing — from its first
        // DO_LAND_START, else its first NAV_LAND — or CANCELLED when it has none
        // (what MAVProxy's `land` sends).
        let items = &self.mission.items;
        let start = items
            .iter()
            .position(|i| i.command == crate::mission::cmd::DO_LAND_START)
            .or_else(|| items.iter().position(|i| i.command == crate::mission::cmd::NAV_LAND));
        let Some(k) = start.filter(|_| self.armed() && !landed) else {
            return R::MAV_RESULT_CANCELLED;
        };
        self.mission.restart_at(k as u16);
        self.mission_moved(false);
        self.set_mode(Px4Mode::Mission, " (landing)", ev);
        R::MAV_RESULT_ACCEPTED
    }

    /// MAV_CMD_DO_SET_MISSION_CURRENT.
    fn set_mission_current(&mut self, c: &Command, _ctx: &Ctx, _sim: &Sim, _ev: &mut Vec<Event>) -> R {
        let p = &c.p;
        // param1 the item (−1: the current one), param2 = 1 resets the mission (jump
        // counters, a completed mission back to active); out of range: FAILED.
        let seq = if p[0] == -1.0 { f32::from(self.mission.current) } else { p[0] };
        if !(seq.is_finite() && seq >= 0.0 && (seq as usize) < self.mission.items.len()) {
            return R::MAV_RESULT_FAILED;
        }
        if p[1] != 0.0 && p[1] != 1.0 {
            return R::MAV_RESULT_DENIED;
        }
        let mut out = Vec::new();
        let _ = self.mission.set_current(seq as u16, &mut out);
        self.mission_moved(p[1] == 1.0);
        R::MAV_RESULT_ACCEPTED
    }

    /// MAV_CMD_DO_REPOSITION.
    fn do_reposition(&mut self, c: &Command, ctx: &Ctx, sim: &Sim, ev: &mut Vec<Event>) -> R {
        let p = &c.p;
        let landed = self.landed(sim);
        // PX4 `commander/Commander.cpp`: bit 0 of param2 (change mode) is required;
        // `navigator_main.cpp` then reads param1 ground speed, param4 yaw (rad),
        // param5/6 lat/lon, param7 altitude AMSL (COMMAND_INT's z whatever its frame).
        if (p[1] as u32) & 1 == 0 || (p[1] as u32) & !1 != 0 {
            return R::MAV_RESULT_UNSUPPORTED;
        }
        if !self.armed() || landed {
            return R::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        let s = &self.est.state.clone();
        let cur = s.position_m;
        let holding = self.nav.map_or(cur, |n| n.target);
        let mut target = if c.lat_lon.iter().all(|v| v.is_finite()) {
            let g = Geo { lat_deg: c.lat_lon[0], lon_deg: c.lat_lon[1], alt_m: ctx.origin.alt_m };
            let l = ctx.origin.local_of(&g);
            Vec3::new(l.x, l.y, cur.z)
        } else if p[6].is_finite() || p[3].is_finite() {
            Vec3::new(holding.x, holding.y, cur.z)
        } else {
            cur
        };
        if p[6].is_finite() {
            target.z = f64::from(p[6]) - ctx.origin.alt_m;
        }
        self.reposition(target, p[0], p[3], s, ev);
        R::MAV_RESULT_ACCEPTED
    }

    /// MAV_CMD_DO_CHANGE_ALTITUDE.
    fn change_altitude(&mut self, c: &Command, ctx: &Ctx, sim: &Sim, ev: &mut Vec<Event>) -> R {
        let p = &c.p;
        let landed = self.landed(sim);
        // PX4: as a reposition with only the altitude (param1, AMSL).
        if !self.armed() || landed {
            return R::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        let s = &self.est.state.clone();
        let holding = self.nav.map_or(s.position_m, |n| n.target);
        let z = if p[0].is_finite() { f64::from(p[0]) - ctx.origin.alt_m } else { s.position_m.z };
        self.reposition(Vec3::new(holding.x, holding.y, z), f32::NAN, f32::NAN, s, ev);
        R::MAV_RESULT_ACCEPTED
    }

    /// MAV_CMD_REQUEST_MESSAGE: the message, sent on the asking link before the ACK.
    fn request_message(&mut self, c: &Command, ctx: &Ctx, sim: &Sim, ev: &mut Vec<Event>) -> R {
        let p = &c.p;
        let t = ctx.time_s;
        let id = p[0] as u32;
        if self.failsafes.proximity_failed && telemetry::is_proximity(id) {
            return R::MAV_RESULT_DENIED;
        }
        match self.build(id, sim, ctx.origin, ctx.unix_boot_us, t) {
            Some(msgs) => {
                for msg in msgs {
                    ev.push(Event::Send { link: ctx.link, msg });
                }
                R::MAV_RESULT_ACCEPTED
            }
            None => R::MAV_RESULT_DENIED,
        }
    }

    /// MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: AUTOPILOT_VERSION.
    fn request_capabilities(&mut self, _c: &Command, ctx: &Ctx, sim: &Sim, ev: &mut Vec<Event>) -> R {
        let t = ctx.time_s;
        if let Some(msgs) = self.build(crate::wire::ids::AUTOPILOT_VERSION, sim, ctx.origin, ctx.unix_boot_us, t) {
            for msg in msgs {
                ev.push(Event::Send { link: ctx.link, msg });
            }
        }
        R::MAV_RESULT_ACCEPTED
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL on the asking link.
    fn set_message_interval(&mut self, c: &Command, ctx: &Ctx, _sim: &Sim, _ev: &mut Vec<Event>) -> R {
        let p = &c.p;
        let t = ctx.time_s;
        let id = p[0] as u32;
        let interval = p[1];
        if !interval.is_finite() || !telemetry::streamable(id) {
            return R::MAV_RESULT_DENIED;
        }
        let kind = ctx.link % 2;
        self.streams[kind].set_interval(id, interval, t);
        R::MAV_RESULT_ACCEPTED
    }

    /// MAV_CMD_INJECT_FAILURE.
    fn inject_failure(&mut self, c: &Command, _ctx: &Ctx, _sim: &Sim, ev: &mut Vec<Event>) -> R {
        let p = &c.p;
        // PX4 (mavlink_receiver.cpp): denied unless SYS_FAILURE_EN; then the
        // simulator's failure injector answers. Here: the distance sensor (unit 7),
        // off (1) or back to normal (0), every instance; the rest is unsupported.
        if self.params.get("SYS_FAILURE_EN") != 1.0 {
            say(ev, m::MavSeverity::MAV_SEVERITY_WARNING, "Failure injection disabled (SYS_FAILURE_EN 0)");
            return R::MAV_RESULT_DENIED;
        }
        const DISTANCE_SENSOR_UNIT: f32 = 7.0;
        match (p[0], p[1]) {
            (DISTANCE_SENSOR_UNIT, 0.0) => {
                if self.failsafes.proximity_failed {
                    say(ev, m::MavSeverity::MAV_SEVERITY_INFO, "Distance sensor back to normal");
                }
                self.failsafes.proximity_failed = false;
                R::MAV_RESULT_ACCEPTED
            }
            (DISTANCE_SENSOR_UNIT, 1.0) => {
                if !self.failsafes.proximity_failed {
                    say(ev, m::MavSeverity::MAV_SEVERITY_WARNING, "Failure injected: distance sensor off");
                }
                self.failsafes.proximity_failed = true;
                R::MAV_RESULT_ACCEPTED
            }
            _ => R::MAV_RESULT_UNSUPPORTED,
        }
    }

    /// MAV_CMD_DO_MOTOR_TEST and MAV_CMD_ACTUATOR_TEST.
    fn motor_test(&mut self, _c: &Command, _ctx: &Ctx, _sim: &Sim, ev: &mut Vec<Event>) -> R {
        if self.armed() {
            say(ev, m::MavSeverity::MAV_SEVERITY_WARNING, "Motor test refused while armed");
            R::MAV_RESULT_DENIED
        } else {
            R::MAV_RESULT_UNSUPPORTED
        }
    }
}
