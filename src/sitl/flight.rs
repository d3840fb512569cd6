//! Flying the autopilot's modes: each control period, the motor command of the mode in
//! force — OFFBOARD from the setpoint in force, AUTO.TAKEOFF / LOITER / LAND through the carrot
//! reference ([`super::nav`]) and the inner loop (the DRL cascade, or SE(3) with
//! SIM_CONTROLLER = 1), RTL in [`super::rtl`], MISSION in `mission_exec.rs` — with the
//! offboard proof of life, the data link failsafe and the geofence.
//!
//! The references of the auto modes stay between the ground and the ceiling: a target below
//! the ground is the ground (the vehicle descends, slows to MPC_LAND_SPEED near it and the land
//! detector lands it, as PX4 does with a reposition into the ground), and a target above a
//! room's ceiling is kept [`CEILING_MARGIN_M`] under it, with a warning.

use super::autopilot::Autopilot;
use super::messages::{Event, say};
use super::nav::{Nav, Speeds, gradual, wrap_pi};
use super::setpoints::Setpoint;
use crate::control::{Controller, PositionTarget};
use crate::math::Vec3;
use crate::mission::Geo;
use crate::vehicle::{MotorCommand, RigidBodyState};
use crate::wire::Px4Mode;
use crate::wire::dialect::std_msgs as m;
use nalgebra::UnitQuaternion;

/// How far under a room's ceiling the auto modes' references stay (m).
pub(super) const CEILING_MARGIN_M: f64 = 0.5;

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
    /// Parameter `name` as f64.
    pub(super) fn param(&self, name: &str) -> f64 {
        f64::from(self.params.get(name))
    }

    /// `z` kept under the ceiling (with a warning when it was above), world z.
    pub(super) fn limit_altitude(&mut self, z: f64, ev: &mut Vec<Event>) -> f64 {
        let top = self.ceiling_z - CEILING_MARGIN_M;
        if z > top {
            say(
                ev,
                m::MavSeverity::MAV_SEVERITY_WARNING,
                &format!(
                    "Altitude {:.1} m is above the ceiling: limited to {:.1} m",
                    z - self.home.z,
                    top - self.home.z
                ),
            );
            return top;
        }
        z
    }

    /// A reference target kept between the ground and the ceiling.
    pub(super) fn in_room(&self, mut p: Vec3) -> Vec3 {
        p.z = p.z.max(self.home.z).min(self.ceiling_z - CEILING_MARGIN_M);
        p
    }

    /// The cruise speeds in force for state `s`: descents slow near the ground (PX4's
    /// MPC_LAND_ALT1 / MPC_LAND_ALT2 / MPC_LAND_SPEED).
    fn speeds(&self, s: &RigidBodyState) -> Speeds {
        let max_xy = self.param("MPC_XY_VEL_MAX");
        let down = self.param("MPC_Z_VEL_MAX_DN");
        let land = self.param("MPC_LAND_SPEED").min(down);
        let h = s.position_m.z - self.home.z;
        Speeds {
            xy: self.auto.cruise_mps.unwrap_or(self.param("MPC_XY_CRUISE")).min(max_xy),
            up: self.param("MPC_Z_VEL_MAX_UP"),
            down: gradual(h, self.param("MPC_LAND_ALT2"), self.param("MPC_LAND_ALT1"), land, down),
            yaw: self.param("MPC_YAWRAUTO_MAX").to_radians(),
        }
    }

    /// Points the reference at `target` (kept in the room), heading `yaw` if given.
    pub(super) fn go_to(&mut self, target: Vec3, s: &RigidBodyState, yaw: Option<f64>) {
        let target = self.in_room(target);
        let n = self.nav.get_or_insert(Nav::here(s));
        n.target = target;
        if yaw.is_some() {
            n.yaw_target = yaw;
        }
    }

    /// The heading towards `p` that MPC_YAW_MODE asks for while flying there (`None` when it
    /// is closer than the acceptance radius, so the vehicle does not spin on the spot).
    pub(super) fn heading_to(&self, p: &Vec3, s: &RigidBodyState) -> Option<f64> {
        let d = p - s.position_m;
        if d.xy().norm() <= self.param("NAV_ACC_RAD").max(1.0) {
            return None;
        }
        let to_home = self.home - s.position_m;
        match self.params.get("MPC_YAW_MODE") as u8 {
            1 => Some(to_home.y.atan2(to_home.x)),
            2 => Some(wrap_pi(to_home.y.atan2(to_home.x) + std::f64::consts::PI)),
            _ => Some(d.y.atan2(d.x)),
        }
    }

    /// The carrot is on the target and the vehicle within `xy_m` of it horizontally and `z_m`
    /// vertically.
    pub(super) fn arrived(&self, s: &RigidBodyState, xy_m: f64, z_m: f64) -> bool {
        self.nav.is_some_and(|n| {
            let e = s.position_m - n.target;
            (n.carrot - n.target).norm() < 1e-9 && e.xy().norm() <= xy_m && e.z.abs() <= z_m
        })
    }

    /// Flies the reference one period (the carrot moves, the inner loop tracks it).
    pub(super) fn hold(&mut self, k: &Tick) -> MotorCommand {
        let speeds = self.speeds(k.state);
        let target = self.nav.get_or_insert(Nav::here(k.state)).advance(k.state, k.dt_s, speeds, None);
        self.fly(k.state, &target, k.dt_s)
    }

    /// Lands at `p` (x, y; descending to the ground there): motors off on touchdown.
    pub(super) fn land_at(&mut self, p: Vec3, k: &Tick) -> MotorCommand {
        if k.landed {
            return MotorCommand::uniform_rpm(0.0);
        }
        self.go_to(Vec3::new(p.x, p.y, self.home.z), k.state, None);
        self.hold(k)
    }

    fn fly(&mut self, s: &RigidBodyState, target: &PositionTarget, dt: f64) -> MotorCommand {
        if self.params.get("SIM_CONTROLLER") >= 0.5 {
            self.ctl.se3.update(s, target, dt)
        } else {
            self.ctl.drl.update(s, target, dt)
        }
    }

    fn fly_attitude(&self, s: &RigidBodyState, q: &UnitQuaternion<f64>, thrust: f64) -> MotorCommand {
        let thrust_n = thrust * self.max_thrust_n();
        if self.params.get("SIM_CONTROLLER") >= 0.5 {
            let w = self.ctl.se3.attitude_wrench(s, q.to_rotation_matrix().matrix(), thrust_n);
            self.ctl.se3.motor_command(&w)
        } else {
            self.ctl.drl.attitude().command(s, q, thrust_n)
        }
    }

    /// The motor command for this control period.
    pub(super) fn control(&mut self, k: &Tick, ev: &mut Vec<Event>) -> MotorCommand {
        let (s, landed, t, dt) = (k.state, k.landed, k.time_s, k.dt_s);
        let stop = MotorCommand::uniform_rpm(0.0);
        if !self.arming.live() {
            return stop;
        }
        self.arming.fly(dt);
        self.data_link_check(t, ev);
        if !landed {
            self.geofence_check(s, t, ev);
        }
        if self.failsafes.terminated() {
            return stop;
        }
        // Offboard proof of life (COM_OF_LOSS_T): fall back to Hold, as PX4 does without RC.
        if self.mode == Px4Mode::Offboard && !self.offboard_fresh(t) {
            self.set_mode(Px4Mode::Loiter, " (offboard setpoints lost)", ev);
            self.failsafes.chose_mode();
            tracing::warn!(target: "fieldpilot::sim", time_s = t, "failsafe: offboard setpoints lost");
            say(ev, m::MavSeverity::MAV_SEVERITY_WARNING, "Failsafe: offboard setpoints lost, holding");
        }
        match self.mode {
            Px4Mode::Offboard => self.offboard_step(s, dt),
            Px4Mode::Takeoff => self.takeoff_step(k, ev),
            Px4Mode::Loiter => {
                if landed && self.nav.is_none() {
                    return stop;
                }
                self.hold(k)
            }
            Px4Mode::Land => {
                let p = self.nav.map_or(s.position_m, |n| n.carrot);
                self.land_at(p, k)
            }
            Px4Mode::Rtl => self.fly_return(k, ev),
            Px4Mode::Mission => self.mission_step(k, ev),
            Px4Mode::Manual | Px4Mode::Altctl | Px4Mode::Posctl | Px4Mode::Stabilized => stop,
        }
    }

    fn offboard_step(&mut self, s: &RigidBodyState, dt: f64) -> MotorCommand {
        match self.offboard.setpoint() {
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
                self.nav = Some(Nav { target: position, carrot: position, yaw, yaw_target: None });
                let target =
                    PositionTarget { position_m: position, velocity_mps: v.unwrap_or_else(Vec3::zeros), yaw_rad: yaw };
                self.fly(s, &target, dt)
            }
            Some(Setpoint::Motors(u)) => {
                let mp = &self.ctl.model.params().motor;
                MotorCommand::Pwm(u.map(|x| mp.pwm_min + x * (mp.pwm_max - mp.pwm_min)))
            }
            None => MotorCommand::uniform_rpm(0.0),
        }
    }

    /// AUTO.TAKEOFF (PX4 `navigator/takeoff.cpp`): to the altitude the command gave (or
    /// MIS_TAKEOFF_ALT above here), complete once above it less NAV_MC_ALT_RAD (a multicopter
    /// takeoff checks altitude only), then Hold there — or idle, if it never left the ground.
    fn takeoff_step(&mut self, k: &Tick, ev: &mut Vec<Event>) -> MotorCommand {
        let s = k.state;
        if self.nav.is_none() {
            let target = match self.auto.takeoff_target.take() {
                Some(t) => t,
                None => {
                    let alt = self.param("MIS_TAKEOFF_ALT");
                    say(ev, m::MavSeverity::MAV_SEVERITY_INFO, &format!("Using default takeoff altitude: {alt:.1} m"));
                    Vec3::new(s.position_m.x, s.position_m.y, s.position_m.z + alt)
                }
            };
            let z = self.limit_altitude(target.z, ev);
            self.nav = Some(Nav::to(self.in_room(Vec3::new(target.x, target.y, z)), s));
        }
        let target_z = self.nav.map_or(s.position_m.z, |n| n.target.z);
        let rel = target_z - s.position_m.z;
        let alt_rad = self.param("NAV_MC_ALT_RAD").min(if rel > 0.0 { rel / 2.0 } else { f64::INFINITY });
        if s.position_m.z > target_z - alt_rad || (k.landed && rel <= 0.0) {
            self.set_mode(Px4Mode::Loiter, " (takeoff complete)", ev);
            if k.landed {
                // Never airborne: idle on the ground (PX4: NAV_CMD_IDLE).
                self.nav = None;
                return MotorCommand::uniform_rpm(0.0);
            }
        }
        self.hold(k)
    }
}
