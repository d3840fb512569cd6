//! The simulated autopilot's failsafes, as PX4's commander keeps them: the data link loss
//! (COM_DL_LOSS_T, NAV_DLL_ACT), the geofence breach (GF_ACTION, checked every 200 ms),
//! flight termination, and the injected proximity failure (MAV_CMD_INJECT_FAILURE).
//!
//! Pure: told the time, the ground station's heartbeats and whether the vehicle is inside the
//! fence, it says which action fires; the autopilot switches the mode.

use crate::mission::geofence::Geofence;
use crate::wire::Px4Mode;

/// The geofence is checked this often while flying (s; PX4's geofence task runs at 5 Hz).
const FENCE_EVERY_S: f64 = 0.2;

/// What a failsafe does when it fires.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Action {
    /// The mode it switches to, if any.
    pub(super) mode: Option<Px4Mode>,
    /// Motors off until disarmed (GF_ACTION 4).
    pub(super) terminate: bool,
    /// What it says it does ("holding", "flight termination", …).
    pub(super) what: &'static str,
}

impl Action {
    const fn to(mode: Px4Mode, what: &'static str) -> Self {
        Self { mode: Some(mode), terminate: false, what }
    }

    const fn only(what: &'static str) -> Self {
        Self { mode: None, terminate: false, what }
    }
}

/// NAV_DLL_ACT: 0 nothing (PX4's default: the flight, offboard or mission, goes on), 1 Hold,
/// 2 Return, 3 Land.
pub(super) fn data_link_action(nav_dll_act: u8) -> Action {
    match nav_dll_act {
        1 => Action::to(Px4Mode::Loiter, "holding"),
        2 => Action::to(Px4Mode::Rtl, "returning"),
        3 => Action::to(Px4Mode::Land, "landing"),
        _ => Action::only("no action"),
    }
}

/// GF_ACTION: 1 a warning, 2 Hold, 3 Return, 4 flight termination, 5 Land.
pub(super) fn fence_action(gf_action: u8) -> Action {
    match gf_action {
        2 => Action::to(Px4Mode::Loiter, "holding"),
        3 => Action::to(Px4Mode::Rtl, "returning"),
        4 => Action { mode: None, terminate: true, what: "flight termination" },
        5 => Action::to(Px4Mode::Land, "landing"),
        _ => Action::only("warning only"),
    }
}

/// The failsafes of one autopilot.
#[derive(Debug, Clone, Default)]
pub(super) struct Failsafes {
    /// Last HEARTBEAT from a ground station (MAV_TYPE_GCS), simulated time.
    gcs_heartbeat_s: Option<f64>,
    /// The data link loss failsafe has fired and the GCS has not come back.
    gcs_lost: bool,
    /// The uploaded geofence, local to the world origin.
    geofence: Geofence,
    /// The vehicle is outside the fence (the action fired once; re-armed when back inside).
    fence_breached: bool,
    /// Next geofence check.
    next_fence_check_s: f64,
    /// GF_ACTION 4 (flight termination) fired: motors off until disarmed.
    terminated: bool,
    /// A failsafe chose the current mode: HEARTBEAT says MAV_STATE_CRITICAL, as PX4's does
    /// while `vehicle_status.failsafe` is set. Cleared by the next mode change and by disarming.
    active: bool,
    /// MAV_CMD_INJECT_FAILURE(distance sensor, off) is in force: no proximity message is sent
    /// on any link until FAILURE_TYPE_OK.
    pub(super) proximity_failed: bool,
}

impl Failsafes {
    /// A ground station's heartbeat: true when it ends a data link loss ("regained").
    pub(super) fn on_gcs_heartbeat(&mut self, t: f64) -> bool {
        self.gcs_heartbeat_s = Some(t);
        std::mem::take(&mut self.gcs_lost)
    }

    /// Armed and flying at `t`: the data link loss action once, when a ground station that
    /// has sent heartbeats has sent none for `loss_s`.
    pub(super) fn data_link(&mut self, t: f64, loss_s: f64, nav_dll_act: u8) -> Option<Action> {
        let last = self.gcs_heartbeat_s?;
        if self.gcs_lost || t - last <= loss_s {
            return None;
        }
        self.gcs_lost = true;
        Some(data_link_action(nav_dll_act))
    }

    /// Whether the fence is checked at `t` (every 200 ms).
    pub(super) fn fence_due(&mut self, t: f64) -> bool {
        if t < self.next_fence_check_s {
            return false;
        }
        self.next_fence_check_s = t + FENCE_EVERY_S;
        true
    }

    /// The fence check's answer: the action once on leaving the fence; back inside, the check
    /// is armed again.
    pub(super) fn fence_seen(&mut self, inside: bool, gf_action: u8) -> Option<Action> {
        if inside || self.fence_breached {
            self.fence_breached &= !inside;
            return None;
        }
        self.fence_breached = true;
        Some(fence_action(gf_action))
    }

    /// A new fence (uploaded or cleared): not breached until checked.
    pub(super) fn set_fence(&mut self, g: Geofence) {
        self.geofence = g;
        self.fence_breached = false;
    }

    /// The uploaded fence.
    pub(super) fn geofence(&self) -> &Geofence {
        &self.geofence
    }

    /// The vehicle was outside the fence at the last check.
    pub(super) fn breached(&self) -> bool {
        self.fence_breached
    }

    /// An action fired, after its mode change: a failsafe that acts (a mode, a termination)
    /// is in force; a warning is not.
    pub(super) fn fired(&mut self, a: &Action) {
        self.active |= a.mode.is_some() || a.terminate;
        self.terminated |= a.terminate;
    }

    /// A failsafe that has no action of its own (offboard loss: Hold) chose the mode.
    pub(super) fn chose_mode(&mut self) {
        self.active = true;
    }

    /// Any mode change ends the failsafe's say over the mode.
    pub(super) fn mode_changed(&mut self) {
        self.active = false;
    }

    /// Disarmed: the failsafe and a termination end.
    pub(super) fn disarmed(&mut self) {
        self.active = false;
        self.terminated = false;
    }

    /// A failsafe chose the current mode.
    pub(super) fn active(&self) -> bool {
        self.active
    }

    /// Flight termination is in force.
    pub(super) fn terminated(&self) -> bool {
        self.terminated
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_data_link_loss_fires_once_per_loss_and_only_after_a_gcs_was_heard() {
        let mut f = Failsafes::default();
        // No ground station ever: never.
        assert_eq!(f.data_link(100.0, 10.0, 1), None);
        assert!(!f.on_gcs_heartbeat(0.0));
        // (time, heartbeat first?) → action fired.
        let table: [(f64, bool, Option<Px4Mode>); 6] = [
            (5.0, false, None),
            (10.0, false, None),
            (10.5, false, Some(Px4Mode::Loiter)),
            (11.0, false, None),
            (30.0, true, None),
            (45.0, false, Some(Px4Mode::Loiter)),
        ];
        for (t, hb, want) in table {
            if hb {
                assert!(f.on_gcs_heartbeat(t), "a heartbeat after the loss is 'regained'");
            }
            assert_eq!(f.data_link(t, 10.0, 1).map(|a| a.mode), want.map(Some), "at {t} s");
        }
    }

    #[test]
    fn each_nav_dll_act_and_gf_action_is_its_mode() {
        let dll: Vec<_> = (0..5).map(|k| data_link_action(k).mode).collect();
        assert_eq!(dll, [None, Some(Px4Mode::Loiter), Some(Px4Mode::Rtl), Some(Px4Mode::Land), None]);
        let gf: Vec<_> = (0..6).map(|k| (fence_action(k).mode, fence_action(k).terminate)).collect();
        assert_eq!(
            gf,
            [
                (None, false),
                (None, false),
                (Some(Px4Mode::Loiter), false),
                (Some(Px4Mode::Rtl), false),
                (None, true),
                (Some(Px4Mode::Land), false)
            ]
        );
    }

    #[test]
    fn the_fence_fires_on_leaving_and_rearms_inside_at_five_hertz() {
        let mut f = Failsafes::default();
        // (time, inside) → checked?, fired?
        let table = [
            (0.0, true, true, false),
            (0.1, false, false, false),
            (0.25, false, true, true),
            (0.5, false, true, false),
            (0.75, true, true, false),
            (1.0, false, true, true),
        ];
        for (t, inside, checked, fired) in table {
            assert_eq!(f.fence_due(t), checked, "checked at {t} s");
            if checked {
                assert_eq!(f.fence_seen(inside, 3).is_some(), fired, "fired at {t} s");
            }
        }
        assert!(f.breached());
        f.set_fence(Geofence::default());
        assert!(!f.breached(), "a new fence is not breached");
    }

    #[test]
    fn termination_and_the_failsafe_flag_end_as_px4s_do() {
        let mut f = Failsafes::default();
        f.fired(&fence_action(1));
        f.fired(&data_link_action(0));
        assert!(!f.active(), "a warning is not a failsafe in force");
        let term = fence_action(4);
        f.fired(&term);
        assert!(f.active() && f.terminated());
        f.mode_changed();
        assert!(!f.active() && f.terminated(), "a mode change does not undo a termination");
        f.disarmed();
        assert!(!f.terminated());
        f.fired(&data_link_action(2));
        assert!(f.active() && !f.terminated());
        f.disarmed();
        f.chose_mode();
        assert!(f.active());
    }
}
