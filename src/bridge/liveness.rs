//! Liveness of the bridge's inputs: when the state or the proximity is too old to fly on, and
//! the Hold that follows.

use super::{Bridge, State};
use crate::wire::Msg;

impl Bridge {
    /// State or proximity older than `stale_s`: by the bridge's clock, and proximity also by
    /// the autopilot's (its newest state against the one the sensor last spoke at).
    pub(super) fn stale(&self, now_s: f64) -> bool {
        let old = |t: Option<f64>| t.is_none_or(|t| now_s - t > self.cfg.stale_s);
        let silent = self.obstacles.rx_s.is_none();
        let old_on_board = match (self.obstacles.rx_boot_ms, self.autopilot_ms()) {
            (Some(rx), Some(now)) => f64::from(now.saturating_sub(rx)) * 1e-3 > self.cfg.stale_s,
            _ => false,
        };
        let obstacles_old = (old(self.obstacles.rx_s) || old_on_board) && !(self.cfg.no_proximity_ok && silent);
        old(self.estimate.as_ref().map(|e| e.rx_s)) || obstacles_old
    }

    /// Stale input while the bridge has the vehicle (or is about to): tell the autopilot to
    /// Hold, and keep telling it until it does.
    pub(super) fn hold_on_stale(&mut self, now_s: f64, out: &mut Vec<Msg>) {
        if matches!(self.state, State::Flying | State::Reached | State::Waiting)
            && self.goal.is_some()
            && self.vehicle.heartbeat_rx_s.is_some()
            && (self.state != State::Waiting || self.in_offboard())
        {
            self.set_state(State::Holding, out);
        }
        if self.state == State::Holding {
            self.hold(now_s, out);
        }
    }
}
