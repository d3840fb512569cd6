//! The simulated autopilot's parameters: the PX4 names clients use, with PX4's meaning,
//! plus the simulator's own (`SIM_*`), and the parameter microservice over them
//! (PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET → PARAM_VALUE). Values are f32 as
//! PARAM_VALUE carries them; integer parameters are sent bytewise (the int32 bits in the
//! float field), as PX4 does.

use super::stats::SitlStats;
use crate::wire::Msg;
use crate::wire::dialect::std_msgs as m;
use crate::wire::messages::statustext;

/// One parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Param {
    /// Name (≤ 16 characters).
    pub name: &'static str,
    /// Current value.
    pub value: f32,
    /// Smallest accepted value.
    pub min: f32,
    /// Largest accepted value.
    pub max: f32,
    /// True for MAV_PARAM_TYPE_INT32 (sent bytewise), false for REAL32.
    pub int: bool,
    /// True when clients may not change it.
    pub read_only: bool,
}

/// Why a PARAM_SET was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// No such parameter.
    #[error("no parameter {0}")]
    Unknown(String),
    /// Read-only.
    #[error("{0} is read-only")]
    ReadOnly(&'static str),
    /// Out of range or not finite.
    #[error("{name} = {value} is outside [{min}, {max}]")]
    Range {
        /// Name.
        name: &'static str,
        /// Value asked for.
        value: f32,
        /// Bounds.
        min: f32,
        /// Bounds.
        max: f32,
    },
}

/// The parameter table, in a fixed order (the PARAM_VALUE index).
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    table: Vec<Param>,
}

const fn real(name: &'static str, value: f32, min: f32, max: f32) -> Param {
    Param { name, value, min, max, int: false, read_only: false }
}

const fn int(name: &'static str, value: f32, min: f32, max: f32) -> Param {
    Param { name, value, min, max, int: true, read_only: false }
}

impl Params {
    /// PX4's defaults where PX4 has the parameter (PX4's `*_params.yaml` of the navigator,
    /// commander and multicopter position controller), except where a 27 g Crazyflie needs
    /// other values (marked "CF2:"), `sysid` for MAV_SYS_ID and `hover_thrust` (normalised)
    /// for MPC_THR_HOVER.
    pub fn new(sysid: u8, hover_thrust: f32) -> Self {
        let table = vec![
            Param { read_only: true, ..int("MAV_SYS_ID", f32::from(sysid), 1.0, 255.0) },
            Param { read_only: true, ..int("MAV_COMP_ID", 1.0, 1.0, 1.0) },
            Param { read_only: true, ..int("MAV_TYPE", 2.0, 2.0, 2.0) },
            // Takeoff altitude above home (the ceiling of a room limits it, see `flight`).
            real("MIS_TAKEOFF_ALT", 2.5, 0.0, 80.0),
            // Warning only in PX4 (no effect on mission validity).
            real("MIS_DIST_1WP", 10_000.0, -1.0, 100_000.0),
            int("MIS_TKO_LAND_REQ", 0.0, 0.0, 4.0),
            real("MIS_YAW_TMT", 10.0, -1.0, 60.0),
            real("MIS_YAW_ERR", 12.0, 0.0, 90.0),
            real("COM_OF_LOSS_T", 1.0, 0.0, 60.0),
            // Data link (GCS heartbeat) loss: PX4's defaults and range; NAV_DLL_ACT 0..3 here
            // (disabled, Hold, Return, Land).
            real("COM_DL_LOSS_T", 10.0, 5.0, 300.0),
            int("NAV_DLL_ACT", 0.0, 0.0, 3.0),
            int("COM_OBL_RC_ACT", 5.0, 5.0, 5.0),
            // MAV_CMD_INJECT_FAILURE is denied unless this is 1 (PX4's default 0).
            int("SYS_FAILURE_EN", 0.0, 0.0, 1.0),
            real("COM_DISARM_LAND", 2.0, -1.0, 20.0),
            real("COM_DISARM_PRFLT", 10.0, -1.0, 30.0),
            // CF2: PX4's NAV_ACC_RAD is 10 m for full-size vehicles; 0.3 m suits a Crazyflie.
            real("NAV_ACC_RAD", 0.3, 0.05, 200.0),
            real("NAV_MC_ALT_RAD", 0.8, 0.05, 200.0),
            // CF2: PX4 cruises at 5 m/s up to 12; the paper's v̄ = 2 m/s is this vehicle's bound,
            // 1 m/s a safe cruise.
            real("MPC_XY_CRUISE", 1.0, 0.1, 2.0),
            real("MPC_XY_VEL_MAX", 2.0, 0.1, 2.0),
            // CF2: PX4 climbs at 3 m/s and descends at 1.
            real("MPC_Z_VEL_MAX_UP", 1.0, 0.2, 2.0),
            real("MPC_Z_VEL_MAX_DN", 0.7, 0.2, 2.0),
            // CF2: PX4 lands at 0.7 m/s; descents slow from MPC_Z_VEL_MAX_DN at MPC_LAND_ALT1
            // to MPC_LAND_SPEED at MPC_LAND_ALT2 above the ground (PX4's defaults).
            real("MPC_LAND_SPEED", 0.5, 0.2, 1.0),
            real("MPC_LAND_ALT1", 10.0, 0.0, 122.0),
            real("MPC_LAND_ALT2", 5.0, 0.0, 122.0),
            // Heading in auto modes: 0 towards the waypoint (PX4's default), 1 towards home,
            // 2 away from home, 3 along the trajectory (as 0 here); the rate limit.
            int("MPC_YAW_MODE", 0.0, 0.0, 3.0),
            real("MPC_YAWRAUTO_MAX", 45.0, 5.0, 360.0),
            // Return (PX4's navigator/rtl_params.yaml); a room's ceiling limits the altitude.
            real("RTL_RETURN_ALT", 60.0, 0.0, 150.0),
            real("RTL_DESCEND_ALT", 30.0, 0.0, 100.0),
            real("RTL_LAND_DELAY", 0.0, -1.0, 300.0),
            real("RTL_MIN_DIST", 10.0, 0.5, 100.0),
            int("RTL_CONE_ANG", 45.0, 0.0, 90.0),
            // 0: the closest of home and the rally points (PX4's default; the only type here).
            int("RTL_TYPE", 0.0, 0.0, 0.0),
            // Geofence (PX4's navigator/geofence_params.yaml): 0 none, 1 warning, 2 Hold,
            // 3 Return, 4 terminate, 5 Land.
            int("GF_ACTION", 2.0, 0.0, 5.0),
            real("GF_MAX_HOR_DIST", 0.0, 0.0, 10_000.0),
            real("GF_MAX_VER_DIST", 0.0, 0.0, 10_000.0),
            Param { read_only: true, ..real("MPC_THR_HOVER", hover_thrust, 0.0, 1.0) },
            int("MAV_FWDEXTSP", 1.0, 0.0, 1.0),
            // fieldpilot's own: 0 = DRL cascade (the paper), 1 = SE(3), for the sim's own flying.
            int("SIM_CONTROLLER", 0.0, 0.0, 1.0),
            // Range noise of the simulated 72-sector proximity sensor (m, 1 sigma).
            real("SIM_PRX_NOISE", 0.0, 0.0, 0.5),
            // PX4 SIH's wind (`simulator_sih/sih.cpp`: apparent velocity = v + (SIH_WIND_N,
            // SIH_WIND_E, 0)): the speed of the wind blowing from the north and from the east
            // (m/s); changed in flight, the wind changes (issue #28).
            real("SIH_WIND_N", 0.0, -30.0, 30.0),
            real("SIH_WIND_E", 0.0, -30.0, 30.0),
            // fieldpilot's own: the Dryden gusts' rms along the wind, sigma_u (m/s); -1 = from
            // the wind speed as MIL-HDBK-1797 has it (about 0.2 x the speed at 2.5 m).
            real("SIM_GUST", -1.0, -1.0, 10.0),
        ];
        Self { table }
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.table.len()
    }

    /// True when empty (never).
    pub fn is_empty(&self) -> bool {
        self.table.is_empty()
    }

    /// Parameter `i` in table order.
    pub fn at(&self, i: usize) -> Option<&Param> {
        self.table.get(i)
    }

    /// Index of `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.table.iter().position(|p| p.name == name)
    }

    /// Value of `name`; panics on a name not in the table (a programming error).
    pub fn get(&self, name: &str) -> f32 {
        match self.index_of(name) {
            Some(i) => self.table[i].value,
            None => panic!("parameter {name} is not in the table"),
        }
    }

    /// Sets `name` after checking range and writability; returns its index.
    ///
    /// # Errors
    /// [`ParamError`].
    pub fn set(&mut self, name: &str, value: f32) -> Result<usize, ParamError> {
        let i = self.index_of(name).ok_or_else(|| ParamError::Unknown(name.to_string()))?;
        let p = &mut self.table[i];
        if p.read_only {
            return Err(ParamError::ReadOnly(p.name));
        }
        if !(value.is_finite() && value >= p.min && value <= p.max) {
            return Err(ParamError::Range { name: p.name, value, min: p.min, max: p.max });
        }
        p.value = if p.int { value.round() } else { value };
        Ok(i)
    }

    /// The float PARAM_VALUE carries for parameter `i` (int32 bits for integers).
    pub fn wire_value(&self, i: usize) -> f32 {
        let p = &self.table[i];
        if p.int { f32::from_bits((p.value as i32).cast_unsigned()) } else { p.value }
    }

    /// Decodes a PARAM_SET value for parameter `i` (bytewise for integers, as PX4 and
    /// MAVSDK send them; a float that is already a small integer is also accepted).
    pub fn from_wire(&self, i: usize, v: f32) -> f32 {
        if self.table[i].int {
            let bits = v.to_bits().cast_signed();
            // Bytewise ints are tiny denormals as floats; a plain float (C-cast sender) is not.
            if v.is_finite() && v.abs() >= 1.0e-30 { v } else { bits as f32 }
        } else {
            v
        }
    }
}

impl Params {
    /// PARAM_VALUE of parameter `i`.
    pub fn value_message(&self, i: usize) -> Msg {
        let p = self.table[i];
        let mut id = [0u8; 16];
        for (b, c) in id.iter_mut().zip(p.name.bytes()) {
            *b = c;
        }
        Msg::Std(m::MavMessage::PARAM_VALUE(m::PARAM_VALUE_DATA {
            param_value: self.wire_value(i),
            param_count: self.table.len() as u16,
            param_index: i as u16,
            param_id: id.into(),
            param_type: if p.int {
                m::MavParamType::MAV_PARAM_TYPE_INT32
            } else {
                m::MavParamType::MAV_PARAM_TYPE_REAL32
            },
        }))
    }

    /// The parameter microservice: answers PARAM_REQUEST_LIST, PARAM_REQUEST_READ and
    /// PARAM_SET (with the value in force after it, as PX4 does, and a STATUSTEXT saying why
    /// a set was refused) into `out`. Other messages are ignored.
    pub fn handle(&mut self, msg: &Msg, out: &mut Vec<Msg>, st: &mut SitlStats) {
        match msg {
            Msg::Std(m::MavMessage::PARAM_REQUEST_LIST(_)) => {
                out.extend((0..self.table.len()).map(|i| self.value_message(i)));
            }
            Msg::Std(m::MavMessage::PARAM_REQUEST_READ(r)) => {
                let idx = if r.param_index >= 0 {
                    Some(r.param_index as usize).filter(|i| *i < self.table.len())
                } else {
                    r.param_id.to_str().ok().and_then(|n| self.index_of(n))
                };
                if let Some(i) = idx {
                    out.push(self.value_message(i));
                }
            }
            Msg::Std(m::MavMessage::PARAM_SET(s)) => {
                let name = s.param_id.to_str().unwrap_or("").to_string();
                let Some(i) = self.index_of(&name) else {
                    st.refused_params += 1;
                    out.extend(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, &format!("Param rejected: no {name}")));
                    return;
                };
                let v = self.from_wire(i, s.param_value);
                if let Err(e) = self.set(&name, v) {
                    st.refused_params += 1;
                    out.extend(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, &format!("Param rejected: {e}")));
                }
                // PX4 answers with the (possibly unchanged) value either way.
                out.push(self.value_message(i));
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_checks_names_ranges_and_read_only_and_ints_go_bytewise() {
        let mut p = Params::new(3, 0.45);
        assert_eq!(p.get("MAV_SYS_ID"), 3.0);
        assert!(p.set("MIS_TAKEOFF_ALT", 1.5).is_ok());
        assert_eq!(p.get("MIS_TAKEOFF_ALT"), 1.5);
        assert!(matches!(p.set("MIS_TAKEOFF_ALT", f32::NAN), Err(ParamError::Range { .. })));
        assert!(matches!(p.set("MIS_TAKEOFF_ALT", 100.0), Err(ParamError::Range { .. })));
        assert_eq!(p.get("RTL_RETURN_ALT"), 60.0, "PX4's default");
        assert!(matches!(p.set("MAV_SYS_ID", 4.0), Err(ParamError::ReadOnly(_))));
        assert!(matches!(p.set("NO_SUCH", 1.0), Err(ParamError::Unknown(_))));
        let i = p.index_of("MAV_SYS_ID").unwrap();
        assert_eq!(p.wire_value(i).to_bits(), 3);
        let c = p.index_of("SIM_CONTROLLER").unwrap();
        assert_eq!(p.from_wire(c, f32::from_bits(1)), 1.0, "bytewise int");
        assert_eq!(p.from_wire(c, 1.0), 1.0, "C-cast int");
    }
}
