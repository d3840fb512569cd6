//! What the bridge tells its user: why it does not fly (a blocker, no proximity) and what it
//! changed on the autopilot — each said once, as a STATUSTEXT and a log line.

use super::*;

impl Bridge {
    /// Says why the bridge is not commanding, once per reason (a STATUSTEXT and a log line).
    pub(super) fn say_blocker(&mut self, out: &mut Vec<Msg>) {
        let b = self.facts.blocker(&self.cfg);
        if b == self.blocked {
            return;
        }
        if let Some(b) = &b
            && !matches!(b, Blocker::NoAutopilot | Blocker::Asking(_))
        {
            let text = b.text();
            tracing::warn!(target: "fieldpilot::bridge", system = self.cfg.target_system, "{text}");
            out.extend(statustext(m::MavSeverity::MAV_SEVERITY_WARNING, &text));
        }
        self.blocked = b;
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
        if self.obstacles.rx_s.is_some() || self.cfg.no_proximity_ok {
            self.no_proximity_since_s = None;
            return false;
        }
        let since = *self.no_proximity_since_s.get_or_insert(now_s);
        if now_s - since >= 2.0 && !self.no_proximity_said {
            self.no_proximity_said = true;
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
        true
    }
}
