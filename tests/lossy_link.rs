//! The bridge and the simulator wired in-process through a seeded lossy link (issue #7): the
//! same message exchange as over UDP in lockstep — every tick's state, the lockstep re-send
//! when a setpoint is owed, the timeout — with each message lost independently in either
//! direction. Deterministic, so a loss pattern that breaks a flight is reproducible from its
//! seed; the UDP version of the same faults is `tools/test_missions.py` through
//! `tools/faultproxy.py`.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use fieldpilot::bridge::{Bridge, BridgeConfig, State};
use fieldpilot::link::loopback::{Direction, Loopback, LoopbackConfig};
use fieldpilot::math::Vec3;
use fieldpilot::mission::{Geo, PX4_SITL_HOME, parse_plan};
use fieldpilot::rng::{ComponentRng, bernoulli, component_rng};
use fieldpilot::sitl::{Sitl, SitlConfig};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use fieldpilot::wire::Msg;
use fieldpilot::world::World;

#[derive(Debug, Default, Clone, PartialEq)]
struct Outcome {
    reached_s: Option<f64>,
    collided: bool,
    dropped: u64,
    delivered: u64,
    timeouts: u64,
    resends: u64,
    repeated: u64,
    final_position: [f64; 3],
}

struct Link {
    rng: ComponentRng,
    loss: f64,
    dropped: u64,
    delivered: u64,
}

impl Link {
    fn lost(&mut self) -> bool {
        let lost = bernoulli(&mut self.rng, self.loss);
        if lost {
            self.dropped += 1;
        } else {
            self.delivered += 1;
        }
        lost
    }
}

/// The waypoints of `missions/NAME.plan` in the world frame (ENU about the sim's origin).
fn waypoints(name: &str) -> Vec<Vec3> {
    let text = std::fs::read_to_string(format!("missions/{name}.plan")).unwrap();
    let plan = parse_plan(&text).unwrap();
    plan.items
        .iter()
        .filter(|it| it.command == 16)
        .map(|it| {
            let g = Geo { lat_deg: f64::from(it.x) * 1e-7, lon_deg: f64::from(it.y) * 1e-7, alt_m: 0.0 };
            let p = PX4_SITL_HOME.local_of(&g);
            Vec3::new(p.x, p.y, f64::from(it.z))
        })
        .collect()
}

/// Flies mission `name` (its world, vehicle 0 starting in the air) waypoint by waypoint as
/// bridge goals — what the bridge's mission mode does between take-off and landing.
fn fly(name: &str, loss: f64, seed: u64, resend: bool) -> Outcome {
    fly_with(name, loss, seed, resend, BridgeConfig::new(1))
}

fn fly_with(name: &str, loss: f64, seed: u64, resend: bool, bridge_cfg: BridgeConfig) -> Outcome {
    let world =
        World::from_file(std::path::Path::new(&format!("missions/worlds/{name}.toml"))).unwrap().only_vehicle(0);
    let spec = world.vehicles[0].clone();
    let mut goals = waypoints(name).into_iter();
    let mut cfg = SitlConfig::new(world, Quadrotor::new(VehicleParams::cf2x()));
    cfg.start_on_ground = false;
    let sitl = Sitl::try_new(cfg).unwrap();
    let mut bridge = Bridge::try_new(bridge_cfg, Quadrotor::new(VehicleParams::cf2x())).unwrap();
    let home = Vec3::new(spec.start_m[0], spec.start_m[1], 0.0);
    bridge.set_goal(goals.next().unwrap() - home, spec.target_yaw_rad, &mut Vec::new());
    let mut link = Link { rng: component_rng(seed, "test/lossy-link"), loss, dropped: 0, delivered: 0 };
    // Lockstep: re-send while a setpoint is owed (the server does it every 20 ms of wall
    // time within its 500 ms timeout; three tries stand for that here), then time out.
    let lcfg = LoopbackConfig { resend_tries: if resend { 3 } else { 0 }, ..LoopbackConfig::default() };
    let mut lb = Loopback::new(sitl, vec![bridge], lcfg);
    let mut pass = |_: Direction, _: &Msg, _: f64| !link.lost();
    let mut o = Outcome::default();
    while lb.sitl.time_s() < 60.0 {
        lb.step(&mut pass);
        let t = lb.sitl.time_s();
        let v = &lb.sitl.sim().vehicles()[0];
        if matches!(v.status(), fieldpilot::sim::VehicleStatus::Crashed { .. }) {
            o.collided = true;
            break;
        }
        if lb.bridges[0].state() == State::Reached {
            match goals.next() {
                Some(g) => lb.bridges[0].set_goal(g - home, spec.target_yaw_rad, &mut out_of_band()),
                None => {
                    o.reached_s = Some(t);
                    break;
                }
            }
        }
    }
    let p = lb.sitl.sim().vehicles()[0].state().position_m;
    o.final_position = [p.x, p.y, p.z];
    o.timeouts = lb.counts().timeouts;
    o.resends = lb.sitl.stats().lockstep_resends;
    o.repeated = lb.bridges[0].stats().repeated;
    o.dropped = link.dropped;
    o.delivered = link.delivered;
    o
}

fn out_of_band() -> Vec<Msg> {
    Vec::new()
}

const WORLDS: [&str; 3] = ["forest_crossing", "corridor", "trap_escape"];

#[test]
fn every_mission_world_is_flown_without_loss() {
    for w in WORLDS {
        let o = fly(w, 0.0, 1, true);
        assert!(o.reached_s.is_some() && !o.collided, "{w}: {o:?}");
        assert_eq!((o.timeouts, o.resends, o.dropped), (0, 0, 0), "{w}");
    }
}

#[test]
fn five_percent_loss_each_way_still_reaches_every_goal_without_collision() {
    for w in WORLDS {
        for seed in 1..=4 {
            let o = fly(w, 0.05, seed, true);
            assert!(o.reached_s.is_some() && !o.collided, "{w} seed {seed}: {o:?}");
            assert!(o.dropped > 100, "the link did lose messages: {o:?}");
            assert!(o.resends > 0 && o.repeated > 0, "lost setpoints were recovered by re-sends: {o:?}");
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_flight_under_loss() {
    let a = fly(WORLDS[0], 0.05, 7, true);
    let b = fly(WORLDS[0], 0.05, 7, true);
    assert_eq!(a, b);
}

#[test]
fn a_message_for_the_gcs_is_not_part_of_the_exchange() {
    // Guard for the harness itself: only the onboard link reaches the bridge, so a GCS
    // heartbeat the sim sends on its first tick is never seen by the filter.
    let world = World::from_file(std::path::Path::new("missions/worlds/corridor.toml")).unwrap().only_vehicle(0);
    let sitl = Sitl::try_new(SitlConfig::new(world, Quadrotor::new(VehicleParams::cf2x()))).unwrap();
    let bridge = Bridge::try_new(BridgeConfig::new(1), Quadrotor::new(VehicleParams::cf2x())).unwrap();
    let mut lb = Loopback::new(sitl, vec![bridge], LoopbackConfig::default());
    let mut seen_gcs = 0;
    lb.step(&mut |d: Direction, _: &Msg, _: f64| {
        seen_gcs += usize::from(!matches!(d, Direction::ToBridge(0) | Direction::ToSim(0)));
        true
    });
    assert_eq!(seen_gcs, 0);
    assert!(lb.counts().delivered > 0, "the onboard link did carry messages");
}

/// Opt-in measurement (`cargo test --release --test lossy_link -- --ignored --nocapture`):
/// missions reached without collision out of 3 worlds × 20 seeds, by loss rate, with and
/// without the lockstep re-send and the obstacle hold.
#[test]
#[ignore]
fn loss_sweep() {
    println!("| loss each way | re-send + hold 0.1 s | re-send, no hold | hold, no re-send | neither |");
    println!("|---|---|---|---|---|");
    for loss in [0.0, 0.02, 0.05, 0.1, 0.2] {
        let mut row = format!("| {:.0} % |", loss * 100.0);
        for (resend, hold) in [(true, 0.1), (true, 0.0), (false, 0.1), (false, 0.0)] {
            let (mut ok, mut n, mut collided) = (0, 0, 0);
            for w in WORLDS {
                for seed in 1..=20 {
                    let mut c = BridgeConfig::new(1);
                    c.obstacle_hold_s = hold;
                    let o = fly_with(w, loss, seed, resend, c);
                    n += 1;
                    ok += usize::from(o.reached_s.is_some() && !o.collided);
                    collided += usize::from(o.collided);
                }
            }
            row += &format!(" {ok}/{n} ({collided} collided) |");
        }
        println!("{row}");
    }
}
