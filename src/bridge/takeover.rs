//! How the bridge takes the vehicle over and how it notices that someone took it back: the
//! OFFBOARD (or GUIDED) requests, rate limited; the ACCEPTED that shows the take-over before a
//! 1 Hz HEARTBEAT does; the heartbeat built before the switch that must not undo that ACK; and
//! the preemption — out of OFFBOARD after having had it, someone else chose the mode.
//!
//! Pure and small: the bridge asks it what to do and tells it what it heard.

/// Mode requests go out at most this often (s): one per heartbeat period would be too slow
/// after a refusal, one per state too many.
const REQUEST_EVERY_S: f64 = 0.5;
/// An ACCEPTED later than this after the request answers something else (s).
const ACK_WITHIN_S: f64 = 2.0;
/// A heartbeat this soon after the ACK may have been built before the switch (s).
const ACK_OUTLIVES_HEARTBEAT_S: f64 = 0.2;

/// The take-over of one goal.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct TakeOver {
    /// OFFBOARD was seen (or acknowledged) under this bridge's setpoints since the goal was set.
    took_over: bool,
    /// When the bridge last asked for OFFBOARD, until its ACK came or another mode was asked for.
    asked_s: Option<f64>,
    /// When the autopilot ACCEPTED the take-over: known before a 1 Hz HEARTBEAT shows it
    /// (PX4 SIH: a ground station switching to Hold within that second was taken for "not
    /// yet", and the bridge took the vehicle back).
    acked_s: Option<f64>,
    /// When any mode was last asked for.
    requested_s: f64,
}

impl Default for TakeOver {
    fn default() -> Self {
        Self { took_over: false, asked_s: None, acked_s: None, requested_s: f64::NEG_INFINITY }
    }
}

/// What a heartbeat out of OFFBOARD means for the take-over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Seen {
    /// Nothing changes (not taken over yet, or still in OFFBOARD).
    Nothing,
    /// Someone else chose the mode after the bridge had the vehicle.
    Preempted,
}

impl TakeOver {
    /// A new goal (or a new wait for OFFBOARD): OFFBOARD has to be seen again before leaving
    /// it is a preemption.
    pub(super) fn restart(&mut self) {
        self.took_over = false;
    }

    /// Whether to ask for OFFBOARD now (just after a fresh setpoint went out: PX4 enters
    /// OFFBOARD only with one). A yes is remembered, for the ACK.
    pub(super) fn ask_offboard(&mut self, now_s: f64) -> bool {
        let ask = self.may_request(now_s);
        if ask {
            self.asked_s = Some(now_s);
        }
        ask
    }

    /// Whether to ask for Hold now. The ACK that comes is Hold's, not a take-over's.
    pub(super) fn ask_hold(&mut self, now_s: f64) -> bool {
        let ask = self.may_request(now_s);
        if ask {
            self.asked_s = None;
        }
        ask
    }

    fn may_request(&mut self, now_s: f64) -> bool {
        let ask = now_s - self.requested_s > REQUEST_EVERY_S;
        if ask {
            self.requested_s = now_s;
        }
        ask
    }

    /// An ACCEPTED DO_SET_MODE while the bridge flies a goal: true when it answers the
    /// take-over (the vehicle is in OFFBOARD from now on).
    pub(super) fn on_accepted(&mut self, now_s: f64) -> bool {
        if !self.asked_s.is_some_and(|t| now_s - t < ACK_WITHIN_S) {
            return false;
        }
        self.asked_s = None;
        self.took_over = true;
        self.acked_s = Some(now_s);
        true
    }

    /// Whether a heartbeat's mode is to be believed: one built just before the switch to
    /// OFFBOARD can come just after its ACK, and does not undo it.
    pub(super) fn believe(&self, shows_offboard: bool, now_s: f64) -> bool {
        shows_offboard || !self.acked_s.is_some_and(|t| now_s - t < ACK_OUTLIVES_HEARTBEAT_S)
    }

    /// The mode a heartbeat shows, while the bridge flies a goal: in OFFBOARD the bridge has
    /// the vehicle; out of it after having had it, someone else chose the mode.
    pub(super) fn see(&mut self, in_offboard: bool) -> Seen {
        if in_offboard {
            self.took_over = true;
            Seen::Nothing
        } else if self.took_over {
            self.took_over = false;
            Seen::Preempted
        } else {
            Seen::Nothing
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One event of the table: what the machine is told, at what time.
    #[derive(Debug, Clone, Copy)]
    enum In {
        AskOffboard,
        AskHold,
        Accepted,
        Heartbeat { offboard: bool },
    }

    /// What it answers: a request sent or not, an ACK taken or not, a heartbeat's mode
    /// believed, a preemption.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    enum Out {
        Sent(bool),
        Taken(bool),
        Believed(bool, Seen),
    }

    fn run(events: &[(f64, In)]) -> Vec<Out> {
        let mut t = TakeOver::default();
        events
            .iter()
            .map(|&(now, e)| match e {
                In::AskOffboard => Out::Sent(t.ask_offboard(now)),
                In::AskHold => Out::Sent(t.ask_hold(now)),
                In::Accepted => Out::Taken(t.on_accepted(now)),
                In::Heartbeat { offboard } => {
                    let believed = t.believe(offboard, now);
                    let seen = if believed { t.see(offboard) } else { Seen::Nothing };
                    Out::Believed(believed, seen)
                }
            })
            .collect()
    }

    #[test]
    fn requests_are_rate_limited_across_modes() {
        use In::*;
        let got = run(&[(0.0, AskOffboard), (0.2, AskOffboard), (0.4, AskHold), (0.6, AskHold), (1.2, AskOffboard)]);
        assert_eq!(got, [Out::Sent(true), Out::Sent(false), Out::Sent(false), Out::Sent(true), Out::Sent(true)]);
    }

    #[test]
    fn an_ack_takes_over_only_when_it_answers_an_offboard_request() {
        use In::*;
        // No request: not ours. A request 3 s ago: too late. Hold asked after OFFBOARD: Hold's ACK.
        assert_eq!(run(&[(0.0, Accepted)]), [Out::Taken(false)]);
        assert_eq!(run(&[(0.0, AskOffboard), (3.0, Accepted)]), [Out::Sent(true), Out::Taken(false)]);
        assert_eq!(
            run(&[(0.0, AskOffboard), (0.6, AskHold), (0.7, Accepted)]),
            [Out::Sent(true), Out::Sent(true), Out::Taken(false)]
        );
        // Answered once only.
        assert_eq!(
            run(&[(0.0, AskOffboard), (0.1, Accepted), (0.2, Accepted)]),
            [Out::Sent(true), Out::Taken(true), Out::Taken(false)]
        );
    }

    #[test]
    fn a_heartbeat_built_before_the_switch_does_not_undo_the_ack() {
        use In::*;
        let got = run(&[
            (0.0, AskOffboard),
            (0.10, Accepted),
            (0.15, Heartbeat { offboard: false }),
            (0.40, Heartbeat { offboard: false }),
        ]);
        // The early one is not believed; the later one is, and it is a preemption (a ground
        // station switched to Hold right after the take-over).
        assert_eq!(
            got,
            [
                Out::Sent(true),
                Out::Taken(true),
                Out::Believed(false, Seen::Nothing),
                Out::Believed(true, Seen::Preempted)
            ]
        );
    }

    #[test]
    fn leaving_offboard_is_a_preemption_only_after_having_it() {
        use In::*;
        let before = run(&[(0.0, Heartbeat { offboard: false }), (1.0, Heartbeat { offboard: false })]);
        assert_eq!(before, [Out::Believed(true, Seen::Nothing); 2]);
        let after = run(&[
            (0.0, Heartbeat { offboard: true }),
            (1.0, Heartbeat { offboard: false }),
            (2.0, Heartbeat { offboard: false }),
        ]);
        assert_eq!(
            after,
            [
                Out::Believed(true, Seen::Nothing),
                Out::Believed(true, Seen::Preempted),
                Out::Believed(true, Seen::Nothing)
            ]
        );
        let mut t = TakeOver::default();
        assert_eq!(t.see(true), Seen::Nothing);
        t.restart();
        assert_eq!(t.see(false), Seen::Nothing, "a new goal forgets the old take-over");
    }
}
