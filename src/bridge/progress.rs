//! No-progress detection in goto and missions (issue #15): the distance to the goal not
//! shrinking by [`PROGRESS_M`] for `FP_STALL_T` seconds of the autopilot's time. A
//! STATUSTEXT when it starts and when it ends, the time in FIELDPILOT_APF_STATUS; with
//! fieldpilot's method the controller escapes meanwhile (its rule 3, on the same
//! `FP_STALL_T`); after `FP_STALL_HOLD_T` the bridge hands the vehicle back in Hold and says
//! why, rather than hover in front of a forest for ever.

use super::mission::Handover;
use super::{Bridge, State};
use crate::math::Vec3;
use crate::wire::Msg;
use crate::wire::dialect::std_msgs as m;
use crate::wire::messages::statustext;

/// The distance to the goal must shrink by this much to count as progress (m).
pub(super) const PROGRESS_M: f64 = 0.2;

/// Progress towards the goal being flown.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct Progress {
    /// The goal this is about (a new goal starts afresh).
    goal: Option<Vec3>,
    /// Best distance to the goal so far (m) and its autopilot time (ms).
    best: Option<(f64, u32)>,
    /// The stall was announced.
    said: bool,
    /// The bridge gave up on this goal (`FP_STALL_HOLD_T`) and handed the vehicle back.
    pub(super) gave_up: bool,
    /// The vehicle (or, with the position output, the model it tracks) has been within
    /// [`ARRIVED_M`] of this goal: holding it is not a stall, whatever the estimate's wander
    /// (issue #31: PX4 SIH's GPS noise set off "no progress" 0.2 m from the goal).
    arrived: bool,
}

/// Within this distance of the goal the vehicle is arriving, not stalled (m): fieldpilot's
/// `near_goal_m`, the same rule as its escapes' arrival memory.
pub(super) const ARRIVED_M: f64 = 0.5;

impl Progress {
    /// Seconds without progress at autopilot time `now_ms`.
    pub(super) fn stalled_s(&self, now_ms: u32) -> f64 {
        self.best.map_or(0.0, |(_, t)| f64::from(now_ms.saturating_sub(t)) * 1e-3)
    }
}

impl Bridge {
    /// Called with every state the controller flies (`Flying`): announces a stall and its
    /// end, and gives up after `FP_STALL_HOLD_T`.
    pub(super) fn watch_progress(&mut self, here: &Vec3, goal: &Vec3, boot_ms: u32, now_s: f64, out: &mut Vec<Msg>) {
        let d = (here - goal).norm();
        if self.progress.goal != Some(*goal) {
            self.progress = Progress { goal: Some(*goal), ..Progress::default() };
        }
        let near = self.cfg.shaping.map_or(ARRIVED_M, |f| f.near_goal_m);
        let model_d = self.pilot.reference.position().map_or(f64::INFINITY, |m| (m - goal).norm());
        let p = &mut self.progress;
        p.arrived |= d.min(model_d) <= near;
        if p.arrived {
            return;
        }
        match p.best {
            Some((best, _)) if d >= best - PROGRESS_M => {}
            _ => {
                let was = p.stalled_s(boot_ms);
                p.best = Some((d, boot_ms));
                if p.said {
                    p.said = false;
                    let text = format!("fieldpilot: moving again after {was:.0} s without progress");
                    tracing::info!(target: "fieldpilot::bridge", system = self.cfg.target_system, "{text}");
                    out.extend(statustext(m::MavSeverity::MAV_SEVERITY_INFO, &text));
                }
                return;
            }
        }
        let stalled = p.stalled_s(boot_ms);
        if self.cfg.stall_t_s > 0.0 && stalled >= self.cfg.stall_t_s && !p.said {
            p.said = true;
            let escaping = self.pilot.ctrl.last_output().and_then(|o| o.shape).is_some_and(|s| s.escaping);
            let what = if escaping {
                "escaping to the freer side"
            } else if self.cfg.shaping.is_some() {
                "the controller does not escape (what it flies has not stalled)"
            } else {
                "the paper's controller does not escape (FP_VARIANT 4 does)"
            };
            let text = format!("fieldpilot: no progress for {stalled:.0} s, {d:.1} m from the goal: {what}");
            tracing::warn!(target: "fieldpilot::bridge", system = self.cfg.target_system, "{text}");
            out.extend(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, &text));
        }
        if self.cfg.stall_hold_t_s > 0.0 && stalled >= self.cfg.stall_hold_t_s && !p.gave_up {
            self.progress = Progress { goal: Some(*goal), gave_up: true, ..Progress::default() };
            let text = format!("fieldpilot: no progress for {stalled:.0} s (FP_STALL_HOLD_T): holding");
            tracing::warn!(target: "fieldpilot::bridge", system = self.cfg.target_system, "{text}");
            out.extend(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, &text));
            self.mission.hand_back(Handover::Hold, &self.cmd, Some(boot_ms), now_s, out);
            self.set_state(State::HandingBack, out);
        }
    }
}
