//! Flying the autopilot's modes: each control period, the motor command of the mode in
//! force — OFFBOARD from the setpoint in force, AUTO.TAKEOFF / LOITER / MISSION / RTL / LAND
//! through the carrot reference ([`super::nav`]) and the inner loop (the DRL cascade, or SE(3)
//! with SIM_CONTROLLER = 1) — with the offboard proof of life and the data link failsafe.

use super::autopilot::Autopilot;
use super::messages::{Event, say};
use super::nav::{Nav, Phase, Speeds};
use super::setpoints::Setpoint;
use crate::control::{Controller, PositionTarget};
use crate::math::Vec3;
use crate::mission::{self, Geo, MissionItem, cmd};
use crate::vehicle::{MotorCommand, RigidBodyState};
use crate::wire::Msg;
use crate::wire::Px4Mode;
use crate::wire::dialect::std_msgs as m;
use nalgebra::UnitQuaternion;

/// One control period as the autopilot sees it.
pub(super) struct Tick<'a> {
    /// The vehicle's state now.
    pub(super) state: &'a RigidBodyState,
    /// On the ground (contact).
    pub(super) landed: bool,
    /// Simulated time (s).
    pub(super) time_s: f64,
    /// Control period (s).
    pub(super) dt_s: f64,
    /// Geodetic position of the world origin.
    pub(super) origin: Geo,
}

impl Autopilot {
    /// Local ENU position of a mission item (relative-altitude frames are above home).
    fn item_position(&self, it: &MissionItem, origin: Geo, here: &Vec3) -> Vec3 {
        let has_xy = !(it.command == cmd::NAV_LAND && it.x == 0 && it.y == 0);
        let mut p = if has_xy {
            let g = Geo { lat_deg: f64::from(it.x) * 1e-7, lon_deg: f64::from(it.y) * 1e-7, alt_m: origin.alt_m };
            origin.local_of(&g)
        } else {
            *here
        };
        p.z = if it.frame == mission::frame::GLOBAL {
            f64::from(it.z) - origin.alt_m
        } else {
            self.home.z + f64::from(it.z)
        };
        p
    }

    fn speeds(&self) -> Speeds {
        Speeds {
            xy: self.cruise_mps.unwrap_or(f64::from(self.params.get("MPC_XY_CRUISE"))),
            up: f64::from(self.params.get("MPC_Z_VEL_MAX_UP")),
            down: f64::from(self.params.get("MPC_Z_VEL_MAX_DN")),
        }
    }

    /// Moves the carrot towards the target at the cruise speeds and returns the position
    /// target (see [`Nav::advance`]).
    fn carrot(&mut self, s: &RigidBodyState, dt: f64, descend_mps: Option<f64>) -> PositionTarget {
        let speeds = self.speeds();
        self.nav.get_or_insert(Nav::here(s)).advance(s, dt, speeds, descend_mps)
    }

    fn set_target(&mut self, target: Vec3, s: &RigidBodyState) {
        match self.nav.as_mut() {
            Some(n) => n.target = target,
            None => self.nav = Some(Nav { target, carrot: s.position_m, yaw: s.attitude.euler_angles().2 }),
        }
    }

    fn at_target(&self, s: &RigidBodyState, radius: f64) -> bool {
        self.nav.is_some_and(|n| n.reached(s, radius))
    }

    fn fly(&mut self, s: &RigidBodyState, target: &PositionTarget, dt: f64) -> MotorCommand {
        if self.params.get("SIM_CONTROLLER") >= 0.5 {
            self.se3.update(s, target, dt)
        } else {
            self.drl.update(s, target, dt)
        }
    }

    fn fly_attitude(&self, s: &RigidBodyState, q: &UnitQuaternion<f64>, thrust: f64) -> MotorCommand {
        let thrust_n = thrust * self.max_thrust_n();
        if self.params.get("SIM_CONTROLLER") >= 0.5 {
            let w = self.se3.attitude_wrench(s, q.to_rotation_matrix().matrix(), thrust_n);
            self.se3.motor_command(&w)
        } else {
            self.drl.attitude().command(s, q, thrust_n)
        }
    }

    /// The motor command for this control period.
    pub(super) fn control(&mut self, k: &Tick, ev: &mut Vec<Event>) -> MotorCommand {
        let (s, landed, t, dt) = (k.state, k.landed, k.time_s, k.dt_s);
        let stop = MotorCommand::uniform_rpm(0.0);
        if !self.armed || self.crashed {
            return stop;
        }
        self.armed_time_s += dt;
        self.data_link_check(t, ev);
        // Offboard proof of life (COM_OF_LOSS_T): fall back to Hold, as PX4 does without RC.
        if self.mode == Px4Mode::Offboard && !self.offboard_fresh(t) {
            self.set_mode(Px4Mode::Loiter, " (offboard setpoints lost)", ev);
            self.failsafe = true;
            tracing::warn!(target: "fieldpilot::sim", system = self.index + 1, time_s = t, "failsafe: offboard setpoints lost");
            say(ev, m::MavSeverity::MAV_SEVERITY_WARNING, "Failsafe: offboard setpoints lost, holding");
        }
        match self.mode {
            Px4Mode::Offboard => match self.offboard.setpoint() {
                Some(Setpoint::Attitude { q, thrust }) => self.fly_attitude(s, &q, thrust),
                Some(Setpoint::Rates { rates, thrust }) => {
                    // Integrate the rate setpoint into an attitude reference and track it.
                    let q0 = self.offboard.rate_attitude.unwrap_or(s.attitude);
                    let q = q0 * UnitQuaternion::from_scaled_axis(rates * dt);
                    self.offboard.rate_attitude = Some(q);
                    self.fly_attitude(s, &q, thrust)
                }
                Some(Setpoint::PosVel { p, v, yaw }) => {
                    let yaw = yaw.unwrap_or_else(|| self.nav.map_or(s.attitude.euler_angles().2, |n| n.yaw));
                    let base = self.nav.map_or(s.position_m, |n| n.carrot);
                    let position = match (p, v) {
                        (Some(p), _) => p,
                        (None, Some(v)) => base + v * dt,
                        (None, None) => base,
                    };
                    self.nav = Some(Nav { target: position, carrot: position, yaw });
                    let target = PositionTarget {
                        position_m: position,
                        velocity_mps: v.unwrap_or_else(Vec3::zeros),
                        yaw_rad: yaw,
                    };
                    self.fly(s, &target, dt)
                }
                Some(Setpoint::Motors(u)) => {
                    let mp = &self.model.params().motor;
                    MotorCommand::Pwm(u.map(|x| mp.pwm_min + x * (mp.pwm_max - mp.pwm_min)))
                }
                None => stop,
            },
            Px4Mode::Takeoff => {
                let alt = f64::from(self.params.get("MIS_TAKEOFF_ALT"));
                if self.nav.is_none() {
                    self.nav = Some(Nav {
                        target: Vec3::new(s.position_m.x, s.position_m.y, self.home.z + alt),
                        carrot: s.position_m,
                        yaw: s.attitude.euler_angles().2,
                    });
                }
                let target = self.carrot(s, dt, None);
                if self.at_target(s, 0.2) {
                    self.set_mode(Px4Mode::Loiter, " (takeoff complete)", ev);
                }
                self.fly(s, &target, dt)
            }
            Px4Mode::Loiter => {
                if landed && self.nav.is_none() {
                    return stop;
                }
                let target = self.carrot(s, dt, None);
                self.fly(s, &target, dt)
            }
            Px4Mode::Land => self.land(s, landed, dt),
            Px4Mode::Rtl => self.rtl(s, landed, dt),
            Px4Mode::Mission => self.mission_step(k, ev),
            Px4Mode::Manual | Px4Mode::Altctl | Px4Mode::Posctl | Px4Mode::Stabilized => stop,
        }
    }

    fn land(&mut self, s: &RigidBodyState, landed: bool, dt: f64) -> MotorCommand {
        if landed {
            return MotorCommand::uniform_rpm(0.0);
        }
        let speed = f64::from(self.params.get("MPC_LAND_SPEED"));
        // Aim below the floor so the descent never stops short; touchdown ends it.
        let target = Vec3::new(s.position_m.x, s.position_m.y, self.home.z - 1.0);
        match self.nav.as_mut() {
            Some(n) => n.target = Vec3::new(n.carrot.x, n.carrot.y, target.z),
            None => self.nav = Some(Nav { target, carrot: s.position_m, yaw: s.attitude.euler_angles().2 }),
        }
        let t = self.carrot(s, dt, Some(speed));
        self.fly(s, &t, dt)
    }

    fn rtl(&mut self, s: &RigidBodyState, landed: bool, dt: f64) -> MotorCommand {
        if landed {
            return MotorCommand::uniform_rpm(0.0);
        }
        let alt = self.home.z + f64::from(self.params.get("RTL_RETURN_ALT"));
        match self.phase {
            Phase::Climb => {
                let z = s.position_m.z.max(alt);
                self.set_target(Vec3::new(s.position_m.x, s.position_m.y, z), s);
                if self.at_target(s, 0.3) {
                    self.phase = Phase::Transit;
                }
            }
            Phase::Transit => {
                let z = self.nav.map_or(alt, |n| n.target.z);
                self.set_target(Vec3::new(self.home.x, self.home.y, z), s);
                if self.at_target(s, f64::from(self.params.get("NAV_ACC_RAD"))) {
                    self.phase = Phase::Descend;
                }
            }
            Phase::Descend => return self.land(s, landed, dt),
        }
        let t = self.carrot(s, dt, None);
        self.fly(s, &t, dt)
    }

    fn mission_step(&mut self, k: &Tick, ev: &mut Vec<Event>) -> MotorCommand {
        let (s, landed, t, dt, origin) = (k.state, k.landed, k.time_s, k.dt_s, k.origin);
        if self.mission.complete {
            self.set_mode(Px4Mode::Loiter, " (mission complete)", ev);
            return if landed { MotorCommand::uniform_rpm(0.0) } else { self.hold(s, dt) };
        }
        let Some(item) = self.mission.items.get(usize::from(self.mission.current)).copied() else {
            self.mission.complete = true;
            return self.hold(s, dt);
        };
        self.mission.started = true;
        // On the ground with a first item that is not a takeoff: take off first, as PX4 does.
        if landed
            && item.command != cmd::NAV_TAKEOFF
            && !matches!(item.command, cmd::NAV_LAND | cmd::NAV_RETURN_TO_LAUNCH)
        {
            let alt = f64::from(self.params.get("MIS_TAKEOFF_ALT"));
            self.set_target(Vec3::new(s.position_m.x, s.position_m.y, self.home.z + alt), s);
            let target = self.carrot(s, dt, None);
            return self.fly(s, &target, dt);
        }
        match item.command {
            cmd::DO_CHANGE_SPEED => {
                if item.params[1] > 0.0 {
                    self.cruise_mps = Some(f64::from(item.params[1]).min(2.0));
                }
                self.item_reached(ev);
                self.hold(s, dt)
            }
            cmd::NAV_TAKEOFF => {
                let mut p = self.item_position(&item, origin, &s.position_m);
                p.x = self.nav.map_or(s.position_m.x, |n| n.target.x);
                p.y = self.nav.map_or(s.position_m.y, |n| n.target.y);
                if self.nav.is_none() {
                    p.x = s.position_m.x;
                    p.y = s.position_m.y;
                }
                self.set_target(p, s);
                let target = self.carrot(s, dt, None);
                if self.at_target(s, 0.2) {
                    self.item_reached(ev);
                }
                self.fly(s, &target, dt)
            }
            cmd::NAV_WAYPOINT => {
                let p = self.item_position(&item, origin, &s.position_m);
                self.set_target(p, s);
                let target = self.carrot(s, dt, None);
                let radius = if item.params[1] > 0.0 {
                    f64::from(item.params[1])
                } else {
                    f64::from(self.params.get("NAV_ACC_RAD"))
                };
                if self.at_target(s, radius) {
                    let hold = if item.params[0].is_finite() { f64::from(item.params[0]).max(0.0) } else { 0.0 };
                    let until = *self.hold_until_s.get_or_insert(t + hold);
                    if t >= until {
                        self.hold_until_s = None;
                        self.item_reached(ev);
                    }
                }
                self.fly(s, &target, dt)
            }
            cmd::NAV_LAND => {
                if landed {
                    self.item_reached(ev);
                    return MotorCommand::uniform_rpm(0.0);
                }
                if self.phase != Phase::Descend {
                    let mut p = self.item_position(&item, origin, &s.position_m);
                    p.z = s.position_m.z.max(self.nav.map_or(s.position_m.z, |n| n.target.z).min(s.position_m.z + 0.5));
                    self.set_target(p, s);
                    if self.at_target(s, f64::from(self.params.get("NAV_ACC_RAD"))) {
                        self.phase = Phase::Descend;
                    }
                    let target = self.carrot(s, dt, None);
                    return self.fly(s, &target, dt);
                }
                self.land(s, landed, dt)
            }
            cmd::NAV_RETURN_TO_LAUNCH => {
                if landed {
                    self.item_reached(ev);
                    return MotorCommand::uniform_rpm(0.0);
                }
                self.rtl(s, landed, dt)
            }
            _ => {
                self.item_reached(ev);
                self.hold(s, dt)
            }
        }
    }

    fn hold(&mut self, s: &RigidBodyState, dt: f64) -> MotorCommand {
        let target = self.carrot(s, dt, None);
        self.fly(s, &target, dt)
    }

    fn item_reached(&mut self, ev: &mut Vec<Event>) {
        let seq = self.mission.current;
        ev.push(Event::Both(Msg::Std(m::MavMessage::MISSION_ITEM_REACHED(m::MISSION_ITEM_REACHED_DATA { seq }))));
        self.phase = Phase::Climb;
        self.hold_until_s = None;
        if usize::from(seq) + 1 >= self.mission.items.len() {
            self.mission.complete = true;
        } else {
            self.mission.current = seq + 1;
        }
        self.mission.dirty = true;
    }
}
