//! Regression for issue #17: a mission under combined faults ended in a failsafe Hold instead
//! of landing, about one run in seven of the combined-fault mission test.
//!
//! The old behaviour: at the end of a mission the bridge sent NAV_LAND once, went idle and
//! stopped streaming setpoints, and repeated the command only every 0.5 s of its own (wall)
//! clock while the autopilot still showed OFFBOARD. At `--speed 10` that is 5 s of simulated
//! time, while PX4's offboard-loss failsafe fires after COM_OF_LOSS_T = 1 s: a lost NAV_LAND
//! left the vehicle in Hold (the failsafe), the bridge saw "not OFFBOARD", gave up, and the
//! vehicle hovered over its landing point for ever.
//!
//! Here the bridge and the simulator are wired in-process, the bridge's clock runs at a tenth
//! of simulated time (a 10x lockstep run), a seeded 5 % loss drops messages both ways, and on
//! top the hand-back's first commands are dropped and the autopilot's heartbeats (the mode
//! report) are held back for two simulated seconds once the hand-back starts.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use fieldpilot::wire::MavId;

use common::{forest_crossing_in_the_air, mission_start};
use fieldpilot::bridge::State;
use fieldpilot::link::loopback::Direction;
use fieldpilot::rng::{ComponentRng, bernoulli, component_rng};
use fieldpilot::wire::Msg;
use fieldpilot::wire::Px4Mode;
use fieldpilot::wire::dialect::std_msgs as m;

/// Simulated seconds per second of the bridge's clock (the wall clock of `--speed 10`).
const SPEED: f64 = 10.0;

/// What goes between bridge and sim: a seeded loss on everything, plus the faults of the race.
struct Faults {
    rng: ComponentRng,
    loss: f64,
    /// Hand-back commands (NAV_LAND / RTL / DO_SET_MODE Hold after the mission) still to drop.
    drop_handback_commands: u32,
    /// Simulated time when the first hand-back command went out.
    handback_started_s: Option<f64>,
    /// How long after that the autopilot's heartbeats do not reach the bridge (s, simulated).
    hold_back_heartbeats_s: f64,
    /// How long after that nothing from the bridge reaches the sim (s, simulated): long enough
    /// and the offboard-loss failsafe wins whatever the bridge does.
    blackout_s: f64,
    /// The autopilot said "Failsafe: offboard setpoints lost" (seen before any loss).
    failsafe_seen: bool,
}

fn is_handback_command(msg: &Msg) -> bool {
    match msg {
        Msg::Std(m::MavMessage::COMMAND_LONG(c)) => {
            matches!(c.command, m::MavCmd::MAV_CMD_NAV_LAND | m::MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH)
                || (c.command == m::MavCmd::MAV_CMD_DO_SET_MODE && c.param2 == 4.0)
        }
        _ => false,
    }
}

impl Faults {
    fn passes_to_sim(&mut self, msg: &Msg, t_s: f64) -> bool {
        if is_handback_command(msg) {
            self.handback_started_s.get_or_insert(t_s);
            if self.drop_handback_commands > 0 {
                self.drop_handback_commands -= 1;
                return false;
            }
        }
        if self.handback_started_s.is_some_and(|t0| t_s < t0 + self.blackout_s) {
            return false;
        }
        !bernoulli(&mut self.rng, self.loss)
    }

    fn passes_to_bridge(&mut self, msg: &Msg, t_s: f64) -> bool {
        self.failsafe_seen |= matches!(msg, Msg::Std(m::MavMessage::STATUSTEXT(s))
            if s.text.to_str().is_ok_and(|x| x.contains("offboard setpoints lost")));
        if matches!(msg, Msg::Std(m::MavMessage::HEARTBEAT(_)))
            && self.handback_started_s.is_some_and(|t0| t_s < t0 + self.hold_back_heartbeats_s)
        {
            return false;
        }
        !bernoulli(&mut self.rng, self.loss)
    }
}

#[derive(Debug)]
struct Run {
    landed_and_disarmed_s: Option<f64>,
    failsafe_hold_seen: bool,
    final_mode: Px4Mode,
    bridge_state: State,
}

/// Flies `missions/forest_crossing.plan` (take-off, one waypoint, land) started in the air.
fn fly(seed: u64, drop_handback_commands: u32, hold_back_heartbeats_s: f64, blackout_s: f64) -> Run {
    let mut faults = Faults {
        rng: component_rng(seed, "test/regress-17"),
        loss: 0.05,
        drop_handback_commands,
        handback_started_s: None,
        hold_back_heartbeats_s,
        blackout_s,
        failsafe_seen: false,
    };
    let mut lb = forest_crossing_in_the_air(1.0 / SPEED);
    let mut pass = |d: Direction, msg: &Msg, t: f64| match d {
        Direction::ToSim(_) => faults.passes_to_sim(msg, t),
        Direction::ToBridge(_) => faults.passes_to_bridge(msg, t),
    };
    lb.to_bridge(0, &mission_start(), MavId::new(245, 190), &mut pass);
    let mut landed_and_disarmed_s = None;
    // The bridge's 20 Hz wall-clock tick: 0.05 s of its clock is 0.5 s simulated at 10x,
    // i.e. every 25th control period (bridge_tick_every above).
    while lb.sitl.time_s() < 120.0 {
        lb.step(&mut pass);
        let landed = lb.sitl.sim().vehicles()[0].status() == fieldpilot::sim::VehicleStatus::Landed;
        if landed && !lb.sitl.armed(0) {
            landed_and_disarmed_s = Some(lb.sitl.time_s());
            break;
        }
    }
    Run {
        landed_and_disarmed_s,
        failsafe_hold_seen: faults.failsafe_seen,
        final_mode: lb.sitl.mode(0),
        bridge_state: lb.bridges[0].state(),
    }
}

#[test]
fn the_mission_lands_when_the_first_hand_back_commands_are_lost_and_the_mode_report_is_late() {
    for seed in 1..=3 {
        let r = fly(seed, 2, 2.0, 0.0);
        assert!(r.landed_and_disarmed_s.is_some(), "seed {seed}: the vehicle did not land: {r:?}");
        assert!(!r.failsafe_hold_seen, "seed {seed}: the offboard-loss failsafe fired: {r:?}");
        assert_eq!(r.final_mode, Px4Mode::Land, "seed {seed}");
        assert_eq!(r.bridge_state, State::Idle, "seed {seed}: the hand-back finished");
    }
}

#[test]
fn the_mission_lands_without_faults_too() {
    let r = fly(4, 0, 0.0, 0.0);
    assert!(r.landed_and_disarmed_s.is_some() && !r.failsafe_hold_seen, "{r:?}");
}

#[test]
fn when_the_failsafe_wins_anyway_the_bridge_finishes_the_hand_back() {
    // Nothing from the bridge gets through for 1.5 s of simulated time after the hand-back
    // starts, so the offboard-loss failsafe (COM_OF_LOSS_T = 1 s) puts the vehicle in Hold.
    // The bridge sees the failsafe's Hold (HEARTBEAT system_status CRITICAL, as PX4 sends it),
    // not a pilot's choice, and lands the vehicle as the mission asked.
    for seed in 1..=2 {
        let r = fly(seed, 0, 0.0, 1.5);
        assert!(r.failsafe_hold_seen, "seed {seed}: the blackout did trigger the failsafe: {r:?}");
        assert!(r.landed_and_disarmed_s.is_some(), "seed {seed}: the vehicle did not land: {r:?}");
        assert_eq!(r.final_mode, Px4Mode::Land, "seed {seed}");
        assert_eq!(r.bridge_state, State::Idle, "seed {seed}");
    }
}
