//! The autopilot's side of the MAVLink mission protocol (mavlink.io "Mission Protocol"):
//! uploads (MISSION_COUNT → MISSION_REQUEST_INT per item → MISSION_ACK), downloads
//! (MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_ITEM_INT per request), clearing and the
//! current item, with the mission as PX4 stores it. Pure: messages in, messages out, and what
//! changed for the flight to react to.
//!
//! Superseded messages (MISSION_ITEM, MISSION_REQUEST, MISSION_SET_CURRENT) are still sent by
//! QGC, pymavlink and MAVSDK versions in use, and PX4 still accepts them.
#![allow(deprecated)]

use super::stats::SitlStats;
use crate::mission::{self, MissionItem};
use crate::wire::Msg;
use crate::wire::dialect::std_msgs as m;
use crate::wire::messages::statustext;
use num_traits::FromPrimitive;

/// An upload in progress.
#[derive(Debug, Clone)]
struct Upload {
    count: u16,
    items: Vec<MissionItem>,
    link: usize,
    peer: (u8, u8),
}

/// What a protocol message changed, for the autopilot to act on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Change {
    /// A new mission replaced the old one (restart from item 0).
    Replaced,
    /// The mission was cleared.
    Cleared,
    /// MISSION_SET_CURRENT moved the current item.
    CurrentSet,
}

/// The stored mission and the protocol state.
#[derive(Debug, Clone, Default)]
pub(super) struct MissionStore {
    /// Items in order.
    pub(super) items: Vec<MissionItem>,
    /// The current item (MISSION_CURRENT.seq).
    pub(super) current: u16,
    /// Every item was reached.
    pub(super) complete: bool,
    /// The mission has been flown at least in part since it was uploaded.
    pub(super) started: bool,
    /// MISSION_CURRENT must go out at the next telemetry (the current item changed).
    pub(super) dirty: bool,
    upload: Option<Upload>,
}

pub(super) fn mission_ack(result: m::MavMissionResult, peer: (u8, u8)) -> Msg {
    Msg::Std(m::MavMessage::MISSION_ACK(m::MISSION_ACK_DATA {
        target_system: peer.0,
        target_component: peer.1,
        mavtype: result,
        mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    }))
}

fn request_int(seq: u16, peer: (u8, u8)) -> Msg {
    Msg::Std(m::MavMessage::MISSION_REQUEST_INT(m::MISSION_REQUEST_INT_DATA {
        seq,
        target_system: peer.0,
        target_component: peer.1,
        mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
    }))
}

impl MissionStore {
    /// A fresh store: no mission, MISSION_CURRENT due.
    pub(super) fn new() -> Self {
        Self { dirty: true, ..Self::default() }
    }

    /// Restarts the mission at item `first`.
    pub(super) fn restart_at(&mut self, first: u16) {
        self.current = first;
        self.complete = false;
        self.dirty = true;
    }

    /// Handles one mission-protocol message from `peer` on `link`; answers go in `out` (for
    /// that link). Returns what changed, or `None` (also for messages that are not the
    /// mission protocol's).
    pub(super) fn handle(
        &mut self,
        msg: &Msg,
        link: usize,
        peer: (u8, u8),
        out: &mut Vec<Msg>,
        st: &mut SitlStats,
    ) -> Option<Change> {
        match msg {
            Msg::Std(m::MavMessage::MISSION_COUNT(c)) => self.count(c, link, peer, out),
            Msg::Std(m::MavMessage::MISSION_ITEM_INT(d)) => self.item(MissionItem::from(d), d.seq, link, peer, out, st),
            Msg::Std(m::MavMessage::MISSION_ITEM(d)) => {
                let item = MissionItem {
                    command: d.command as u16,
                    frame: d.frame as u8,
                    params: [d.param1, d.param2, d.param3, d.param4],
                    x: (f64::from(d.x) * 1e7).round() as i32,
                    y: (f64::from(d.y) * 1e7).round() as i32,
                    z: d.z,
                    autocontinue: d.autocontinue != 0,
                };
                self.item(item, d.seq, link, peer, out, st)
            }
            Msg::Std(m::MavMessage::MISSION_REQUEST_LIST(r)) => {
                // Fence and rally: none stored, an empty list.
                let mission = r.mission_type == m::MavMissionType::MAV_MISSION_TYPE_MISSION;
                out.push(Msg::Std(m::MavMessage::MISSION_COUNT(m::MISSION_COUNT_DATA {
                    count: if mission { self.items.len() as u16 } else { 0 },
                    target_system: peer.0,
                    target_component: peer.1,
                    mission_type: r.mission_type,
                    opaque_id: 0,
                })));
                None
            }
            Msg::Std(m::MavMessage::MISSION_REQUEST_INT(r)) => {
                self.send_item(r.seq, r.mission_type, peer, out);
                None
            }
            Msg::Std(m::MavMessage::MISSION_REQUEST(r)) => {
                self.send_item(r.seq, r.mission_type, peer, out);
                None
            }
            Msg::Std(m::MavMessage::MISSION_CLEAR_ALL(c)) => {
                let ours = c.mission_type == m::MavMissionType::MAV_MISSION_TYPE_MISSION
                    || c.mission_type == m::MavMissionType::MAV_MISSION_TYPE_ALL;
                out.push(mission_ack(m::MavMissionResult::MAV_MISSION_ACCEPTED, peer));
                ours.then(|| {
                    self.items.clear();
                    self.current = 0;
                    self.started = false;
                    self.complete = false;
                    self.dirty = true;
                    Change::Cleared
                })
            }
            Msg::Std(m::MavMessage::MISSION_SET_CURRENT(s)) => {
                self.dirty = true;
                if usize::from(s.seq) < self.items.len() {
                    self.current = s.seq;
                    self.complete = false;
                    Some(Change::CurrentSet)
                } else {
                    out.push(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, "MISSION_SET_CURRENT: no such item"));
                    None
                }
            }
            _ => None,
        }
    }

    fn count(&mut self, c: &m::MISSION_COUNT_DATA, link: usize, peer: (u8, u8), out: &mut Vec<Msg>) -> Option<Change> {
        if c.mission_type != m::MavMissionType::MAV_MISSION_TYPE_MISSION {
            // No fences or rally points in this sim.
            out.push(mission_ack(m::MavMissionResult::MAV_MISSION_UNSUPPORTED, peer));
            return None;
        }
        if c.count > mission::MAX_ITEMS {
            out.push(mission_ack(m::MavMissionResult::MAV_MISSION_NO_SPACE, peer));
            return None;
        }
        if c.count == 0 {
            self.items.clear();
            self.current = 0;
            self.dirty = true;
            out.push(mission_ack(m::MavMissionResult::MAV_MISSION_ACCEPTED, peer));
            return None;
        }
        self.upload = Some(Upload { count: c.count, items: Vec::with_capacity(usize::from(c.count)), link, peer });
        out.push(request_int(0, peer));
        None
    }

    fn item(
        &mut self,
        item: MissionItem,
        seq: u16,
        link: usize,
        peer: (u8, u8),
        out: &mut Vec<Msg>,
        st: &mut SitlStats,
    ) -> Option<Change> {
        // An item outside an upload: PX4 ignores it.
        let up = self.upload.as_mut()?;
        if up.link != link || up.peer != peer {
            out.push(mission_ack(m::MavMissionResult::MAV_MISSION_DENIED, peer));
            return None;
        }
        let expected = up.items.len() as u16;
        if seq != expected {
            if seq < expected {
                // A duplicate (our request crossed their resend): ask again for the next one.
                out.push(request_int(expected, peer));
            } else {
                st.refused_mission_items += 1;
                self.upload = None;
                out.push(mission_ack(m::MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, peer));
            }
            return None;
        }
        if let Err(e) = item.validate() {
            st.refused_mission_items += 1;
            self.upload = None;
            let result = m::MavMissionResult::from_u8(e.code()).unwrap_or(m::MavMissionResult::MAV_MISSION_ERROR);
            out.push(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, &format!("Mission item {seq} rejected: {e}")));
            out.push(mission_ack(result, peer));
            return None;
        }
        up.items.push(item);
        if up.items.len() < usize::from(up.count) {
            out.push(request_int(up.items.len() as u16, peer));
            return None;
        }
        let items = std::mem::take(&mut up.items);
        self.upload = None;
        self.items = items;
        self.current = 0;
        self.complete = false;
        self.started = false;
        self.dirty = true;
        out.push(mission_ack(m::MavMissionResult::MAV_MISSION_ACCEPTED, peer));
        Some(Change::Replaced)
    }

    fn send_item(&self, seq: u16, mission_type: m::MavMissionType, peer: (u8, u8), out: &mut Vec<Msg>) {
        let Some(it) =
            self.items.get(usize::from(seq)).filter(|_| mission_type == m::MavMissionType::MAV_MISSION_TYPE_MISSION)
        else {
            out.push(mission_ack(m::MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, peer));
            return;
        };
        out.push(Msg::Std(m::MavMessage::MISSION_ITEM_INT(m::MISSION_ITEM_INT_DATA {
            param1: it.params[0],
            param2: it.params[1],
            param3: it.params[2],
            param4: it.params[3],
            x: it.x,
            y: it.y,
            z: it.z,
            seq,
            command: m::MavCmd::from_u16(it.command).unwrap_or(m::MavCmd::MAV_CMD_NAV_WAYPOINT),
            target_system: peer.0,
            target_component: peer.1,
            frame: m::MavFrame::from_u8(it.frame).unwrap_or(m::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT),
            current: u8::from(seq == self.current),
            autocontinue: u8::from(it.autocontinue),
            mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
        })));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{cmd, frame};

    const GCS: (u8, u8) = (245, 190);

    fn wp(seq: u16) -> Msg {
        Msg::Std(m::MavMessage::MISSION_ITEM_INT(m::MISSION_ITEM_INT_DATA {
            seq,
            command: m::MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: m::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            x: 473_977_420,
            y: 85_455_940,
            z: 2.5,
            param2: 0.3,
            autocontinue: 1,
            ..m::MISSION_ITEM_INT_DATA::default()
        }))
    }

    fn count(n: u16) -> Msg {
        Msg::Std(m::MavMessage::MISSION_COUNT(m::MISSION_COUNT_DATA {
            count: n,
            target_system: 1,
            target_component: 1,
            mission_type: m::MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }))
    }

    fn requested(out: &[Msg]) -> Option<u16> {
        out.iter().find_map(|x| match x {
            Msg::Std(m::MavMessage::MISSION_REQUEST_INT(r)) => Some(r.seq),
            _ => None,
        })
    }

    fn acked(out: &[Msg]) -> Option<m::MavMissionResult> {
        out.iter().find_map(|x| match x {
            Msg::Std(m::MavMessage::MISSION_ACK(a)) => Some(a.mavtype),
            _ => None,
        })
    }

    #[test]
    fn an_upload_requests_each_item_in_turn_and_a_duplicate_is_asked_past() {
        let (mut s, mut st, mut out) = (MissionStore::new(), SitlStats::default(), Vec::new());
        // GIVEN a two-item upload WHEN items come in order (one twice) THEN each is requested.
        assert_eq!(s.handle(&count(2), 1, GCS, &mut out, &mut st), None);
        assert_eq!(requested(&out), Some(0));
        out.clear();
        s.handle(&wp(0), 1, GCS, &mut out, &mut st);
        assert_eq!(requested(&out), Some(1));
        out.clear();
        s.handle(&wp(0), 1, GCS, &mut out, &mut st);
        assert_eq!(requested(&out), Some(1), "a duplicate: asked for the next one again");
        out.clear();
        assert_eq!(s.handle(&wp(1), 1, GCS, &mut out, &mut st), Some(Change::Replaced));
        assert_eq!(acked(&out), Some(m::MavMissionResult::MAV_MISSION_ACCEPTED));
        assert_eq!(s.items.len(), 2);
        assert_eq!(s.items[0].command, cmd::NAV_WAYPOINT);
        assert_eq!(s.items[0].frame, frame::GLOBAL_RELATIVE_ALT);
    }

    #[test]
    fn out_of_sequence_bad_items_and_other_links_are_refused_and_nothing_is_kept() {
        let (mut s, mut st, mut out) = (MissionStore::new(), SitlStats::default(), Vec::new());
        s.handle(&count(3), 1, GCS, &mut out, &mut st);
        out.clear();
        s.handle(&wp(0), 0, GCS, &mut out, &mut st);
        assert_eq!(acked(&out), Some(m::MavMissionResult::MAV_MISSION_DENIED), "another link mid-upload");
        out.clear();
        s.handle(&wp(2), 1, GCS, &mut out, &mut st);
        assert_eq!(acked(&out), Some(m::MavMissionResult::MAV_MISSION_INVALID_SEQUENCE));
        assert!(s.items.is_empty() && st.refused_mission_items == 1);
        out.clear();
        assert_eq!(s.handle(&count(1001), 1, GCS, &mut out, &mut st), None);
        assert_eq!(acked(&out), Some(m::MavMissionResult::MAV_MISSION_NO_SPACE));
    }
}
