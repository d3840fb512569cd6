//! When the simulator ticks: in real time (or a multiple of it), or in lockstep — a tick
//! waits until every vehicle under offboard control has answered the last state with a
//! setpoint, re-sending that state every `resend_s` while it waits and giving up after
//! `timeout_s`. Pure, with the clock injected (wall seconds since the server started), so
//! the schedule is tested without sockets; `link::sim_server` asks it what to do next.

/// How the server paces the simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaceConfig {
    /// Simulated seconds per wall second; 0 = as fast as possible (lockstep only).
    pub speed: f64,
    /// Wait for owed setpoints before a tick.
    pub lockstep: bool,
    /// Longest wait for setpoints (wall s).
    pub timeout_s: f64,
    /// While a setpoint is owed, re-send the tick's state this often (wall s); `None` = never.
    pub resend_s: Option<f64>,
}

/// What to do now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Next {
    /// Step the simulation; `timed_out` when lockstep gave up waiting.
    Tick {
        /// The wait for setpoints timed out.
        timed_out: bool,
    },
    /// Re-send the last tick's state to the vehicles that owe a setpoint.
    Resend,
    /// Wait for input until this wall time (s), or without a limit (`None`).
    Wait {
        /// Wake-up time (wall s since start).
        until_s: Option<f64>,
    },
}

/// The schedule's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pacer {
    cfg: PaceConfig,
    /// Wall time the last tick was taken (the lockstep timeout runs from there).
    tick_s: f64,
    /// Next lockstep re-send (wall s).
    resend_at_s: Option<f64>,
}

impl Pacer {
    /// A schedule whose first tick is ready at wall time `now_s`.
    pub fn new(cfg: PaceConfig, now_s: f64) -> Self {
        Self { cfg, tick_s: now_s, resend_at_s: cfg.resend_s.map(|d| now_s + d) }
    }

    /// What to do at wall time `now_s`, with `sim_s` of simulated time done and `waiting`
    /// true while some vehicle owes its setpoint for the current tick.
    pub fn next(&self, now_s: f64, sim_s: f64, waiting: bool) -> Next {
        let waiting = self.cfg.lockstep && waiting;
        let paced = (self.cfg.speed > 0.0).then(|| sim_s / self.cfg.speed);
        if waiting && self.resend_at_s.is_some_and(|r| now_s >= r) {
            return Next::Resend;
        }
        let tick_at = if waiting {
            let lock = self.tick_s + self.cfg.timeout_s;
            Some(paced.map_or(lock, |p| p.max(lock)))
        } else {
            paced
        };
        if tick_at.is_none_or(|t| now_s >= t) {
            return Next::Tick { timed_out: waiting };
        }
        let until_s = match (waiting, tick_at, self.resend_at_s) {
            (true, Some(t), Some(r)) => Some(t.min(r)),
            _ => tick_at,
        };
        Next::Wait { until_s }
    }

    /// A tick was taken at `now_s`.
    pub fn ticked(&mut self, now_s: f64) {
        self.tick_s = now_s;
        self.resend_at_s = self.cfg.resend_s.map(|d| now_s + d);
    }

    /// A re-send went out at `now_s`.
    pub fn resent(&mut self, now_s: f64) {
        self.resend_at_s = self.cfg.resend_s.map(|d| now_s + d);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LOCKSTEP: PaceConfig = PaceConfig { speed: 0.0, lockstep: true, timeout_s: 0.5, resend_s: Some(0.02) };

    #[test]
    fn lockstep_ticks_on_answers_resends_while_waiting_and_gives_up_at_the_timeout() {
        let mut p = Pacer::new(LOCKSTEP, 0.0);
        // GIVEN nobody owes a setpoint WHEN asked THEN tick at once (flat out).
        assert_eq!(p.next(0.0, 0.0, false), Next::Tick { timed_out: false });
        p.ticked(0.0);
        // GIVEN a setpoint is owed WHEN 10 ms pass THEN wait for the re-send time.
        assert_eq!(p.next(0.01, 0.02, true), Next::Wait { until_s: Some(0.02) });
        // At 20 ms: re-send; then the next re-send 20 ms later.
        assert_eq!(p.next(0.02, 0.02, true), Next::Resend);
        p.resent(0.02);
        assert_eq!(p.next(0.03, 0.02, true), Next::Wait { until_s: Some(0.04) });
        // The answer arrives: tick.
        assert_eq!(p.next(0.031, 0.02, false), Next::Tick { timed_out: false });
        p.ticked(0.031);
        // No answer at all: re-sends every 20 ms, then the timeout 500 ms after the tick.
        let mut now = 0.031;
        let mut resends = 0;
        loop {
            match p.next(now, 0.04, true) {
                Next::Resend => {
                    resends += 1;
                    p.resent(now);
                }
                Next::Tick { timed_out } => {
                    assert!(timed_out);
                    break;
                }
                Next::Wait { until_s } => now = until_s.unwrap_or(now),
            }
        }
        assert!((now - 0.531).abs() < 1e-9, "{now}");
        assert_eq!(resends, 24);
    }

    #[test]
    fn real_time_ticks_on_the_simulated_clock_divided_by_the_speed() {
        let cfg = PaceConfig { speed: 10.0, lockstep: false, timeout_s: 0.5, resend_s: None };
        let p = Pacer::new(cfg, 0.0);
        // 2 s simulated at 10x is due at 0.2 s of wall time.
        assert_eq!(p.next(0.1, 2.0, false), Next::Wait { until_s: Some(0.2) });
        assert_eq!(p.next(0.2, 2.0, false), Next::Tick { timed_out: false });
        // Owed setpoints do not hold a run that is not in lockstep.
        assert_eq!(p.next(0.2, 2.0, true), Next::Tick { timed_out: false });
        // In lockstep at 10x, a slow answer is waited for up to the timeout.
        let l = Pacer::new(PaceConfig { lockstep: true, ..cfg }, 0.0);
        assert_eq!(l.next(0.2, 2.0, true), Next::Wait { until_s: Some(0.5) });
    }
}
