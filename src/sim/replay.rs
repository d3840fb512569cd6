//! Open-loop motor replay: fly a motor schedule from a given initial state in free space
//! and record the trajectory at the control rate. The tool for checking the model against
//! flight logs or other simulators (`fieldpilot replay-motors`).
//!
//! Schedule CSV: a header `t_s,rpm1,rpm2,rpm3,rpm4` (or `pwm1..pwm4`), then one row per
//! command; `#` starts a comment line. Row k's command holds from its time until row
//! k+1's (zero-order hold, switched at physics-step resolution); the run ends at the last
//! row's time. Times start at 0 or later (before the first row the first command holds) and
//! never decrease.

use crate::frames::{attitude_enu_flu_to_ned_frd, attitude_ned_frd_to_enu_flu, enu_to_ned, flu_to_frd};
use crate::math::{Vec3, euler_zyx, quaternion_from_euler_zyx};
use crate::sim::SimConfig;
use crate::vehicle::{MotorCommand, Quadrotor, RigidBodyState};
use std::fmt::Write as _;

/// Which frame the initial state is given in and the trajectory is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OutputFrame {
    /// The paper's frames: world ENU, body FLU (z up).
    #[default]
    EnuFlu,
    /// MAVLink's: LOCAL_NED, BODY_FRD (z down), as PX4 logs them.
    NedFrd,
}

/// A schedule parse error, with its line number (1-based).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("schedule line {line}: {reason}")]
pub struct ScheduleError {
    /// 1-based line.
    pub line: usize,
    /// What is wrong.
    pub reason: String,
}

/// A parsed motor schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// `(time_s, command)`, times non-decreasing.
    pub rows: Vec<(f64, MotorCommand)>,
}

impl Schedule {
    /// Parses the CSV text.
    ///
    /// # Errors
    /// [`ScheduleError`] naming the line for a bad header, a wrong column count, a value
    /// that is not a finite number, a negative or decreasing time, or an empty schedule.
    pub fn parse(text: &str) -> Result<Self, ScheduleError> {
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let (hline, header) = lines.next().ok_or(ScheduleError { line: 1, reason: "empty schedule".into() })?;
        let cols: Vec<String> = header.split(',').map(|c| c.trim().to_ascii_lowercase()).collect();
        let bad_header = || ScheduleError {
            line: hline,
            reason: format!("header must be `t_s,rpm1,rpm2,rpm3,rpm4` or `t_s,pwm1,pwm2,pwm3,pwm4` (got `{header}`)"),
        };
        if cols.len() != 5 || !cols[0].starts_with('t') {
            return Err(bad_header());
        }
        let is_rpm = cols[1..].iter().enumerate().all(|(i, c)| *c == format!("rpm{}", i + 1));
        let is_pwm = cols[1..].iter().enumerate().all(|(i, c)| *c == format!("pwm{}", i + 1));
        if !is_rpm && !is_pwm {
            return Err(bad_header());
        }
        let mut rows: Vec<(f64, MotorCommand)> = Vec::new();
        for (line, l) in lines {
            let vals: Vec<&str> = l.split(',').map(str::trim).collect();
            if vals.len() != 5 {
                return Err(ScheduleError { line, reason: format!("expected 5 columns, found {}", vals.len()) });
            }
            let mut nums = [0.0; 5];
            for (k, v) in vals.iter().enumerate() {
                nums[k] = v.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| ScheduleError {
                    line,
                    reason: format!("column {} (`{v}`) is not a finite number", k + 1),
                })?;
            }
            let t = nums[0];
            if t < 0.0 {
                return Err(ScheduleError { line, reason: format!("time {t} is negative") });
            }
            if let Some((prev, _)) = rows.last()
                && t < *prev
            {
                return Err(ScheduleError { line, reason: format!("time {t} is before the previous row's {prev}") });
            }
            let m = [nums[1], nums[2], nums[3], nums[4]];
            rows.push((t, if is_rpm { MotorCommand::Rpm(m) } else { MotorCommand::Pwm(m) }));
        }
        if rows.is_empty() {
            return Err(ScheduleError { line: hline, reason: "no command rows after the header".into() });
        }
        Ok(Self { rows })
    }

    /// The command in force at time `t` (the last row with time ≤ t; the first row before it).
    pub fn command_at(&self, t: f64) -> MotorCommand {
        let k = self.rows.partition_point(|(rt, _)| *rt <= t);
        self.rows[k.saturating_sub(1)].1
    }

    /// Time of the last row (s).
    pub fn end_s(&self) -> f64 {
        self.rows.last().map_or(0.0, |r| r.0)
    }
}

/// Initial state for a replay, in the replay's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialState {
    /// Position (m).
    pub position_m: Vec3,
    /// Velocity (m/s).
    pub velocity_mps: Vec3,
    /// Roll, pitch, yaw, z-y-x (rad).
    pub euler_rad: Vec3,
    /// Body rates (rad/s).
    pub body_rate_radps: Vec3,
    /// Rotor speeds (rpm); `None` = the steady state of the first command.
    pub rotor_rpm: Option<[f64; 4]>,
}

impl Default for InitialState {
    fn default() -> Self {
        Self {
            position_m: Vec3::zeros(),
            velocity_mps: Vec3::zeros(),
            euler_rad: Vec3::zeros(),
            body_rate_radps: Vec3::zeros(),
            rotor_rpm: None,
        }
    }
}

impl InitialState {
    /// Sets one `key=v1,v2,…` item (keys: position, velocity, euler, rates, rpm).
    ///
    /// # Errors
    /// A message for an unknown key, a wrong count or a non-finite number.
    pub fn set(&mut self, item: &str) -> Result<(), String> {
        let (key, vals) = item.split_once('=').ok_or_else(|| format!("`{item}`: expected key=v1,v2,..."))?;
        let nums: Vec<f64> = vals
            .split(',')
            .map(|v| v.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect::<Option<_>>()
            .ok_or_else(|| format!("`{item}`: values must be finite numbers"))?;
        let v3 = || -> Result<Vec3, String> {
            if nums.len() == 3 {
                Ok(Vec3::new(nums[0], nums[1], nums[2]))
            } else {
                Err(format!("`{key}` takes 3 values, got {}", nums.len()))
            }
        };
        match key.trim() {
            "position" => self.position_m = v3()?,
            "velocity" => self.velocity_mps = v3()?,
            "euler" => self.euler_rad = v3()?,
            "rates" => self.body_rate_radps = v3()?,
            "rpm" => {
                if nums.len() != 4 {
                    return Err(format!("`rpm` takes 4 values, got {}", nums.len()));
                }
                self.rotor_rpm = Some([nums[0], nums[1], nums[2], nums[3]]);
            }
            k => return Err(format!("unknown initial-state key `{k}` (position, velocity, euler, rates, rpm)")),
        }
        Ok(())
    }

    /// The state in the paper's frames.
    fn to_state(self, frame: OutputFrame, first_rpm: [f64; 4]) -> RigidBodyState {
        let q = quaternion_from_euler_zyx(self.euler_rad.x, self.euler_rad.y, self.euler_rad.z);
        let rotor_rpm = self.rotor_rpm.unwrap_or(first_rpm);
        match frame {
            OutputFrame::EnuFlu => RigidBodyState {
                position_m: self.position_m,
                velocity_mps: self.velocity_mps,
                attitude: q,
                body_rate_radps: self.body_rate_radps,
                rotor_rpm,
            },
            OutputFrame::NedFrd => RigidBodyState {
                position_m: enu_to_ned(&self.position_m),
                velocity_mps: enu_to_ned(&self.velocity_mps),
                attitude: attitude_ned_frd_to_enu_flu(&q),
                body_rate_radps: flu_to_frd(&self.body_rate_radps),
                rotor_rpm,
            },
        }
    }
}

/// One output row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryRow {
    /// Time (s).
    pub time_s: f64,
    /// State in the paper's frames.
    pub state: RigidBodyState,
}

/// Flies `schedule` open loop from `init` and returns the state at every control step
/// from t = 0 to the last row's time.
///
/// # Errors
/// A message when a command is not finite (cannot happen for a parsed schedule).
pub fn replay(
    model: &Quadrotor,
    config: SimConfig,
    schedule: &Schedule,
    init: InitialState,
    frame: OutputFrame,
) -> Result<Vec<TrajectoryRow>, String> {
    let p = model.params();
    let first = schedule.rows[0].1.steady_state_rpm(p).map_err(|e| e.to_string())?;
    let mut s = init.to_state(frame, first);
    let steps = (schedule.end_s() * f64::from(config.control_hz()) + 1e-9).floor() as u64;
    let sub = u64::from(config.substeps());
    let dt = config.physics_dt();
    let mut rows = Vec::with_capacity(steps as usize + 1);
    rows.push(TrajectoryRow { time_s: 0.0, state: s });
    let mut physics_step: u64 = 0;
    for k in 1..=steps {
        for _ in 0..sub {
            let t = physics_step as f64 * dt;
            let rpm = schedule.command_at(t + 1e-12).steady_state_rpm(p).map_err(|e| e.to_string())?;
            s = model.step(&s, &rpm, dt);
            physics_step += 1;
        }
        rows.push(TrajectoryRow { time_s: k as f64 * config.control_dt(), state: s });
    }
    Ok(rows)
}

/// The trajectory as CSV in `frame`; column names carry the frame and unit.
pub fn to_csv(rows: &[TrajectoryRow], frame: OutputFrame) -> String {
    let (w, b) = match frame {
        OutputFrame::EnuFlu => ("enu", "flu"),
        OutputFrame::NedFrd => ("ned", "frd"),
    };
    let mut out = format!(
        "t_s,x_{w}_m,y_{w}_m,z_{w}_m,qw,qx,qy,qz,roll_rad,pitch_rad,yaw_rad,vx_{w}_mps,vy_{w}_mps,vz_{w}_mps,\
         p_{b}_radps,q_{b}_radps,r_{b}_radps,rpm1,rpm2,rpm3,rpm4\n"
    );
    for r in rows {
        let s = &r.state;
        let (p, v, q, wb) = match frame {
            OutputFrame::EnuFlu => (s.position_m, s.velocity_mps, s.attitude, s.body_rate_radps),
            OutputFrame::NedFrd => (
                enu_to_ned(&s.position_m),
                enu_to_ned(&s.velocity_mps),
                attitude_enu_flu_to_ned_frd(&s.attitude),
                flu_to_frd(&s.body_rate_radps),
            ),
        };
        let (roll, pitch, yaw) = euler_zyx(&q);
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.time_s,
            p.x,
            p.y,
            p.z,
            q.w,
            q.i,
            q.j,
            q.k,
            roll,
            pitch,
            yaw,
            v.x,
            v.y,
            v.z,
            wb.x,
            wb.y,
            wb.z,
            s.rotor_rpm[0],
            s.rotor_rpm[1],
            s.rotor_rpm[2],
            s.rotor_rpm[3]
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_table_of_valid_and_invalid_inputs() {
        let ok = "# comment\nt_s,rpm1,rpm2,rpm3,rpm4\n0,1,2,3,4\n0.5, 5,6,7,8\n";
        let s = Schedule::parse(ok).unwrap();
        assert_eq!(s.rows.len(), 2);
        assert_eq!(s.command_at(0.49), MotorCommand::Rpm([1.0, 2.0, 3.0, 4.0]));
        assert_eq!(s.command_at(0.5), MotorCommand::Rpm([5.0, 6.0, 7.0, 8.0]));
        assert!(matches!(
            Schedule::parse("time,PWM1,PWM2,PWM3,PWM4\n0,1,1,1,1").unwrap().rows[0].1,
            MotorCommand::Pwm(_)
        ));
        let bad = [
            ("", 1, "empty"),
            ("t_s,rpm1,rpm2,rpm3\n", 1, "header"),
            ("t_s,rpm1,pwm2,rpm3,rpm4\n0,1,1,1,1", 1, "header"),
            ("t_s,rpm1,rpm2,rpm3,rpm4\n", 1, "no command rows"),
            ("t_s,rpm1,rpm2,rpm3,rpm4\n0,1,1,1\n", 2, "5 columns"),
            ("t_s,rpm1,rpm2,rpm3,rpm4\n0,1,nan,1,1\n", 2, "finite"),
            ("t_s,rpm1,rpm2,rpm3,rpm4\n0,1,x,1,1\n", 2, "finite"),
            ("t_s,rpm1,rpm2,rpm3,rpm4\n-1,1,1,1,1\n", 2, "negative"),
            ("t_s,rpm1,rpm2,rpm3,rpm4\n1,1,1,1,1\n# c\n0.5,1,1,1,1\n", 4, "before"),
        ];
        for (text, line, what) in bad {
            let e = Schedule::parse(text).unwrap_err();
            assert_eq!(e.line, line, "{text:?}: {e}");
            assert!(e.reason.contains(what), "{text:?}: {e}");
        }
    }

    #[test]
    fn initial_state_items() {
        let mut i = InitialState::default();
        i.set("position=1,2,3").unwrap();
        i.set("rpm=1,2,3,4").unwrap();
        assert_eq!(i.position_m, Vec3::new(1.0, 2.0, 3.0));
        assert!(i.set("position=1,2").is_err());
        assert!(i.set("speed=1,2,3").is_err());
        assert!(i.set("euler=1,inf,0").is_err());
        assert!(i.set("euler").is_err());
    }

    #[test]
    fn ned_initial_state_is_the_same_physical_state() {
        // 1 m north and 2 m up in NED is (x=0, y=1, z=2) in ENU.
        let mut i = InitialState::default();
        i.set("position=1,0,-2").unwrap();
        i.set("euler=0,0.1,0").unwrap();
        let s = i.to_state(OutputFrame::NedFrd, [0.0; 4]);
        assert!((s.position_m - Vec3::new(0.0, 1.0, 2.0)).norm() < 1e-15);
        let (_, pitch, yaw) = euler_zyx(&s.attitude);
        assert!((pitch + 0.1).abs() < 1e-12 && (yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }
}
