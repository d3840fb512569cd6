//! What the simulated autopilots want sent: a message on one link, or on both links of the
//! vehicle (STATUSTEXT, MISSION_ITEM_REACHED, collisions).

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
