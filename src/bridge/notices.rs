//! What the bridge tells its user: why it does not fly (a blocker, no proximity) and what it
//! changed on the autopilot — each said once, as a STATUSTEXT and a log line.

use super::*;

/// A goal waits this long for a first proximity reading before saying so (s).
const NO_PROXIMITY_SAY_AFTER_S: f64 = 2.0;

/// What has been said, so that each thing is said once.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Notices {
    /// The reason last given for not commanding.
    blocked: Option<Blocker>,
    /// Lines for the operator not yet taken ([`Bridge::take_notes`]).
    notes: Vec<String>,
    /// When the first state with a goal came and no proximity reading had been seen (s).
    no_proximity_since_s: Option<f64>,
    /// The no-proximity warning was given (for this goal).
    no_proximity_said: bool,
}

/// Whether a goal may fly, as far as proximity goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Proximity {
    /// Readings have come (or flying without is allowed).
    Heard,
    /// None yet: wait.
    Waiting,
    /// None yet, for long enough: wait, and say so now (once a goal).
    SayWaiting,
}

impl Notices {
    /// A new goal: the no-proximity warning may be given again.
    pub(super) fn restart(&mut self) {
        self.no_proximity_said = false;
        self.no_proximity_since_s = None;
    }

    /// The blocker now: `Some` when it changed to one worth a warning (the autopilot not yet
    /// heard, or its settings still being read, are not).
    pub(super) fn blocker(&mut self, b: Option<Blocker>) -> Option<Blocker> {
        if b == self.blocked {
            return None;
        }
        self.blocked = b.clone();
        b.filter(|b| !matches!(b, Blocker::NoAutopilot | Blocker::Asking(_)))
    }

    /// A line for the operator.
    pub(super) fn push(&mut self, text: String) {
        self.notes.push(text);
    }

    /// The lines since the last call.
    pub(super) fn take(&mut self) -> Vec<String> {
        std::mem::take(&mut self.notes)
    }

    /// A fresh state with a goal: `heard` is whether proximity has ever come (or is not needed).
    pub(super) fn proximity(&mut self, heard: bool, now_s: f64) -> Proximity {
        if heard {
            self.no_proximity_since_s = None;
            return Proximity::Heard;
        }
        let since = *self.no_proximity_since_s.get_or_insert(now_s);
        if now_s - since >= NO_PROXIMITY_SAY_AFTER_S && !self.no_proximity_said {
            self.no_proximity_said = true;
            Proximity::SayWaiting
        } else {
            Proximity::Waiting
        }
    }
}

impl Bridge {
    /// Says why the bridge is not commanding, once per reason (a STATUSTEXT and a log line).
    pub(super) fn say_blocker(&mut self, out: &mut Vec<Msg>) {
        if let Some(b) = self.notices.blocker(self.facts.blocker(&self.cfg)) {
            let text = b.text();
            tracing::warn!(target: "fieldpilot::bridge", system = self.cfg.target_system, "{text}");
            out.extend(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, &text));
        }
    }

    /// Once GUID_TIMEOUT reads back shortened: say from what to what.
    pub(super) fn say_setpoint_timeout(&mut self, out: &mut Vec<Msg>) {
        if let (Some(was), Some(now)) = (self.facts.guid_timeout_was_s, self.facts.guid_timeout_s)
            && now <= self.cfg.setpoint_timeout_s + 1e-3
            && !self.facts.guid_timeout_said
        {
            self.facts.guid_timeout_said = true;
            let text = if self.facts.left_behind_by_earlier {
                format!(
                    "fieldpilot: GUID_TIMEOUT is {now:.1} s, left so by an earlier bridge that did not stop cleanly (it was {was:.1} s): set back to {was:.1} s when this bridge stops"
                )
            } else {
                format!(
                    "fieldpilot: GUID_TIMEOUT {was:.1} -> {now:.1} s: a lost bridge's last setpoint holds {now:.1} s (FP_AP_SP_TIMEOUT); set back when the bridge stops"
                )
            };
            tracing::info!(target: "fieldpilot::bridge", system = self.cfg.target_system, "{text}");
            out.extend(statustext(m::MavSeverity::MAV_SEVERITY_INFO, &text));
        }
    }

    /// A goal, a fresh state, and never a proximity reading for 2 s: say so (once a goal),
    /// and what to do about it. True while the bridge waits for proximity.
    pub(super) fn waiting_for_proximity(&mut self, now_s: f64, out: &mut Vec<Msg>) -> bool {
        let heard = self.obstacles.rx_s.is_some() || self.cfg.no_proximity_ok;
        let now = self.notices.proximity(heard, now_s);
        if now == Proximity::SayWaiting {
            let what = match self.cfg.obstacles {
                ObstacleSource::Closest3d => "OBSTACLE_DISTANCE_3D",
                ObstacleSource::Scan => "OBSTACLE_DISTANCE",
            };
            let text = format!(
                "fieldpilot: no {what} from system {} yet: not flying (FP_PRX_NONE_OK=1 flies without)",
                self.cfg.target_system
            );
            tracing::warn!(target: "fieldpilot::bridge", system = self.cfg.target_system, "{text}");
            out.extend(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, &text));
        }
        now != Proximity::Heard
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_blocker_is_said_once_and_the_quiet_ones_never() {
        let mut n = Notices::default();
        let said: Vec<Option<Blocker>> = [
            Some(Blocker::NoAutopilot),
            Some(Blocker::NoAutopilot),
            None,
            Some(Blocker::GuidOptions(4)),
            Some(Blocker::GuidOptions(4)),
            None,
            Some(Blocker::GuidOptions(4)),
        ]
        .into_iter()
        .map(|b| n.blocker(b))
        .collect();
        assert_eq!(said, [None, None, None, Some(Blocker::GuidOptions(4)), None, None, Some(Blocker::GuidOptions(4))]);
    }

    #[test]
    fn no_proximity_is_said_once_a_goal_after_two_seconds() {
        use Proximity::*;
        let mut n = Notices::default();
        let got: Vec<Proximity> =
            [(false, 10.0), (false, 11.9), (false, 12.0), (false, 13.0), (true, 14.0), (false, 20.0), (false, 23.0)]
                .iter()
                .map(|&(heard, t)| n.proximity(heard, t))
                .collect();
        // Said at 2 s and not again, even after readings came and went, until a new goal.
        assert_eq!(got, [Waiting, Waiting, SayWaiting, Waiting, Heard, Waiting, Waiting]);
        n.restart();
        assert_eq!([n.proximity(false, 30.0), n.proximity(false, 32.0)], [Waiting, SayWaiting]);
    }

    #[test]
    fn notes_are_taken_once() {
        let mut n = Notices::default();
        n.push("a".into());
        n.push("b".into());
        assert_eq!(n.take(), ["a", "b"]);
        assert!(n.take().is_empty());
    }
}
