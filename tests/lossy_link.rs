//! The bridge and the simulator wired in-process through a seeded lossy link (issue #7): the
//! same message exchange as over UDP in lockstep — every tick's state, the lockstep re-send
//! when a setpoint is owed, the timeout — with each message lost independently in either
//! direction. Deterministic, so a loss pattern that breaks a flight is reproducible from its
//! seed; the UDP version of the same faults is `tools/test_missions.py` through
//! `tools/faultproxy.py`.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use fieldpilot::bridge::{Bridge, BridgeConfig, State};
use fieldpilot::math::Vec3;
use fieldpilot::mission::{Geo, PX4_SITL_HOME, parse_plan};
use fieldpilot::rng::{ComponentRng, bernoulli, component_rng};
use fieldpilot::sitl::{Outgoing, Sitl, SitlConfig};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use fieldpilot::wire::Msg;
use fieldpilot::wire::dialect::std_msgs as m;
use fieldpilot::wire::frame::Frame;
use fieldpilot::world::World;
use mavlink::{MavHeader, MavlinkVersion};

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

/// Delivers everything in `out` (sim → bridge on the onboard link, bridge → sim), losing
/// each message with the link's probability, until nobody has anything more to say.
fn exchange(sitl: &mut Sitl, bridge: &mut Bridge, out: &mut Vec<Outgoing>, link: &mut Link, now_s: f64) {
    let hdr = MavHeader { system_id: 1, component_id: 196, sequence: 0 };
    let mut to_sim = Vec::new();
    for _ in 0..10 {
        if out.is_empty() {
            break;
        }
        for o in out.drain(..) {
            if o.link == 0 && !link.lost() {
                bridge.handle(&o.msg, o.system_id, o.component_id, now_s, &mut to_sim);
            }
        }
        for msg in to_sim.drain(..) {
            if !link.lost() {
                sitl.handle(0, &Frame { header: hdr, version: MavlinkVersion::V2, msg, signed: false }, out);
            }
        }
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
    let mut sitl = Sitl::try_new(cfg).unwrap();
    let mut bridge = Bridge::try_new(bridge_cfg, Quadrotor::new(VehicleParams::cf2x())).unwrap();
    let home = Vec3::new(spec.start_m[0], spec.start_m[1], 0.0);
    bridge.set_goal(goals.next().unwrap() - home, spec.target_yaw_rad, &mut Vec::new());
    let mut link = Link { rng: component_rng(seed, "test/lossy-link"), loss, dropped: 0, delivered: 0 };
    let mut out = Vec::new();
    let mut o = Outcome::default();
    while sitl.time_s() < 60.0 {
        sitl.step(&mut out);
        let t = sitl.time_s();
        exchange(&mut sitl, &mut bridge, &mut out, &mut link, t);
        // Lockstep: re-send while a setpoint is owed (the server does it every 20 ms of wall
        // time within its 500 ms timeout; three tries stand for that here), then time out.
        let mut tries = 0;
        while resend && sitl.waiting_for_setpoints() && tries < 3 {
            sitl.resend_lockstep_state(&mut out);
            exchange(&mut sitl, &mut bridge, &mut out, &mut link, t);
            tries += 1;
        }
        if sitl.waiting_for_setpoints() {
            o.timeouts += 1;
            sitl.lockstep_timed_out(&mut out);
        }
        let mut tick = Vec::new();
        bridge.tick(t, &mut tick);
        for msg in tick {
            if !link.lost() {
                let hdr = MavHeader { system_id: 1, component_id: 196, sequence: 0 };
                sitl.handle(0, &Frame { header: hdr, version: MavlinkVersion::V2, msg, signed: false }, &mut out);
            }
        }
        out.retain(|x| x.link == 0);
        let v = &sitl.sim().vehicles()[0];
        if matches!(v.status(), fieldpilot::sim::VehicleStatus::Crashed { .. }) {
            o.collided = true;
            break;
        }
        if bridge.state() == State::Reached {
            match goals.next() {
                Some(g) => bridge.set_goal(g - home, spec.target_yaw_rad, &mut out_of_band()),
                None => {
                    o.reached_s = Some(t);
                    break;
                }
            }
        }
    }
    let p = sitl.sim().vehicles()[0].state().position_m;
    o.final_position = [p.x, p.y, p.z];
    o.dropped = link.dropped;
    o.delivered = link.delivered;
    o.resends = sitl.stats().lockstep_resends;
    o.repeated = bridge.stats().repeated;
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
    // Guard for the harness itself: only the onboard link (0) reaches the bridge.
    let mut out = vec![Outgoing {
        link: 1,
        system_id: 1,
        component_id: 1,
        sequence: None,
        msg: Msg::Std(m::MavMessage::HEARTBEAT(m::HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: m::MavType::MAV_TYPE_QUADROTOR,
            autopilot: m::MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: m::MavModeFlag::empty(),
            system_status: m::MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        })),
    }];
    let world = World::from_file(std::path::Path::new("missions/worlds/corridor.toml")).unwrap();
    let mut sitl = Sitl::try_new(SitlConfig::new(world, Quadrotor::new(VehicleParams::cf2x()))).unwrap();
    let mut bridge = Bridge::try_new(BridgeConfig::new(1), Quadrotor::new(VehicleParams::cf2x())).unwrap();
    let mut link = Link { rng: component_rng(1, "test/lossy-link"), loss: 0.0, dropped: 0, delivered: 0 };
    exchange(&mut sitl, &mut bridge, &mut out, &mut link, 0.0);
    assert_eq!(link.delivered, 0);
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
