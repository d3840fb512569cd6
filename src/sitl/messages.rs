//! What goes in and out of a simulated autopilot besides raw messages: the commands it is
//! asked to run ([`Command`], COMMAND_LONG and COMMAND_INT alike), and what it wants sent
//! ([`Event`]): a message on one link, or on both links of the vehicle (STATUSTEXT,
//! MISSION_ITEM_REACHED, collisions).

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
    ev.push(Event::Both(statustext(severity, text)));
}

/// A command as COMMAND_LONG or COMMAND_INT carries it.
pub(super) struct Command {
    /// MAV_CMD.
    pub(super) id: m::MavCmd,
    /// param1..param7 (COMMAND_INT's x/y as degrees, z as is).
    pub(super) p: [f32; 7],
}
