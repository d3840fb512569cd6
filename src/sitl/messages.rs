//! What goes in and out of a simulated autopilot besides raw messages: the commands it is
//! asked to run ([`Command`], COMMAND_LONG and COMMAND_INT alike), and what it wants sent
//! ([`Event`]): a message on one link, or on both links of the vehicle (STATUSTEXT,
//! MISSION_ITEM_REACHED, collisions).

use crate::wire::MavId;
use crate::wire::Msg;
use crate::wire::dialect::std_msgs as m;
use crate::wire::messages::statustext;

/// Something to send.
#[derive(Debug, Clone)]
pub(super) enum Event {
    /// On one link.
    Send {
        /// Link index.
        link: usize,
        /// Message.
        msg: Msg,
    },
    /// On both links of the vehicle.
    Both(Msg),
}

/// A STATUSTEXT on both links.
pub(super) fn say(ev: &mut Vec<Event>, severity: m::MavSeverity, text: &str) {
    ev.extend(statustext(severity, text).into_iter().map(Event::Both));
}

/// A command as COMMAND_LONG or COMMAND_INT carries it.
pub(super) struct Command {
    /// MAV_CMD.
    pub(super) id: m::MavCmd,
    /// param1..param7 (COMMAND_INT's x/y as degrees, z as is: PX4's `mavlink_receiver.cpp`
    /// copies z to param7 whatever the frame).
    pub(super) p: [f32; 7],
    /// Latitude and longitude (deg) at full precision: COMMAND_LONG's param5/param6,
    /// COMMAND_INT's x/y × 1e-7 (INT32_MAX in both: not given, NaN).
    pub(super) lat_lon: [f64; 2],
}

impl Command {
    /// A COMMAND_LONG.
    pub(super) fn long(c: &m::COMMAND_LONG_DATA) -> Self {
        let p = [c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7];
        Self { id: c.command, p, lat_lon: [f64::from(c.param5), f64::from(c.param6)] }
    }

    /// A COMMAND_INT (`None`: x and y both 0x7ff80000, a NaN cast to an integer, which PX4
    /// refuses with MAV_RESULT_DENIED).
    pub(super) fn int(c: &m::COMMAND_INT_DATA) -> Option<Self> {
        const NAN_AS_INT: i32 = 0x7ff8_0000;
        if c.x == NAN_AS_INT && c.y == NAN_AS_INT {
            return None;
        }
        let unset = c.x == i32::MAX && c.y == i32::MAX;
        let deg = |v: i32| if unset { f64::NAN } else { f64::from(v) * 1e-7 };
        let lat_lon = [deg(c.x), deg(c.y)];
        let p = [c.param1, c.param2, c.param3, c.param4, lat_lon[0] as f32, lat_lon[1] as f32, c.z];
        Some(Self { id: c.command, p, lat_lon })
    }
}

/// COMMAND_ACK of `command` for `peer`.
pub(super) fn command_ack(command: m::MavCmd, result: m::MavResult, peer: MavId) -> Msg {
    Msg::Std(m::MavMessage::COMMAND_ACK(m::COMMAND_ACK_DATA {
        command,
        result,
        progress: 0,
        result_param2: 0,
        target_system: peer.system,
        target_component: peer.component,
    }))
}
