//! What the bridge sends to fly: the controller's desired attitude and thrust as
//! SET_ATTITUDE_TARGET (type_mask 7: attitude + thrust, the combination PX4 OFFBOARD and
//! ArduPilot GUIDED take), or its motor commands as FIELDPILOT_MOTOR_SETPOINT, each stamped
//! with the state's time_boot_ms so a lockstep simulator advances once per answer; and
//! FIELDPILOT_APF_STATUS, what the APF is doing. A value that is not finite is never sent.

use super::config::Output;
use super::inputs::Estimate;
use super::reference::{SpeedBound, StepInput};
use crate::control::AvoidParams;
use crate::control::PositionTarget;
use crate::control::apf::ApfVariant;
use crate::control::avoidance::AvoidOutput;
use crate::control::planner::{PlanInfo, PlanMode};
use crate::frames::{attitude_enu_flu_to_ned_frd, enu_to_ned};
use crate::math::Vec3;
use crate::vehicle::{MotorCommand, Quadrotor, Wrench};
use crate::wire::Msg;
use crate::wire::dialect::{own, std_msgs as m};
use nalgebra::Matrix3;
use nalgebra::UnitQuaternion;

/// What the bridge has sent, for what comes next: the last setpoint (repeated when its state
/// comes again), the last attitude (tilt-rate limiting), the periodic messages' times, the
/// messages waiting for the next tick, and the counters.
#[derive(Debug, Clone)]
pub(super) struct Sent {
    /// The last setpoint and the state time it answers: repeated when that state comes
    /// again (a lockstep re-send after a lost setpoint).
    pub(super) setpoint: Option<(u32, Msg)>,
    /// The attitude last commanded and its state time.
    pub(super) attitude: Option<(u32, UnitQuaternion<f64>)>,
    /// Messages made outside `handle`/`tick` (a goal set before the link is up), sent with
    /// the next tick.
    pub(super) outbox: Vec<Msg>,
    /// The bridge's own HEARTBEAT, last sent (s).
    pub(super) heartbeat_s: f64,
    /// FIELDPILOT_APF_STATUS, last sent (s).
    pub(super) status_s: f64,
    pub(super) stats: super::BridgeStats,
}

impl Default for Sent {
    fn default() -> Self {
        Self {
            setpoint: None,
            attitude: None,
            outbox: Vec::new(),
            heartbeat_s: f64::NEG_INFINITY,
            status_s: f64::NEG_INFINITY,
            stats: super::BridgeStats::default(),
        }
    }
}

/// The tilt of `q` limited to `max` (heading kept).
pub(super) fn limit_tilt(q: &UnitQuaternion<f64>, max: f64) -> UnitQuaternion<f64> {
    let z = q * Vec3::z();
    let tilt = z.z.clamp(-1.0, 1.0).acos();
    if tilt <= max {
        return *q;
    }
    let axis = Vec3::z().cross(&z);
    let yaw = q.euler_angles().2;
    let Some(axis) = nalgebra::Unit::try_new(axis, 1e-12) else { return *q };
    let tilt_q = UnitQuaternion::from_axis_angle(&axis, max);
    tilt_q * UnitQuaternion::from_euler_angles(0.0, 0.0, yaw)
}

/// What bounds an attitude setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Limits {
    /// Largest tilt (rad).
    pub(super) max_tilt_rad: f64,
    /// Fastest change of the commanded attitude (rad/s; 0 = unbounded).
    pub(super) tilt_rate_radps: f64,
    /// The autopilot's hover thrust (0..1), when it said: thrust is then `hover × T / (m g)`,
    /// the acceleration the controller asks for on whatever airframe the autopilot flies.
    pub(super) hover_thrust: Option<f64>,
}

/// SET_ATTITUDE_TARGET type_mask 7: attitude and thrust, body rates ignored.
fn attitude_message(q_enu: &UnitQuaternion<f64>, thrust: f64, boot_ms: u32, target_system: u8) -> Option<Msg> {
    let q_ned = attitude_enu_flu_to_ned_frd(q_enu);
    let qv = [q_ned.w as f32, q_ned.i as f32, q_ned.j as f32, q_ned.k as f32];
    if !(qv.iter().all(|x| x.is_finite()) && thrust.is_finite()) {
        return None;
    }
    use m::AttitudeTargetTypemask as T;
    Some(Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(m::SET_ATTITUDE_TARGET_DATA {
        time_boot_ms: boot_ms,
        q: qv,
        body_roll_rate: 0.0,
        body_pitch_rate: 0.0,
        body_yaw_rate: 0.0,
        thrust: thrust as f32,
        target_system,
        target_component: 1,
        type_mask: T::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
            | T::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
            | T::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
        thrust_body: [0.0; 3],
    })))
}

/// The attitude commanded one state before, `dt_s` earlier: the tilt rate bounds the change
/// from it.
#[derive(Debug, Clone, Copy)]
pub(super) struct Before {
    pub attitude: UnitQuaternion<f64>,
    pub dt_s: f64,
}

/// SET_ATTITUDE_TARGET for the desired attitude `r_d` (body FLU → ENU) and the wrench's
/// thrust: tilt limited, the change from `prev` limited to the tilt rate, thrust scaled by the autopilot's hover thrust or
/// normalised to the model's maximum; `None` when anything is not finite. Returns the
/// message and the attitude it commands.
pub(super) fn attitude_target(
    r_d: &Matrix3<f64>,
    w: &Wrench,
    model: &Quadrotor,
    limits: &Limits,
    prev: Option<Before>,
    boot_ms: u32,
    target_system: u8,
) -> Option<(Msg, UnitQuaternion<f64>)> {
    // nalgebra's `from_matrix` iterates until it converges, which a non-finite matrix never
    // does (found by the long fuzz run): bounded, and refused below.
    let finite = r_d.iter().all(|x| x.is_finite());
    if !finite {
        return None;
    }
    let r = nalgebra::Rotation3::from_matrix_eps(r_d, f64::EPSILON, 100, nalgebra::Rotation3::identity());
    let mut q = limit_tilt(&UnitQuaternion::from_rotation_matrix(&r), limits.max_tilt_rad);
    if let Some(Before { attitude: p, dt_s }) = prev
        && limits.tilt_rate_radps > 0.0
    {
        let angle = p.angle_to(&q);
        let step = limits.tilt_rate_radps * dt_s;
        if angle > step && angle.is_finite() {
            q = p.try_slerp(&q, step / angle, 1e-9).unwrap_or(q);
        }
    }
    let params = model.params();
    let max_thrust = params.rotor.thrust_to_weight * params.weight_n();
    let model_hover = 1.0 / params.rotor.thrust_to_weight;
    let thrust = match limits.hover_thrust {
        // The autopilot's airframe hovers at another thrust: ask for the same acceleration.
        Some(h) if (h - model_hover).abs() > 1e-4 => w.thrust_n / params.weight_n() * h,
        _ => w.thrust_n / max_thrust,
    }
    .clamp(0.0, 1.0);
    attitude_message(&q, thrust, boot_ms, target_system).map(|m| (m, q))
}

/// A level attitude at hover thrust, heading `yaw_rad` (ENU): what a stopping bridge leaves
/// in force on an autopilot that holds the last setpoint (ArduCopter's GUID_TIMEOUT).
pub(super) fn level_hover(yaw_rad: f64, hover_thrust: f64, boot_ms: u32, target_system: u8) -> Option<Msg> {
    let q = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_rad);
    attitude_message(&q, hover_thrust.clamp(0.0, 1.0), boot_ms, target_system)
}

/// FIELDPILOT_MOTOR_SETPOINT for motor command `cmd`, each motor 0..1 of the PWM range;
/// `None` when a value is not finite.
pub(super) fn motor_setpoint(cmd: MotorCommand, model: &Quadrotor, boot_ms: u32, target_system: u8) -> Option<Msg> {
    let mp = &model.params().motor;
    let pwm = match cmd {
        MotorCommand::Pwm(u) => u,
        MotorCommand::Rpm(r) => r.map(|x| model.params().rpm_to_pwm(x)),
    };
    let u = pwm.map(|x| ((x - mp.pwm_min) / (mp.pwm_max - mp.pwm_min)).clamp(0.0, 1.0));
    if !u.iter().all(|x| x.is_finite()) {
        return None;
    }
    let mut motors = [f32::NAN; 8];
    for (k, x) in u.iter().enumerate() {
        motors[k] = *x as f32;
    }
    Some(Msg::Own(own::MavMessage::FIELDPILOT_MOTOR_SETPOINT(own::FIELDPILOT_MOTOR_SETPOINT_DATA {
        time_boot_ms: boot_ms,
        target_system,
        target_component: 1,
        count: 4,
        flags: own::FieldpilotMotorSetpointFlags::FIELDPILOT_MOTOR_SETPOINT_FLAGS_LOCKSTEP,
        motors,
    })))
}

/// FIELDPILOT_APF_STATUS: the goal pushed by the repulsion, the repulsive force, the target
/// velocity (all NED), the nearest obstacle and how many are in range.
pub(super) fn apf_status(
    boot_ms: u32,
    goal: Vec3,
    o: &AvoidOutput,
    nearest_m: f64,
    obstacle_count: usize,
    avoid: &AvoidParams,
    stalled_s: f64,
) -> Msg {
    let (apf, shape, o) = (&avoid.apf, o.shape, &o.apf);
    let pushed = goal + Vec3::new(o.repulsive_force.x, o.repulsive_force.y, 0.0);
    let ned = |v: Vec3| {
        let n = enu_to_ned(&v);
        [n.x as f32, n.y as f32, n.z as f32]
    };
    let variant = match apf.variant {
        _ if avoid.shaping.is_some() => own::FieldpilotApfVariant::FIELDPILOT_APF_VARIANT_FIELDPILOT,
        ApfVariant::Full => own::FieldpilotApfVariant::FIELDPILOT_APF_VARIANT_FULL,
        ApfVariant::NoRadialCancellation => own::FieldpilotApfVariant::FIELDPILOT_APF_VARIANT_NO_RADIAL_CANCELLATION,
        ApfVariant::NoVelocity => own::FieldpilotApfVariant::FIELDPILOT_APF_VARIANT_NO_VELOCITY,
    };
    Msg::Own(own::MavMessage::FIELDPILOT_APF_STATUS(own::FIELDPILOT_APF_STATUS_DATA {
        time_boot_ms: boot_ms,
        pushed_target: ned(pushed),
        repulsive_force: ned(o.repulsive_force),
        target_velocity: ned(o.target_velocity),
        nearest_obstacle_distance: if nearest_m.is_finite() { nearest_m as f32 } else { f32::NAN },
        obstacle_count: obstacle_count.min(255) as u8,
        variant,
        stalled_time: stalled_s as f32,
        escaping: u8::from(shape.is_some_and(|s| s.escaping)),
        plan_mode: 0,
        subgoal: [f32::NAN; 3],
        map_cells: 0,
        replans: 0,
    }))
}

/// The planning layer's part of FIELDPILOT_APF_STATUS (issue #29): its mode, the subgoal
/// (and the pushed target about it, not about the goal), the map's size and the searches run.
pub(super) fn plan_status(d: &mut own::FIELDPILOT_APF_STATUS_DATA, plan: &PlanInfo, o: &AvoidOutput) {
    let ned = |v: Vec3| {
        let n = enu_to_ned(&v);
        [n.x as f32, n.y as f32, n.z as f32]
    };
    d.plan_mode = match plan.mode {
        PlanMode::Direct => 1,
        PlanMode::Detour => 2,
    };
    d.subgoal = ned(plan.subgoal_m);
    let f = o.apf.repulsive_force;
    d.pushed_target = ned(plan.subgoal_m + Vec3::new(f.x, f.y, 0.0));
    d.map_cells = plan.map_cells.min(usize::from(u16::MAX)) as u16;
    d.replans = plan.replans.min(u32::from(u16::MAX)) as u16;
}

/// SET_POSITION_TARGET_LOCAL_NED for position `p_enu` and velocity `v_enu` (the local frame
/// of the autopilot's LOCAL_POSITION_NED; the velocity a feed-forward, as PX4's and
/// ArduCopter's position controllers take it), the acceleration feed-forward `accel_enu` (or
/// none: ignored) and heading `yaw_enu`: yaw rate ignored, stamped with the state's time;
/// `None` when a value is not finite.
pub(super) fn position_target(
    p_enu: &Vec3,
    v_enu: &Vec3,
    accel_enu: Option<&Vec3>,
    yaw_enu: f64,
    boot_ms: u32,
    target_system: u8,
) -> Option<Msg> {
    let (p, v) = (enu_to_ned(p_enu), enu_to_ned(v_enu));
    let a = accel_enu.map(enu_to_ned);
    let yaw = crate::frames::yaw_enu_to_ned(yaw_enu);
    let finite = p.iter().chain(v.iter()).chain(a.iter().flat_map(|a| a.iter())).all(|x| x.is_finite());
    if !(finite && yaw.is_finite()) {
        return None;
    }
    use m::PositionTargetTypemask as T;
    let accel_ignored = T::POSITION_TARGET_TYPEMASK_AX_IGNORE
        | T::POSITION_TARGET_TYPEMASK_AY_IGNORE
        | T::POSITION_TARGET_TYPEMASK_AZ_IGNORE;
    let a = a.unwrap_or_else(Vec3::zeros);
    Some(Msg::Std(m::MavMessage::SET_POSITION_TARGET_LOCAL_NED(m::SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: boot_ms,
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        vx: v.x as f32,
        vy: v.y as f32,
        vz: v.z as f32,
        afx: a.x as f32,
        afy: a.y as f32,
        afz: a.z as f32,
        yaw: yaw as f32,
        yaw_rate: 0.0,
        type_mask: if accel_enu.is_some() { T::empty() } else { accel_ignored }
            | T::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
        target_system,
        target_component: 1,
        coordinate_frame: m::MavFrame::MAV_FRAME_LOCAL_NED,
    })))
}

impl super::Bridge {
    /// The setpoint `self.cfg.output` asks for, for state `e` chasing `target` over one
    /// control period of `dt_s` (`None` when anything is not finite).
    pub(super) fn setpoint(&mut self, e: &Estimate, target: &PositionTarget, dt: f64) -> Option<Msg> {
        match self.cfg.output {
            Output::Attitude => {
                let (r_d, w) = self.pilot.ctrl.attitude_target(&e.state, target, dt);
                let limits = Limits {
                    max_tilt_rad: self.cfg.max_tilt_rad,
                    tilt_rate_radps: self.cfg.tilt_rate_radps_for(self.cmd.profile),
                    hover_thrust: self.facts.hover_thrust,
                };
                let prev =
                    self.sent.attitude.filter(|(t, _)| *t < e.boot_ms).map(|(_, q)| Before { attitude: q, dt_s: dt });
                let sp =
                    attitude_target(&r_d, &w, self.pilot.model(), &limits, prev, e.boot_ms, self.cfg.target_system);
                sp.map(|(msg, q)| {
                    self.sent.attitude = Some((e.boot_ms, q));
                    msg
                })
            }
            Output::Position => {
                if !self.in_offboard() {
                    // Not flying it yet: the model starts where the vehicle is when it does.
                    self.pilot.reference.reset();
                }
                let (resync, trim) = (self.cfg.reference_resync_m, self.cfg.reference_trim_s);
                let bound = match self.facts.loss_reaction(&self.cfg) {
                    Some(Ok(reaction)) => Some(SpeedBound {
                        reaction,
                        margin_m: self.cfg.kill_margin_m,
                        range_m: self.cfg.apf.sensing_range_m,
                    }),
                    _ => None,
                };
                let input = StepInput {
                    here: &e.state,
                    readings: &self.obstacles.readings,
                    target,
                    dt_s: dt,
                    resync_m: resync,
                    trim_s: trim,
                    bound: bound.as_ref(),
                    position_std_m: e.position_std_m,
                };
                let r = self.pilot.reference.step(&mut self.pilot.ctrl, &input);
                let ff = self.cfg.accel_feed_forward;
                r.and_then(|s| {
                    let a = ff.then_some(&s.accel_mps2);
                    position_target(
                        &s.position_m,
                        &s.velocity_mps,
                        a,
                        target.yaw_rad,
                        e.boot_ms,
                        self.cfg.target_system,
                    )
                })
            }
            Output::Actuators => {
                let (_, w) = self.pilot.ctrl.attitude_target(&e.state, target, dt);
                let cmd = self.pilot.ctrl.cascade().attitude().motor_command(&w);
                motor_setpoint(cmd, self.pilot.model(), e.boot_ms, self.cfg.target_system)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tilt_is_limited_and_heading_kept() {
        let q = UnitQuaternion::from_euler_angles(0.9, 0.0, 0.4);
        let l = limit_tilt(&q, 0.6);
        let z = l * Vec3::z();
        assert!((z.z.acos() - 0.6).abs() < 1e-9);
        assert!((l.euler_angles().2 - 0.4).abs() < 1e-2);
        let small = UnitQuaternion::from_euler_angles(0.1, 0.0, 0.4);
        assert_eq!(limit_tilt(&small, 0.6), small);
    }

    #[test]
    fn regress_14_the_attitude_command_changes_no_faster_than_the_tilt_rate() {
        // Issue #14: the commanded pitch jumped between about -19 and +19 degrees from one
        // 20 ms setpoint to the next on ArduCopter.
        let model = Quadrotor::new(crate::vehicle::VehicleParams::cf2x());
        let w = Wrench { thrust_n: model.params().weight_n(), torque_nm: Vec3::zeros() };
        let limits = Limits { max_tilt_rad: 0.6, tilt_rate_radps: 3.0, hover_thrust: None };
        let back = UnitQuaternion::from_euler_angles(0.0, -0.33, 0.0);
        let forward = UnitQuaternion::from_euler_angles(0.0, 0.33, 0.0);
        let (_, q) = attitude_target(
            forward.to_rotation_matrix().matrix(),
            &w,
            &model,
            &limits,
            Some(Before { attitude: back, dt_s: 0.02 }),
            1,
            1,
        )
        .unwrap();
        assert!((back.angle_to(&q) - 0.06).abs() < 1e-9, "{} rad in 20 ms", back.angle_to(&q));
        // Unbounded without a rate, and without a previous command.
        let free = Limits { tilt_rate_radps: 0.0, ..limits };
        let (_, q) = attitude_target(
            forward.to_rotation_matrix().matrix(),
            &w,
            &model,
            &free,
            Some(Before { attitude: back, dt_s: 0.02 }),
            1,
            1,
        )
        .unwrap();
        assert!(q.angle_to(&forward) < 1e-9);
    }

    #[test]
    fn regress_14_thrust_is_scaled_by_the_autopilots_hover_thrust() {
        let model = Quadrotor::new(crate::vehicle::VehicleParams::cf2x());
        let w = Wrench { thrust_n: model.params().weight_n(), torque_nm: Vec3::zeros() };
        let thrust = |h: Option<f64>| {
            let limits = Limits { max_tilt_rad: 0.6, tilt_rate_radps: 0.0, hover_thrust: h };
            let (msg, _) = attitude_target(&Matrix3::identity(), &w, &model, &limits, None, 1, 1).unwrap();
            match msg {
                Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(a)) => f64::from(a.thrust),
                _ => unreachable!(),
            }
        };
        // Hovering: the model's own hover thrust without a word from the autopilot, the
        // autopilot's when it said (an ArduCopter SITL quad hovers near 0.39).
        assert!((thrust(None) - 1.0 / model.params().rotor.thrust_to_weight).abs() < 1e-6);
        assert!((thrust(Some(0.39)) - 0.39).abs() < 1e-6);
    }
}
