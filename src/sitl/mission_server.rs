//! The autopilot's side of the MAVLink mission protocol (mavlink.io "Mission Protocol") for
//! its three lists — the mission, the geofence and the rally points (MAV_MISSION_TYPE 0, 1,
//! 2), as PX4's `src/modules/mavlink/mavlink_mission.cpp` keeps them: uploads (MISSION_COUNT →
//! MISSION_REQUEST_INT per item → MISSION_ACK, every answer carrying the transfer's
//! mission_type), downloads (MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_ITEM_INT, or
//! MISSION_ITEM to a MISSION_REQUEST), clearing (one list or all) and the current item. Items
//! are checked as PX4's parser checks them ([`MissionItem::validate`]); a fence must also
//! group into polygons. Pure: messages in, messages out, and what changed for the flight.
//!
//! Superseded messages (MISSION_ITEM, MISSION_REQUEST, MISSION_SET_CURRENT) are still sent by
//! QGC, pymavlink and MAVSDK versions in use, and PX4 still accepts them.
#![allow(deprecated)]

use super::stats::SitlStats;
use crate::mission::geofence::Geofence;
use crate::mission::{self, MissionItem, MissionType, PX4_SITL_HOME};
use crate::wire::MavId;
use crate::wire::Msg;
use crate::wire::dialect::std_msgs as m;
use crate::wire::messages::statustext;
use num_traits::FromPrimitive;

/// An upload in progress.
#[derive(Debug, Clone)]
struct Upload {
    list: MissionType,
    count: u16,
    items: Vec<MissionItem>,
    /// The item sent with `current` = 1, if any (PX4 starts there).
    current: Option<u16>,
    link: usize,
    peer: MavId,
}

/// The upload that ended last, so that a repeated last item (its ACK was lost) is acked again.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Done {
    list: MissionType,
    count: u16,
    link: usize,
    peer: MavId,
}

/// What a protocol message changed, for the autopilot to act on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Change {
    /// A new mission replaced the old one.
    Replaced,
    /// The mission was cleared.
    Cleared,
    /// MISSION_SET_CURRENT moved the current item.
    CurrentSet,
    /// The geofence was replaced or cleared.
    Fence,
    /// The rally points were replaced or cleared.
    Rally,
}

/// The stored lists and the protocol state.
#[derive(Debug, Clone, Default)]
pub(super) struct MissionStore {
    /// Mission items in order.
    pub(super) items: Vec<MissionItem>,
    /// Geofence items in order.
    pub(super) fence: Vec<MissionItem>,
    /// Rally points in order.
    pub(super) rally: Vec<MissionItem>,
    /// The current item (MISSION_CURRENT.seq).
    pub(super) current: u16,
    /// Every item was reached.
    pub(super) complete: bool,
    /// The mission has been flown at least in part since it was uploaded.
    pub(super) started: bool,
    /// MISSION_CURRENT must go out at the next telemetry (the current item changed).
    pub(super) dirty: bool,
    upload: Option<Upload>,
    done: Option<Done>,
}

pub(super) fn mission_ack(result: m::MavMissionResult, ty: m::MavMissionType, opaque_id: u32, peer: MavId) -> Msg {
    Msg::Std(m::MavMessage::MISSION_ACK(m::MISSION_ACK_DATA {
        target_system: peer.system,
        target_component: peer.component,
        mavtype: result,
        mission_type: ty,
        opaque_id,
    }))
}

/// A MISSION_ITEM(_INT) as received: the item, its sequence number, its `current` flag and the
/// list it belongs to.
struct Received {
    item: MissionItem,
    seq: u16,
    current: bool,
    ty: m::MavMissionType,
}

fn request_int(seq: u16, ty: m::MavMissionType, peer: MavId) -> Msg {
    Msg::Std(m::MavMessage::MISSION_REQUEST_INT(m::MISSION_REQUEST_INT_DATA {
        seq,
        target_system: peer.system,
        target_component: peer.component,
        mission_type: ty,
    }))
}

/// A list's opaque id (MISSION_CURRENT's mission_id/fence_id/rally_points_id, MISSION_ACK's
/// opaque_id): FNV-1a over the items, never 0 for a non-empty list (PX4 sends a CRC32; any
/// value that changes with the list will do for clients, which only compare it).
pub(super) fn list_id(items: &[MissionItem]) -> u32 {
    if items.is_empty() {
        return 0;
    }
    let mut h = 0x811c_9dc5u32;
    let mut eat = |b: &[u8]| {
        for x in b {
            h = (h ^ u32::from(*x)).wrapping_mul(0x0100_0193);
        }
    };
    for it in items {
        eat(&it.command.to_le_bytes());
        eat(&[it.frame, u8::from(it.autocontinue)]);
        for p in it.params {
            eat(&p.to_bits().to_le_bytes());
        }
        eat(&it.x.to_le_bytes());
        eat(&it.y.to_le_bytes());
        eat(&it.z.to_bits().to_le_bytes());
    }
    h.max(1)
}

fn item_of_float(d: &m::MISSION_ITEM_DATA) -> MissionItem {
    MissionItem {
        command: d.command as u16,
        frame: d.frame as u8,
        params: [d.param1, d.param2, d.param3, d.param4],
        x: if mission::frame::is_global(d.frame as u8) { (f64::from(d.x) * 1e7).round() as i32 } else { d.x as i32 },
        y: if mission::frame::is_global(d.frame as u8) { (f64::from(d.y) * 1e7).round() as i32 } else { d.y as i32 },
        z: d.z,
        autocontinue: d.autocontinue != 0,
    }
}

impl MissionStore {
    /// A fresh store: no lists, MISSION_CURRENT due.
    pub(super) fn new() -> Self {
        Self { dirty: true, ..Self::default() }
    }

    /// Restarts the mission at item `first`.
    pub(super) fn restart_at(&mut self, first: u16) {
        self.current = first;
        self.complete = false;
        self.dirty = true;
    }

    /// The list of type `ty`.
    pub(super) fn list(&self, ty: MissionType) -> &[MissionItem] {
        match ty {
            MissionType::Mission => &self.items,
            MissionType::Fence => &self.fence,
            MissionType::Rally => &self.rally,
        }
    }

    fn set_list(&mut self, ty: MissionType, items: Vec<MissionItem>, current: u16) -> Change {
        match ty {
            MissionType::Mission => {
                let cleared = items.is_empty();
                self.items = items;
                self.current = current;
                self.complete = false;
                self.started = false;
                self.dirty = true;
                if cleared { Change::Cleared } else { Change::Replaced }
            }
            MissionType::Fence => {
                self.fence = items;
                self.dirty = true;
                Change::Fence
            }
            MissionType::Rally => {
                self.rally = items;
                self.dirty = true;
                Change::Rally
            }
        }
    }

    /// Handles one mission-protocol message from `peer` on `link`; answers go in `out` (for
    /// that link). Returns what changed, or `None` (also for messages that are not the
    /// mission protocol's).
    pub(super) fn handle(
        &mut self,
        msg: &Msg,
        link: usize,
        peer: MavId,
        out: &mut Vec<Msg>,
        st: &mut SitlStats,
    ) -> Option<Change> {
        match msg {
            Msg::Std(m::MavMessage::MISSION_COUNT(c)) => self.count(c, link, peer, out),
            Msg::Std(m::MavMessage::MISSION_ITEM_INT(d)) => {
                let r =
                    Received { item: MissionItem::from(d), seq: d.seq, current: d.current != 0, ty: d.mission_type };
                self.item(r, link, peer, out, st)
            }
            Msg::Std(m::MavMessage::MISSION_ITEM(d)) => {
                let r = Received { item: item_of_float(d), seq: d.seq, current: d.current != 0, ty: d.mission_type };
                self.item(r, link, peer, out, st)
            }
            Msg::Std(m::MavMessage::MISSION_REQUEST_LIST(r)) => {
                let n = MissionType::from_mavlink(r.mission_type).map_or(0, |t| self.list(t).len());
                out.push(Msg::Std(m::MavMessage::MISSION_COUNT(m::MISSION_COUNT_DATA {
                    count: n as u16,
                    target_system: peer.system,
                    target_component: peer.component,
                    mission_type: r.mission_type,
                    opaque_id: MissionType::from_mavlink(r.mission_type).map_or(0, |t| list_id(self.list(t))),
                })));
                None
            }
            Msg::Std(m::MavMessage::MISSION_REQUEST_INT(r)) => {
                self.send_item(r.seq, r.mission_type, true, peer, out);
                None
            }
            Msg::Std(m::MavMessage::MISSION_REQUEST(r)) => {
                self.send_item(r.seq, r.mission_type, false, peer, out);
                None
            }
            Msg::Std(m::MavMessage::MISSION_CLEAR_ALL(c)) => {
                out.push(mission_ack(m::MavMissionResult::MAV_MISSION_ACCEPTED, c.mission_type, 0, peer));
                let lists = match MissionType::from_mavlink(c.mission_type) {
                    Some(t) => vec![t],
                    None if c.mission_type == m::MavMissionType::MAV_MISSION_TYPE_ALL => {
                        vec![MissionType::Mission, MissionType::Fence, MissionType::Rally]
                    }
                    None => Vec::new(),
                };
                // The mission's change (if cleared) matters most to the flight: report it.
                let mut change = None;
                for t in lists.into_iter().rev() {
                    change = Some(self.set_list(t, Vec::new(), 0));
                }
                change
            }
            Msg::Std(m::MavMessage::MISSION_SET_CURRENT(s)) => self.set_current(s.seq, out),
            _ => None,
        }
    }

    /// Moves the current item (MISSION_SET_CURRENT, DO_SET_MISSION_CURRENT); `None` and a
    /// warning for an item the mission does not have.
    pub(super) fn set_current(&mut self, seq: u16, out: &mut Vec<Msg>) -> Option<Change> {
        self.dirty = true;
        if usize::from(seq) < self.items.len() {
            self.current = seq;
            self.complete = false;
            Some(Change::CurrentSet)
        } else {
            out.extend(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, "MISSION_SET_CURRENT: no such item"));
            None
        }
    }

    fn count(&mut self, c: &m::MISSION_COUNT_DATA, link: usize, peer: MavId, out: &mut Vec<Msg>) -> Option<Change> {
        let Some(list) = MissionType::from_mavlink(c.mission_type) else {
            // PX4: "mission type not handled" (MAV_MISSION_TYPE_ALL cannot be uploaded).
            out.push(mission_ack(m::MavMissionResult::MAV_MISSION_INVALID, c.mission_type, 0, peer));
            return None;
        };
        if c.count > mission::MAX_ITEMS {
            out.push(mission_ack(m::MavMissionResult::MAV_MISSION_NO_SPACE, c.mission_type, 0, peer));
            return None;
        }
        self.done = None;
        if c.count == 0 {
            self.upload = None;
            out.push(mission_ack(m::MavMissionResult::MAV_MISSION_ACCEPTED, c.mission_type, 0, peer));
            return Some(self.set_list(list, Vec::new(), 0));
        }
        self.upload = Some(Upload {
            list,
            count: c.count,
            items: Vec::with_capacity(usize::from(c.count)),
            current: None,
            link,
            peer,
        });
        out.push(request_int(0, c.mission_type, peer));
        None
    }

    fn item(
        &mut self,
        r: Received,
        link: usize,
        peer: MavId,
        out: &mut Vec<Msg>,
        st: &mut SitlStats,
    ) -> Option<Change> {
        let Received { item, seq, current, ty } = r;
        let Some(up) = self.upload.as_mut() else {
            // The last item again after the upload ended: its ACK was lost (PX4 acks again).
            if let Some(d) = self.done.filter(|d| d.link == link && d.peer == peer && seq + 1 == d.count) {
                out.push(mission_ack(m::MavMissionResult::MAV_MISSION_ACCEPTED, ty, list_id(self.list(d.list)), peer));
            }
            // Any other item outside an upload: PX4 ignores it.
            return None;
        };
        let up_ty = up.list.to_mavlink();
        if up.link != link || up.peer != peer {
            out.push(mission_ack(m::MavMissionResult::MAV_MISSION_DENIED, up_ty, 0, peer));
            return None;
        }
        if ty != up_ty {
            st.refused_mission_items += 1;
            self.upload = None;
            out.push(mission_ack(m::MavMissionResult::MAV_MISSION_ERROR, up_ty, 0, peer));
            return None;
        }
        let expected = up.items.len() as u16;
        if seq != expected {
            if seq < expected {
                // A duplicate (our request crossed their resend): ask again for the next one.
                out.push(request_int(expected, up_ty, peer));
            } else {
                st.refused_mission_items += 1;
                self.upload = None;
                out.push(mission_ack(m::MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, up_ty, 0, peer));
            }
            return None;
        }
        if let Err(e) = item.validate(up.list) {
            st.refused_mission_items += 1;
            self.upload = None;
            let result = m::MavMissionResult::from_u8(e.code()).unwrap_or(m::MavMissionResult::MAV_MISSION_ERROR);
            out.extend(statustext(
                m::MavSeverity::MAV_SEVERITY_CRITICAL,
                &format!("IGN MISSION_ITEM: Invalid item {seq} (cmd {}): {e}", item.command),
            ));
            out.push(mission_ack(result, up_ty, 0, peer));
            return None;
        }
        if current {
            up.current = Some(seq);
        }
        up.items.push(item);
        if up.items.len() < usize::from(up.count) {
            out.push(request_int(up.items.len() as u16, up_ty, peer));
            return None;
        }
        let up = self.upload.take()?;
        if up.list == MissionType::Fence
            && let Err(e) = Geofence::from_items(&up.items, &PX4_SITL_HOME)
        {
            st.refused_mission_items += 1;
            out.extend(statustext(m::MavSeverity::MAV_SEVERITY_CRITICAL, &format!("Fence rejected: {e}")));
            out.push(mission_ack(m::MavMissionResult::MAV_MISSION_ERROR, up_ty, 0, peer));
            return None;
        }
        self.done = Some(Done { list: up.list, count: up.count, link, peer });
        let id = list_id(&up.items);
        let change = self.set_list(up.list, up.items, up.current.unwrap_or(0));
        out.push(mission_ack(m::MavMissionResult::MAV_MISSION_ACCEPTED, up_ty, id, peer));
        Some(change)
    }

    fn send_item(&self, seq: u16, ty: m::MavMissionType, int: bool, peer: MavId, out: &mut Vec<Msg>) {
        let Some(it) = MissionType::from_mavlink(ty).and_then(|t| self.list(t).get(usize::from(seq))) else {
            out.push(mission_ack(m::MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, ty, 0, peer));
            return;
        };
        let current = ty == m::MavMissionType::MAV_MISSION_TYPE_MISSION && seq == self.current;
        let d = it.to_item_int(seq, peer, current, ty);
        if int {
            out.push(Msg::Std(m::MavMessage::MISSION_ITEM_INT(d)));
        } else {
            let global = mission::frame::is_global(it.frame);
            let deg = |v: i32| if global { (f64::from(v) * 1e-7) as f32 } else { v as f32 };
            out.push(Msg::Std(m::MavMessage::MISSION_ITEM(m::MISSION_ITEM_DATA {
                param1: d.param1,
                param2: d.param2,
                param3: d.param3,
                param4: d.param4,
                x: deg(d.x),
                y: deg(d.y),
                z: d.z,
                seq,
                command: d.command,
                target_system: d.target_system,
                target_component: d.target_component,
                frame: d.frame,
                current: d.current,
                autocontinue: d.autocontinue,
                mission_type: ty,
            })));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{cmd, frame};

    const GCS: MavId = MavId::new(245, 190);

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

    fn fence_vertex(seq: u16, count: f32) -> Msg {
        let Msg::Std(m::MavMessage::MISSION_ITEM_INT(mut d)) = wp(seq) else { unreachable!() };
        d.command = m::MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION;
        d.frame = m::MavFrame::MAV_FRAME_GLOBAL;
        d.param1 = count;
        d.x += i32::from(seq) * 1000;
        d.mission_type = m::MavMissionType::MAV_MISSION_TYPE_FENCE;
        Msg::Std(m::MavMessage::MISSION_ITEM_INT(d))
    }

    fn count_of(n: u16, ty: m::MavMissionType) -> Msg {
        let Msg::Std(m::MavMessage::MISSION_COUNT(mut c)) = count(n) else { unreachable!() };
        c.mission_type = ty;
        Msg::Std(m::MavMessage::MISSION_COUNT(c))
    }

    fn ack_type(out: &[Msg]) -> Option<(m::MavMissionResult, m::MavMissionType)> {
        out.iter().find_map(|x| match x {
            Msg::Std(m::MavMessage::MISSION_ACK(a)) => Some((a.mavtype, a.mission_type)),
            _ => None,
        })
    }

    #[test]
    fn fences_are_lists_of_their_own_with_their_type_in_every_answer() {
        let fence = m::MavMissionType::MAV_MISSION_TYPE_FENCE;
        let (mut s, mut st, mut out) = (MissionStore::new(), SitlStats::default(), Vec::new());
        s.handle(&count_of(3, fence), 1, GCS, &mut out, &mut st);
        assert!(matches!(&out[0], Msg::Std(m::MavMessage::MISSION_REQUEST_INT(r)) if r.mission_type == fence));
        for k in 0..3 {
            out.clear();
            s.handle(&fence_vertex(k, 3.0), 1, GCS, &mut out, &mut st);
        }
        assert_eq!(ack_type(&out), Some((m::MavMissionResult::MAV_MISSION_ACCEPTED, fence)));
        assert_eq!((s.fence.len(), s.items.len()), (3, 0), "the mission is untouched");
        // The last item again (its ACK was lost): acked again.
        out.clear();
        s.handle(&fence_vertex(2, 3.0), 1, GCS, &mut out, &mut st);
        assert_eq!(ack_type(&out), Some((m::MavMissionResult::MAV_MISSION_ACCEPTED, fence)));
        // A mission item in a fence upload, a polygon that does not add up: MAV_MISSION_ERROR.
        out.clear();
        s.handle(&count_of(1, fence), 1, GCS, &mut out, &mut st);
        out.clear();
        s.handle(&wp(0), 1, GCS, &mut out, &mut st);
        assert_eq!(ack_type(&out), Some((m::MavMissionResult::MAV_MISSION_ERROR, fence)), "wrong mission_type");
        out.clear();
        s.handle(&count_of(2, fence), 1, GCS, &mut out, &mut st);
        s.handle(&fence_vertex(0, 3.0), 1, GCS, &mut out, &mut st);
        out.clear();
        s.handle(&fence_vertex(1, 3.0), 1, GCS, &mut out, &mut st);
        assert_eq!(
            ack_type(&out),
            Some((m::MavMissionResult::MAV_MISSION_ERROR, fence)),
            "3 vertices announced, 2 sent"
        );
        assert_eq!(s.fence.len(), 3, "the old fence stays");
        // Cleared alone.
        out.clear();
        let clear = Msg::Std(m::MavMessage::MISSION_CLEAR_ALL(m::MISSION_CLEAR_ALL_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: fence,
        }));
        assert_eq!(s.handle(&clear, 1, GCS, &mut out, &mut st), Some(Change::Fence));
        assert_eq!(ack_type(&out), Some((m::MavMissionResult::MAV_MISSION_ACCEPTED, fence)));
        assert!(s.fence.is_empty());
    }
}
