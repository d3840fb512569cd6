//! MISSION mode: the stored mission flown item by item as PX4's navigator flies it on a
//! multicopter (`src/modules/navigator/mission.cpp`, `mission_base.cpp`, `mission_block.cpp`):
//! a vertical takeoff first when the mission starts on the ground; position items reached
//! within the acceptance radius (the item's, or NAV_ACC_RAD) and NAV_MC_ALT_RAD; then the
//! item's heading (MIS_YAW_ERR, MIS_YAW_TMT), then its hold time; NAV_LAND flown to its spot
//! at the altitude the vehicle has, then down; RTL, DO_JUMP, DO_CHANGE_SPEED, the ROI (the
//! vehicle faces it: no gimbal), DO_SET_HOME and NAV_DELAY executed; camera, gimbal and
//! payload items accepted and passed over. An item without an altitude (NaN) is flown at the
//! current one and, as in PX4, never counts as reached.

use super::autopilot::Autopilot;
use super::flight::Tick;
use super::messages::{Event, say};
use super::nav::{Nav, wrap_pi};
use super::progress::Phase;
use crate::math::Vec3;
use crate::mission::{Geo, MissionItem, cmd, frame};
use crate::vehicle::MotorCommand;
use crate::wire::Msg;
use crate::wire::Px4Mode;
use crate::wire::dialect::std_msgs as m;

/// Local position of a global item (its altitude by frame; NaN stays NaN).
fn local_of(it: &MissionItem, origin: &Geo, home: &Vec3, here: &Vec3) -> Vec3 {
    let here_xy = it.command == cmd::NAV_LAND && it.x == 0 && it.y == 0;
    let mut p = if here_xy {
        *here
    } else {
        let g = Geo { lat_deg: f64::from(it.x) * 1e-7, lon_deg: f64::from(it.y) * 1e-7, alt_m: origin.alt_m };
        origin.local_of(&g)
    };
    p.z = if frame::is_relative(it.frame) { home.z + f64::from(it.z) } else { f64::from(it.z) - origin.alt_m };
    p
}

/// True for the items that fly to a position.
fn flies_to(command: u16) -> bool {
    matches!(
        command,
        cmd::NAV_WAYPOINT
            | cmd::NAV_LOITER_UNLIM
            | cmd::NAV_LOITER_TIME
            | cmd::NAV_LOITER_TO_ALT
            | cmd::CONDITION_GATE
            | cmd::NAV_VTOL_TAKEOFF
            | cmd::NAV_VTOL_LAND
    )
}

impl Autopilot {
    /// The heading the mission asks for on the way to `p`: the ROI if there is one (no
    /// gimbal: MIS_MNT_YAW_CTL 0, the vehicle faces it), else MPC_YAW_MODE's.
    fn mission_heading(&self, p: &Vec3, s: &crate::vehicle::RigidBodyState) -> Option<f64> {
        match self.auto.roi {
            Some(r) if (r - s.position_m).xy().norm() > 1.0 => {
                let d = r - s.position_m;
                Some(d.y.atan2(d.x))
            }
            Some(_) => None,
            None => self.heading_to(p, s),
        }
    }

    /// One control period of MISSION mode.
    pub(super) fn mission_step(&mut self, k: &Tick, ev: &mut Vec<Event>) -> MotorCommand {
        let (s, landed, t) = (k.state, k.landed, k.time_s);
        if self.mission.complete {
            self.set_mode(Px4Mode::Loiter, " (mission complete)", ev);
            return if landed { MotorCommand::uniform_rpm(0.0) } else { self.hold(k) };
        }
        let seq = self.mission.current;
        let Some(item) = self.mission.items.get(usize::from(seq)).copied() else {
            self.mission.complete = true;
            return self.hold(k);
        };
        self.mission.started = true;
        if self.auto.run.jumps.len() != self.mission.items.len() {
            self.auto.run.jumps = vec![0; self.mission.items.len()];
        }
        // On the ground: climb straight up first (PX4's do_need_vertical_takeoff, to
        // calculate_takeoff_altitude: the item's altitude, at least MIS_TAKEOFF_ALT up).
        if landed
            && self.auto.run.takeoff.is_none()
            && !self.auto.run.landing
            && (flies_to(item.command) || item.command == cmd::NAV_LAND)
        {
            let p = local_of(&item, &k.origin, &self.home, &s.position_m);
            let z = (s.position_m.z + self.param("MIS_TAKEOFF_ALT")).max(if p.z.is_nan() { f64::MIN } else { p.z });
            let z = self.limit_altitude(z, ev);
            self.auto.run.takeoff = Some(Vec3::new(s.position_m.x, s.position_m.y, z));
        }
        if let Some(up) = self.auto.run.takeoff {
            self.go_to(up, s, None);
            if s.position_m.z > up.z - self.param("NAV_MC_ALT_RAD") {
                self.auto.run.takeoff = None;
            }
            return self.hold(k);
        }
        match item.command {
            cmd::NAV_TAKEOFF => {
                let target = *self.auto.run.target.get_or_insert_with(|| {
                    let p = local_of(&item, &k.origin, &self.home, &s.position_m);
                    Vec3::new(s.position_m.x, s.position_m.y, if p.z.is_nan() { s.position_m.z } else { p.z })
                });
                self.go_to(target, s, None);
                let rel = target.z - self.home.z;
                let rad = self.param("NAV_MC_ALT_RAD").min(if rel > 0.0 { rel / 2.0 } else { f64::INFINITY });
                if s.position_m.z > target.z - rad {
                    self.item_reached(ev);
                }
                self.hold(k)
            }
            cmd::NAV_LAND => self.mission_land(&item, k, ev),
            cmd::NAV_RETURN_TO_LAUNCH => {
                if landed && self.auto.rtl.is_some_and(|r| r.phase == Phase::Land) {
                    self.item_reached(ev);
                    return MotorCommand::uniform_rpm(0.0);
                }
                self.fly_return(k, ev)
            }
            c if flies_to(c) => self.mission_position(&item, k, ev),
            cmd::NAV_DELAY => {
                let unix = self.unix_s(t);
                let until = *self.auto.run.delay_until.get_or_insert_with(|| delay_end(&item, t, unix));
                if t >= until {
                    self.item_reached(ev);
                }
                self.hold(k)
            }
            cmd::DO_JUMP => {
                self.do_jump(&item, ev);
                self.hold(k)
            }
            _ => {
                self.do_item(&item, k, ev);
                self.item_reached(ev);
                self.hold(k)
            }
        }
    }

    /// A position item: fly there, heading, hold time.
    fn mission_position(&mut self, item: &MissionItem, k: &Tick, ev: &mut Vec<Event>) -> MotorCommand {
        let (s, t) = (k.state, k.time_s);
        if self.auto.run.target.is_none() {
            let mut p = local_of(item, &k.origin, &self.home, &s.position_m);
            if !p.x.is_finite() || !p.y.is_finite() {
                p.x = s.position_m.x;
                p.y = s.position_m.y;
            }
            self.auto.run.no_altitude = p.z.is_nan();
            if self.auto.run.no_altitude {
                p.z = s.position_m.z;
            }
            p.z = self.limit_altitude(p.z, ev);
            self.auto.run.target = Some(self.in_room(p));
        }
        let target = self.auto.run.target.unwrap_or(s.position_m);
        let heading = if self.auto.run.reached_at.is_none() { self.mission_heading(&target, s) } else { None };
        self.go_to(target, s, heading);
        let acc = if item.command == cmd::NAV_WAYPOINT && item.params[1] > 0.0 {
            f64::from(item.params[1])
        } else {
            self.param("NAV_ACC_RAD")
        };
        let alt = self.param("NAV_MC_ALT_RAD");
        let at = if item.command == cmd::NAV_LOITER_TO_ALT {
            self.nav.is_some_and(|n| (s.position_m.z - n.target.z).abs() <= alt)
        } else {
            self.arrived(s, acc, alt)
        };
        if self.auto.run.reached_at.is_none() && at && !self.auto.run.no_altitude {
            self.auto.run.reached_at = Some(t);
        }
        let Some(at_t) = self.auto.run.reached_at else { return self.hold(k) };
        // The item's heading (param4, deg NED) where it has one.
        let yaw = matches!(item.command, cmd::NAV_WAYPOINT | cmd::NAV_LOITER_UNLIM)
            .then_some(item.params[3])
            .filter(|y| y.is_finite())
            .map(|y| wrap_pi(std::f64::consts::FRAC_PI_2 - f64::from(y).to_radians()));
        if self.auto.run.heading_at.is_none() {
            let done = match yaw {
                None => true,
                Some(want) => {
                    if let Some(n) = self.nav.as_mut() {
                        n.yaw_target = Some(want);
                    }
                    let err = wrap_pi(want - s.attitude.euler_angles().2).abs().to_degrees();
                    let timeout = self.param("MIS_YAW_TMT");
                    err <= self.param("MIS_YAW_ERR") || (timeout >= 0.0 && t - at_t >= timeout)
                }
            };
            if done {
                self.auto.run.heading_at = Some(t);
            }
        }
        if let Some(h) = self.auto.run.heading_at {
            let hold = match item.command {
                cmd::NAV_LOITER_UNLIM => f64::INFINITY,
                cmd::NAV_WAYPOINT | cmd::NAV_LOITER_TIME if item.params[0].is_finite() => {
                    f64::from(item.params[0]).max(0.0)
                }
                _ => 0.0,
            };
            if t - h >= hold {
                self.item_reached(ev);
            }
        }
        self.hold(k)
    }

    /// NAV_LAND: to the landing spot at the altitude the vehicle has (PX4's
    /// do_need_move_to_land), then down; reached on touchdown.
    fn mission_land(&mut self, item: &MissionItem, k: &Tick, ev: &mut Vec<Event>) -> MotorCommand {
        let s = k.state;
        if k.landed && self.auto.run.landing {
            self.item_reached(ev);
            return MotorCommand::uniform_rpm(0.0);
        }
        let spot = *self.auto.run.target.get_or_insert_with(|| {
            let p = local_of(item, &k.origin, &self.home, &s.position_m);
            let (x, y) = if p.x.is_finite() && p.y.is_finite() { (p.x, p.y) } else { (s.position_m.x, s.position_m.y) };
            Vec3::new(x, y, s.position_m.z)
        });
        if !self.auto.run.landing {
            let heading = self.mission_heading(&spot, s);
            self.go_to(spot, s, heading);
            if self.arrived(s, self.param("NAV_ACC_RAD"), self.param("NAV_MC_ALT_RAD")) {
                self.auto.run.landing = true;
            }
            return self.hold(k);
        }
        self.land_at(spot, k)
    }

    /// DO_JUMP: back to item param1, param2 times (counted per jump item).
    fn do_jump(&mut self, item: &MissionItem, ev: &mut Vec<Event>) {
        let seq = usize::from(self.mission.current);
        let to = item.params[0];
        let repeat = item.params[1];
        let count = self.auto.run.jumps.get(seq).copied().unwrap_or(0);
        let valid = to >= 0.0 && (to as usize) < self.mission.items.len();
        if valid && (repeat < 0.0 || f32::from(count) < repeat) {
            if let Some(c) = self.auto.run.jumps.get_mut(seq) {
                *c = c.saturating_add(1);
            }
            self.auto.run.next_item();
            self.mission.current = to as u16;
            self.mission.dirty = true;
            say(
                ev,
                m::MavSeverity::MAV_SEVERITY_INFO,
                &format!("Mission: jump to item {} ({} of {repeat})", to as u16, count + 1),
            );
        } else {
            self.item_reached(ev);
        }
    }

    /// The items that act at once: speed, ROI, home; the rest (camera, gimbal, payload,
    /// VTOL transition on a multicopter) pass over.
    fn do_item(&mut self, item: &MissionItem, k: &Tick, _ev: &mut [Event]) {
        let s = k.state;
        match item.command {
            cmd::DO_CHANGE_SPEED => {
                // param1: 0 airspeed, 1 ground speed, 2 climb, 3 descent; param2 < 0: default.
                if matches!(item.params[0] as u8, 0 | 1) {
                    self.auto.cruise_mps = (item.params[1] > 0.0).then(|| f64::from(item.params[1]));
                }
            }
            cmd::DO_SET_ROI_LOCATION => self.auto.roi = Some(local_of(item, &k.origin, &self.home, &s.position_m)),
            cmd::DO_SET_ROI | cmd::NAV_ROI if frame::is_global(item.frame) && item.params[0] == 3.0 => {
                self.auto.roi = Some(local_of(item, &k.origin, &self.home, &s.position_m));
            }
            cmd::DO_SET_ROI | cmd::NAV_ROI | cmd::DO_SET_ROI_NONE => self.auto.roi = None,
            cmd::DO_SET_HOME => {
                self.home = if item.params[0] == 1.0 {
                    Vec3::new(s.position_m.x, s.position_m.y, self.home.z)
                } else {
                    let g = Geo {
                        lat_deg: f64::from(item.x) * 1e-7,
                        lon_deg: f64::from(item.y) * 1e-7,
                        alt_m: k.origin.alt_m,
                    };
                    let l = k.origin.local_of(&g);
                    Vec3::new(l.x, l.y, self.home.z)
                };
            }
            _ => {}
        }
    }

    /// UNIX time (s) of simulated time `t`.
    fn unix_s(&self, t: f64) -> f64 {
        self.unix_boot_us as f64 * 1e-6 + t
    }

    /// Reports the current item reached and moves to the next (or completes the mission).
    pub(super) fn item_reached(&mut self, ev: &mut Vec<Event>) {
        let seq = self.mission.current;
        ev.push(Event::Both(Msg::Std(m::MavMessage::MISSION_ITEM_REACHED(m::MISSION_ITEM_REACHED_DATA { seq }))));
        self.auto.run.next_item();
        if usize::from(seq) + 1 >= self.mission.items.len() {
            self.mission.complete = true;
        } else {
            self.mission.current = seq + 1;
        }
        self.mission.dirty = true;
    }

    /// Resets the mission's progress (a new mission, MISSION_SET_CURRENT, a restart): the
    /// next control period resolves the current item afresh.
    pub(super) fn mission_moved(&mut self, reset_jumps: bool) {
        self.auto.run.next_item();
        if reset_jumps {
            self.auto.run.jumps.clear();
        }
        if self.mode == Px4Mode::Mission {
            self.nav = self.nav.map(|n| Nav { target: n.carrot, ..n });
        }
    }
}

/// NAV_DELAY's end: param1 seconds from `t` (≥ 0), else the next time of day (UTC) given by
/// param5..7 = hour, minute, second (−1: any).
fn delay_end(item: &MissionItem, t: f64, unix_s: f64) -> f64 {
    if item.params[0] >= 0.0 {
        return t + f64::from(item.params[0]);
    }
    let (h, mi, se) = (item.x, item.y, item.z);
    let day = unix_s.rem_euclid(86_400.0);
    let want = |cur: f64| {
        let hh = if h >= 0 { f64::from(h) } else { (cur / 3600.0).floor() };
        let mm = if mi >= 0 { f64::from(mi) } else { ((cur % 3600.0) / 60.0).floor() };
        let ss = if se >= 0.0 { f64::from(se) } else { 0.0 };
        hh * 3600.0 + mm * 60.0 + ss
    };
    let mut wait = want(day) - day;
    if wait < 0.0 {
        wait += 86_400.0;
    }
    t + wait
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nav_delay_waits_seconds_or_until_a_time_of_day() {
        let it = |p1: f32, h: i32, mi: i32, se: f32| MissionItem {
            command: cmd::NAV_DELAY,
            frame: frame::MISSION,
            params: [p1, 0.0, 0.0, 0.0],
            x: h,
            y: mi,
            z: se,
            autocontinue: true,
        };
        assert_eq!(delay_end(&it(5.0, -1, -1, -1.0), 10.0, 0.0), 15.0);
        // 10:00:00 UTC now, wait until 10:00:30.
        let now = 10.0 * 3600.0;
        assert!((delay_end(&it(-1.0, 10, 0, 30.0), 1.0, now) - 31.0).abs() < 1e-9);
        // Already past 09:00: tomorrow.
        assert!((delay_end(&it(-1.0, 9, 0, 0.0), 0.0, now) - 23.0 * 3600.0).abs() < 1e-9);
    }
}
