//! Golden digests (rapier's `snapshot_portability` habit): a seeded run of the whole system
//! and a cell of the paper's Table 2, each reduced to one FNV-1a digest that must not move.
//! A digest that moves means the arithmetic changed, not necessarily that something broke:
//!
//! - if the change was meant to alter the physics, the controllers or the scoring, check the
//!   tables and the main job still say what the README says, then re-mint with
//!   `cargo test --release --test golden -- --nocapture` (each test prints its digest) and
//!   paste the new constant here, saying why in the commit;
//! - if it was not (a refactor, a faster kernel said to keep the arithmetic), it is a bug.
//!
//! Bit-level digests of f64 results hold on one platform and compiler; a port that changes
//! the float library may need re-minting (the tolerance-based tests live elsewhere).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use fieldpilot::bridge::{Bridge, BridgeConfig};
use fieldpilot::control::AvoidParams;
use fieldpilot::control::Avoider;
use fieldpilot::control::DrlCascade;
use fieldpilot::control::apf::{ApfParams, ApfVariant};
use fieldpilot::eval::experiment::{Experiment, cell_config, run, to_jsonl};
use fieldpilot::eval::tables::{Table, cells};
use fieldpilot::link::loopback::{Loopback, LoopbackConfig, pass_all};
use fieldpilot::math::Vec3;
use fieldpilot::sim::VehicleStatus;
use fieldpilot::sitl::{Sitl, SitlConfig};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use fieldpilot::world::scenario::{CrossingParams, crossing};

/// FNV-1a, 64 bit.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for x in b {
            self.0 ^= u64::from(*x);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn f64(&mut self, v: f64) {
        self.bytes(&v.to_bits().to_le_bytes());
    }
}

/// `fieldpilot fly`'s default run (the crossing of seed 2 in a (0.7, 12) forest, three
/// vehicles, controller 1, closest-point obstacles), with the simulator and the bridges
/// wired in-process in lockstep instead of over loopback UDP: the positions of every
/// vehicle at every control period until all have reached or 60 s.
#[test]
fn golden_fly_default_run_in_process() {
    const GOLDEN: u64 = 0x937915877f87348e;
    let model = Quadrotor::new(VehicleParams::cf2x());
    let world = crossing(&CrossingParams::paper(0.7, 12), 2).unwrap();
    let mut cfg = SitlConfig::new(world.clone(), model.clone());
    cfg.start_on_ground = false;
    cfg.seed = 2;
    let bridges = world
        .vehicles
        .iter()
        .enumerate()
        .map(|(i, v)| {
            // The paper's controller 1, pinned whatever the bridge's default (fieldpilot's
            // method is a parameter away, issue #15): this digest guards the reproduction.
            let c = BridgeConfig { apf: ApfParams::default(), shaping: None, ..BridgeConfig::new((i + 1) as u8) };
            let mut b = Bridge::try_new(c, model.clone()).unwrap();
            let home = Vec3::new(v.start_m[0], v.start_m[1], world.room.floor_m);
            b.set_goal(Vec3::from(v.target_m) - home, v.target_yaw_rad, &mut Vec::new());
            b
        })
        .collect();
    // The bridges' 50 ms wall-clock tick, at real time: every 2.5 control periods, taken as 3.
    let lcfg = LoopbackConfig { bridge_tick_every: 3, ..LoopbackConfig::default() };
    let mut lb = Loopback::new(Sitl::try_new(cfg).unwrap(), bridges, lcfg);
    let mut h = Fnv::new();
    let mut reached: Vec<Option<f64>> = vec![None; world.vehicles.len()];
    while lb.sitl.time_s() < 60.0 && reached.iter().any(Option::is_none) {
        lb.step(&mut pass_all);
        for (i, v) in lb.sitl.sim().vehicles().iter().enumerate() {
            let p = v.state().position_m;
            h.f64(p.x);
            h.f64(p.y);
            h.f64(p.z);
            let target = Vec3::from(world.vehicles[i].target_m);
            if reached[i].is_none()
                && ((p - target).norm() <= 0.1 || matches!(v.status(), VehicleStatus::Crashed { .. }))
            {
                reached[i] = Some(lb.sitl.time_s());
            }
        }
    }
    println!("golden_fly_default_run_in_process: reached {reached:?}, digest {:#018x}", h.0);
    assert!(reached.iter().all(Option::is_some), "every vehicle arrives: {reached:?}");
    assert_eq!(h.0, GOLDEN, "the default fly run changed (see this file's header before re-minting)");
}

/// Table 2's (0.7, 12) cell of controller 1, 20 trials of master seed 1: every record as
/// `fieldpilot eval --out` writes it to JSON lines, less each line's `config` (a hash of the
/// parameters' Debug text, which moves whenever a parameter is added, not with the arithmetic).
#[test]
fn golden_table2_cell() {
    const GOLDEN: u64 = 0x9c7d1c102ced2e2a;
    let model = Quadrotor::new(VehicleParams::cf2x());
    let cascade = DrlCascade::shipped(model.clone());
    let cells = cells(Table::Crossing, &AvoidParams::default(), &[(0.7, 12)], &[Avoider::Paper(ApfVariant::Full)]);
    let e = Experiment { cells, trials: 20, seed: 1, threads: 2 };
    let records = run(&model, &cascade, &e, &|_, _| {});
    let jsonl = to_jsonl(&e, &records);
    let config = format!(",\"config\":\"{}\"", cell_config(&e.cells[0]));
    assert_eq!(jsonl.matches(&config).count(), 20, "every line carries its cell's config");
    let mut h = Fnv::new();
    h.bytes(jsonl.replace(&config, "").as_bytes());
    println!("golden_table2_cell: {} records, digest {:#018x}", records.len(), h.0);
    assert_eq!(records.len(), 20);
    assert_eq!(h.0, GOLDEN, "the Table 2 cell changed (see this file's header before re-minting)");
}
