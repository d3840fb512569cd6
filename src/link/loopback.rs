//! The simulator and its bridges wired in-process: the same message exchange as over UDP in
//! lockstep — every tick's state to each bridge, its setpoint back, the lockstep re-send
//! while a setpoint is owed, the timeout, the bridges' periodic ticks — with no sockets and
//! no clock, so a run is a pure function of its seed and of the `pass` filter that may drop
//! (or count) any message on the way. Deterministic runs of the whole system for tests,
//! golden digests and fault studies (`tests/lossy_link.rs`, `tests/golden.rs`).

use crate::bridge::{BRIDGE_COMPID, Bridge};
use crate::sitl::{Outgoing, Sitl};
use crate::wire::MavId;
use crate::wire::Msg;
use crate::wire::frame::Frame;
use mavlink::{MavHeader, MavlinkVersion};

/// Which way a message goes, and for which vehicle (index).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// From the simulator's onboard link of vehicle i to its bridge.
    ToBridge(usize),
    /// From bridge i to the simulator.
    ToSim(usize),
}

/// How the exchange runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopbackConfig {
    /// The bridges' clock in seconds per simulated second: 1 for real time; 0.1 stands for a
    /// 10× lockstep run, where a bridge's wall-clock timers run ten times slower than the
    /// simulation.
    pub bridge_clock_per_sim_s: f64,
    /// A bridge's periodic `tick` every this many control periods (1 = every tick).
    pub bridge_tick_every: u32,
    /// Lockstep re-sends while a setpoint is owed, before the tick times out (the server
    /// re-sends every 20 ms within its 500 ms timeout; a few stand for that here).
    pub resend_tries: u32,
}

impl Default for LoopbackConfig {
    fn default() -> Self {
        Self { bridge_clock_per_sim_s: 1.0, bridge_tick_every: 1, resend_tries: 3 }
    }
}

/// What one step did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StepCounts {
    /// Messages delivered / dropped by the filter.
    pub delivered: u64,
    /// Messages dropped by the filter.
    pub dropped: u64,
    /// Lockstep timeouts.
    pub timeouts: u64,
}

/// The simulator with one bridge per vehicle (bridge i flies vehicle i, system id i + 1).
#[derive(Debug)]
pub struct Loopback {
    /// The simulator.
    pub sitl: Sitl,
    /// The bridges.
    pub bridges: Vec<Bridge>,
    cfg: LoopbackConfig,
    out: Vec<Outgoing>,
    ticks: u64,
    counts: StepCounts,
}

impl Loopback {
    /// Wires `bridges` (one per vehicle, in order) to `sitl`.
    pub fn new(sitl: Sitl, bridges: Vec<Bridge>, cfg: LoopbackConfig) -> Self {
        Self { sitl, bridges, cfg, out: Vec::new(), ticks: 0, counts: StepCounts::default() }
    }

    /// Counters so far.
    pub fn counts(&self) -> StepCounts {
        self.counts
    }

    /// The bridges' clock now (s).
    pub fn bridge_time_s(&self) -> f64 {
        self.sitl.time_s() * self.cfg.bridge_clock_per_sim_s
    }

    fn deliver_to_sim(
        &mut self,
        i: usize,
        msgs: Vec<Msg>,
        t_s: f64,
        pass: &mut dyn FnMut(Direction, &Msg, f64) -> bool,
    ) {
        let header = MavHeader { system_id: (i + 1) as u32, component_id: BRIDGE_COMPID, sequence: 0 };
        for msg in msgs {
            if pass(Direction::ToSim(i), &msg, t_s) {
                self.counts.delivered += 1;
                let f = Frame { header, version: MavlinkVersion::V2, msg, signed: false };
                self.sitl.handle(2 * i, &f, &mut self.out);
            } else {
                self.counts.dropped += 1;
            }
        }
    }

    /// Delivers what the simulator sent on the onboard links, and the answers, until nobody
    /// has more to say.
    fn exchange(&mut self, pass: &mut dyn FnMut(Direction, &Msg, f64) -> bool) {
        let t = self.sitl.time_s();
        let now = self.bridge_time_s();
        let n = self.bridges.len();
        for _ in 0..10 {
            if self.out.is_empty() {
                break;
            }
            let mut answers: Vec<Vec<Msg>> = vec![Vec::new(); n];
            for o in std::mem::take(&mut self.out) {
                let i = o.link / 2;
                if o.link % 2 != 0 || i >= n {
                    continue;
                }
                if pass(Direction::ToBridge(i), &o.msg, t) {
                    self.counts.delivered += 1;
                    self.bridges[i].handle(&o.msg, o.system_id, o.component_id, now, &mut answers[i]);
                } else {
                    self.counts.dropped += 1;
                }
            }
            for (i, a) in answers.into_iter().enumerate() {
                self.deliver_to_sim(i, a, t, pass);
            }
        }
        self.out.retain(|o| o.link % 2 == 0);
    }

    /// One control period: the simulator steps, its messages are exchanged, lockstep re-sends
    /// and times out as the server would, and the bridges tick when due.
    pub fn step(&mut self, pass: &mut dyn FnMut(Direction, &Msg, f64) -> bool) {
        self.sitl.step(&mut self.out);
        self.exchange(pass);
        let mut tries = 0;
        while self.sitl.waiting_for_setpoints() && tries < self.cfg.resend_tries {
            self.sitl.resend_lockstep_state(&mut self.out);
            self.exchange(pass);
            tries += 1;
        }
        if self.sitl.waiting_for_setpoints() {
            self.counts.timeouts += 1;
            self.sitl.lockstep_timed_out(&mut self.out);
        }
        self.ticks += 1;
        if self.ticks.is_multiple_of(u64::from(self.cfg.bridge_tick_every.max(1))) {
            let now = self.bridge_time_s();
            let t = self.sitl.time_s();
            for i in 0..self.bridges.len() {
                let mut tick = Vec::new();
                self.bridges[i].tick(now, &mut tick);
                self.deliver_to_sim(i, tick, t, pass);
            }
        }
        self.out.retain(|o| o.link % 2 == 0);
    }

    /// Hands a message to bridge `i` from outside (a ground station's goal or command).
    pub fn to_bridge(&mut self, i: usize, msg: &Msg, from: MavId, pass: &mut dyn FnMut(Direction, &Msg, f64) -> bool) {
        let mut answers = Vec::new();
        let now = self.bridge_time_s();
        self.bridges[i].handle(msg, from.system, from.component, now, &mut answers);
        let t = self.sitl.time_s();
        self.deliver_to_sim(i, answers, t, pass);
    }
}

/// A filter that passes everything.
pub fn pass_all(_: Direction, _: &Msg, _: f64) -> bool {
    true
}
