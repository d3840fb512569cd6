//! Liveness of the bridge's inputs: when the state or the proximity is too old to fly on, and
//! the Hold that follows. Each stale verdict names its input, its clock and its age, so that a
//! Hold on a real autopilot says why (issue #31: PX4 SIH's "stale data, holding" said nothing).

use super::{Bridge, State};
use crate::wire::Msg;

/// Which input is too old, by which clock, and by how much (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Stale {
    /// No state yet, or none for `age_s` of the bridge's clock.
    State { age_s: Option<f64> },
    /// The proximity sensor silent for `age_s` of the bridge's clock (`None`: never heard).
    Proximity { age_s: Option<f64> },
    /// The sensor's last reading `age_s` older than the newest state, by the autopilot's clock
    /// (in lockstep faster than real time the bridge's clock runs slow against the vehicle's).
    ProximityOnBoard { age_s: f64 },
}

impl std::fmt::Display for Stale {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let age = |a: &Option<f64>| a.map_or("none yet".to_string(), |a| format!("{a:.2} s old"));
        match self {
            Self::State { age_s } => write!(f, "state {}", age(age_s)),
            Self::Proximity { age_s } => write!(f, "proximity {}", age(age_s)),
            Self::ProximityOnBoard { age_s } => write!(f, "proximity {age_s:.2} s older than the state"),
        }
    }
}

impl Bridge {
    /// State or proximity older than `stale_s`: by the bridge's clock, and proximity also by
    /// the autopilot's (its newest state against the one the sensor last spoke at).
    pub(super) fn stale(&self, now_s: f64) -> Option<Stale> {
        let limit = self.cfg.stale_s;
        let age = |t: Option<f64>| t.map(|t| now_s - t);
        let state_age = age(self.latest.estimate.as_ref().map(|e| e.rx_s));
        if state_age.is_none_or(|a| a > limit) {
            return Some(Stale::State { age_s: state_age });
        }
        if self.cfg.no_proximity_ok && self.obstacles.rx_s.is_none() {
            return None;
        }
        let prox_age = age(self.obstacles.rx_s);
        if prox_age.is_none_or(|a| a > limit) {
            return Some(Stale::Proximity { age_s: prox_age });
        }
        match (self.obstacles.rx_boot_ms, self.autopilot_ms()) {
            (Some(rx), Some(now)) if f64::from(now.saturating_sub(rx)) * 1e-3 > limit => {
                Some(Stale::ProximityOnBoard { age_s: f64::from(now.saturating_sub(rx)) * 1e-3 })
            }
            _ => None,
        }
    }

    /// Stale input (`why`) while the bridge has the vehicle (or is about to): tell the
    /// autopilot to Hold, and keep telling it until it does.
    pub(super) fn hold_on_stale(&mut self, why: Stale, now_s: f64, out: &mut Vec<Msg>) {
        if matches!(self.state, State::Flying | State::Reached | State::Waiting)
            && self.goal.is_some()
            && self.vehicle.heartbeat_rx_s.is_some()
            && (self.state != State::Waiting || self.in_offboard())
        {
            self.set_state_why(State::Holding, &format!("stale data: {why}"), out);
        }
        if self.state == State::Holding {
            self.hold(now_s, out);
        }
    }
}
