//! One trial: fly every vehicle of a world to its target with a controller each, and
//! score it as the paper does (§5.2): success = within 0.1 m of the target without a
//! collision within 3000 control steps of 0.02 s.

use super::{Sim, SimConfig, VehicleStatus};
use crate::control::{Controller, PositionTarget};
use crate::estimate::{Estimate, EstimateParams, Estimator};
use crate::math::{Vec3, surely_beyond};
use crate::rng::{ComponentRng, component_rng};
use crate::sensors::{ClusterParams, ScanConfig, ideal_proximity, scan, scan_obstacles};
use crate::sensors::{ProximityReading, seen_by_estimate};
use crate::sim::metrics::{SHARP_TURN_CURVATURE, curvatures, mean_abs, sharp_turns};
use crate::vehicle::{MotorCommand, Quadrotor, RigidBodyState};
use crate::wind::WindParams;
use crate::world::{Hit, World, horizontal_clearance, shape_clearance_below};

/// When a trial ends and what counts as reaching.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialLimits {
    /// Control steps before the trial is cut off (the paper: 3000).
    pub max_steps: u64,
    /// Distance to the target that counts as reached (m; the paper: 0.1).
    pub reach_radius_m: f64,
    /// Control steps to keep flying after every vehicle has an outcome (0 = stop at
    /// once, the paper's protocol); lets `final_error_m` show where the vehicles settle.
    pub settle_steps: u64,
}

impl Default for TrialLimits {
    fn default() -> Self {
        Self { max_steps: 3000, reach_radius_m: 0.1, settle_steps: 0 }
    }
}

/// What the sensing controllers are fed.
#[derive(Debug, Clone, PartialEq)]
pub enum Sensing {
    /// The paper's model: the exact closest point of every obstacle within range.
    Ideal,
    /// A 72-sector OBSTACLE_DISTANCE-shaped scan (cm truncation, optional noise and
    /// dropout) clustered into obstacles — what the bridge gets from a real sensor.
    Scan {
        /// The scanner (its `max_distance_m` should be the controller's sensing range).
        config: ScanConfig,
        /// Sector clustering.
        cluster: ClusterParams,
        /// Seed of the scanners' noise (vehicle i draws from `(seed, "scan/vehicle/i")`).
        seed: u64,
    },
}

/// What a trial adds to the paper's ideal world (issue #28): controllers that see an estimate
/// instead of the truth, and wind. [`Realism::OFF`] (the truth in still air) is the paper's,
/// bit for bit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Realism {
    /// The estimate the controllers see.
    pub estimate: EstimateParams,
    /// Wind, if any.
    pub wind: Option<WindParams>,
}

impl Realism {
    /// The truth in still air.
    pub const OFF: Self = Self { estimate: EstimateParams::TRUTH, wind: None };

    /// True when nothing is added.
    pub fn is_off(&self) -> bool {
        self.estimate.is_truth() && self.wind.is_none()
    }

    /// The conditions a world file asks for (its `[environment]`).
    ///
    /// # Errors
    /// [`crate::error::ConfigError`] naming a bad estimate spec or wind value.
    pub fn of_environment(e: &crate::world::Environment) -> Result<Self, crate::error::ConfigError> {
        let estimate = match &e.estimate {
            Some(spec) => EstimateParams::parse(spec)?,
            None => EstimateParams::TRUTH,
        };
        let wind = e
            .wind_mps
            .map(|v| WindParams { gust_mps: e.gusts_mps, ..WindParams::new(v, e.wind_from_deg.unwrap_or(0.0)) });
        if let Some(w) = &wind {
            w.validate()?;
        }
        Ok(Self { estimate, wind })
    }

    /// As a short text: `estimate px4-sih, wind 2 m/s from 90°, gusts σ 0.39 m/s`.
    pub fn describe(&self) -> String {
        let mut s = format!("estimate {}", self.estimate.spec());
        if let Some(w) = &self.wind {
            let ((_, _), (su, _)) = w.dryden();
            s.push_str(&format!(", wind {} m/s from {}°, gusts σ {su:.2} m/s", w.speed_mps, w.from_deg));
        }
        s
    }
}

/// Everything about a trial besides the world, the vehicle and the controllers.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialSetup {
    /// Control and physics rates.
    pub config: SimConfig,
    /// When it ends.
    pub limits: TrialLimits,
    /// What the sensing controllers are fed.
    pub sensing: Sensing,
    /// The estimate and the wind.
    pub realism: Realism,
    /// Seed of the estimate's noise and of the gusts: vehicle i draws from
    /// `(seed, "estimate/vehicle/i")` and `(seed, "wind/vehicle/i")`.
    pub realism_seed: u64,
}

impl TrialSetup {
    /// The paper's: ideal proximity, the truth, still air.
    pub fn new(config: SimConfig, limits: TrialLimits) -> Self {
        Self { config, limits, sensing: Sensing::Ideal, realism: Realism::OFF, realism_seed: 0 }
    }
}

/// How one vehicle's flight ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// Came within the reach radius of its target (3-D distance) without colliding.
    Reached {
        /// Time of the first control step within the radius (s).
        time_s: f64,
    },
    /// Collided before reaching.
    Collided {
        /// What it hit.
        hit: Hit,
        /// When (s).
        time_s: f64,
    },
    /// Neither reached nor collided within the step limit.
    TimedOut,
    /// Its state stopped being finite.
    Diverged {
        /// When (s).
        time_s: f64,
    },
}

impl Outcome {
    /// True for [`Outcome::Reached`].
    pub fn is_success(&self) -> bool {
        matches!(self, Self::Reached { .. })
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Reached { time_s } => write!(f, "reached at {time_s:.2} s"),
            Self::Collided { hit, time_s } => write!(f, "collided with {hit} at {time_s:.2} s"),
            Self::TimedOut => write!(f, "timed out"),
            Self::Diverged { time_s } => write!(f, "diverged at {time_s:.2} s"),
        }
    }
}

/// One vehicle's result.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleResult {
    /// Name from the world file.
    pub name: String,
    /// How it ended.
    pub outcome: Outcome,
    /// Distance to the target at the end of the trial (m).
    pub final_error_m: f64,
    /// Smallest gap between its collision sphere and any cylinder or other vehicle's
    /// sphere, sampled every control step (m; negative = overlap).
    pub min_clearance_m: f64,
    /// Sharp turns (|κ| > 1000, Eq. 26) from the start until it reached (or the end).
    pub sharp_turns: usize,
    /// Mean |κ| over the same stretch (1/m).
    pub mean_abs_curvature: f64,
    /// Positions at every control step, starting with the initial one (m).
    pub path_m: Vec<Vec3>,
}

/// All vehicles' results.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialResult {
    /// Per vehicle, in world order.
    pub vehicles: Vec<VehicleResult>,
    /// Control steps simulated.
    pub steps: u64,
}

impl TrialResult {
    /// True when every vehicle reached its target.
    pub fn all_reached(&self) -> bool {
        self.vehicles.iter().all(|v| v.outcome.is_success())
    }

    /// True when any vehicle collided.
    pub fn any_collision(&self) -> bool {
        self.vehicles.iter().any(|v| matches!(v.outcome, Outcome::Collided { .. }))
    }
}

fn clearance(sim: &Sim, i: usize) -> f64 {
    clearance_below(sim, i, f64::INFINITY)
}

/// `bound.min(clearance(sim, i))`, skipping the square root of every cylinder that is
/// surely farther than `bound` (issue #16: the trial's running minimum; the same value,
/// as a minimum does not depend on the order it is taken in). Boxes and prisms count by
/// their exact clearance ([`shape_clearance_below`]).
fn clearance_below(sim: &Sim, i: usize, bound: f64) -> f64 {
    let v = &sim.vehicles()[i];
    let p = v.state().position_m;
    let r = v.model().params().body.collision_radius_m;
    let mut m = bound;
    for c in &sim.world().cylinders {
        if !surely_beyond(p.x - c.x_m, p.y - c.y_m, m + c.radius_m + r) {
            m = m.min(horizontal_clearance(&p, c) - r);
        }
    }
    if sim.world().has_shapes() {
        m = shape_clearance_below(sim.world(), &p, r, m);
    }
    for (j, o) in sim.vehicles().iter().enumerate() {
        if j != i {
            m = m.min((o.state().position_m - p).norm() - r - o.model().params().body.collision_radius_m);
        }
    }
    m
}

/// Flies `world` with `controllers[i]` steering vehicle i to its target until every
/// vehicle has reached or failed, or `limits.max_steps` control steps have passed, then
/// `limits.settle_steps` more.
/// Vehicles that reached keep holding their target (and stay obstacles for the others).
/// Controllers that ask for obstacles ([`Controller::sensing_range_m`]) get the ideal
/// proximity readings (cylinders and the other vehicles) before every update.
///
/// # Panics
/// If there is not one controller per vehicle.
pub fn run_trial(
    world: &World,
    model: &Quadrotor,
    controllers: &mut [Box<dyn Controller>],
    config: SimConfig,
    limits: TrialLimits,
) -> TrialResult {
    run_trial_sensed(world, model, controllers, config, limits, &Sensing::Ideal)
}

/// [`run_trial`] with a choice of what the sensing controllers are fed.
///
/// # Panics
/// If there is not one controller per vehicle, or the scan configuration is invalid.
pub fn run_trial_sensed(
    world: &World,
    model: &Quadrotor,
    controllers: &mut [Box<dyn Controller>],
    config: SimConfig,
    limits: TrialLimits,
    sensing: &Sensing,
) -> TrialResult {
    let setup = TrialSetup { sensing: sensing.clone(), ..TrialSetup::new(config, limits) };
    run_trial_with(world, model, controllers, &setup)
}

/// [`run_trial`] with everything of [`TrialSetup`]: what the controllers sense, the estimate they
/// see and the wind. With an estimate, every controller gets its vehicle's estimated state,
/// and the obstacles it senses are measured from the true pose and placed in the world by the
/// estimated one ([`seen_by_estimate`]; the scan's clusters from the estimated position and
/// heading); collisions, reaching and every record are judged on the truth.
///
/// # Panics
/// If there is not one controller per vehicle, or the scan configuration is invalid.
pub fn run_trial_with(
    world: &World,
    model: &Quadrotor,
    controllers: &mut [Box<dyn Controller>],
    setup: &TrialSetup,
) -> TrialResult {
    assert_eq!(controllers.len(), world.vehicles.len(), "one controller per vehicle");
    for c in controllers.iter_mut() {
        c.reset();
    }
    let mut t = Trial::new(world, model, setup, false);
    while t.step(controllers, None) {}
    t.finish()
}

/// One vehicle's record through a trial.
#[derive(Debug, Clone)]
struct Track {
    outcome: Option<Outcome>,
    path: Vec<Vec3>,
    reach_step: Option<usize>,
    min_clear: f64,
}

/// A trial one control step at a time: [`run_trial_with`] is [`Trial::new`], [`Trial::step`]
/// until it says the trial is over, [`Trial::finish`]. A caller may give a vehicle another
/// point to fly to than its target at every step (the Python package's avoidance task, issue
/// #32); reaching is always judged on the world's target.
#[derive(Debug, Clone)]
pub struct Trial {
    sim: Sim,
    names: Vec<String>,
    targets: Vec<PositionTarget>,
    tracks: Vec<Track>,
    commands: Vec<MotorCommand>,
    scratch: Scratch,
    scan_rngs: Vec<ComponentRng>,
    estimators: Vec<Estimator>,
    estimates: Vec<Estimate>,
    steps: u64,
    settle_left: u64,
    limits: TrialLimits,
    sensing: Sensing,
    /// What each vehicle sensed at its last update, when asked to keep it.
    kept: Option<Vec<Vec<ProximityReading>>>,
}

impl Trial {
    /// `world` flown by `model`s as `setup` says; `keep_readings` keeps what each vehicle
    /// senses for [`Trial::readings`]. The controllers are the caller's (reset them first).
    ///
    /// # Panics
    /// If the scan configuration is invalid.
    pub fn new(world: &World, model: &Quadrotor, setup: &TrialSetup, keep_readings: bool) -> Self {
        let (config, limits, sensing) = (setup.config, setup.limits, &setup.sensing);
        let mut sim = Sim::new(world.clone(), model, config);
        sim.set_wind(setup.realism.wind.as_ref(), setup.realism_seed);
        let n = world.vehicles.len();
        let targets: Vec<PositionTarget> =
            world.vehicles.iter().map(|v| PositionTarget::hold(Vec3::from(v.target_m), v.target_yaw_rad)).collect();
        let tracks = (0..n)
            .map(|i| Track {
                outcome: None,
                path: vec![sim.vehicles()[i].state().position_m],
                reach_step: None,
                min_clear: clearance(&sim, i),
            })
            .collect();
        let scan_rngs: Vec<ComponentRng> = match sensing {
            Sensing::Ideal => Vec::new(),
            Sensing::Scan { seed, .. } => (0..n).map(|i| component_rng(*seed, &format!("scan/vehicle/{i}"))).collect(),
        };
        let est_params = setup.realism.estimate;
        let estimators: Vec<Estimator> = if est_params.is_truth() {
            Vec::new()
        } else {
            (0..n)
                .map(|i| {
                    Estimator::new(est_params, component_rng(setup.realism_seed, &format!("estimate/vehicle/{i}")))
                })
                .collect()
        };
        let estimates = sim.vehicles().iter().map(|v| Estimate::truth(v.state())).collect();
        Self {
            names: world.vehicles.iter().map(|v| v.name.clone()).collect(),
            commands: vec![MotorCommand::uniform_rpm(model.params().hover_rpm()); n],
            sim,
            targets,
            tracks,
            scratch: Scratch::default(),
            scan_rngs,
            estimators,
            estimates,
            steps: 0,
            settle_left: limits.settle_steps,
            limits,
            sensing: sensing.clone(),
            kept: keep_readings.then(|| vec![Vec::new(); n]),
        }
    }

    /// One control step: every flying vehicle senses, its controller flies it towards
    /// `aims[i]` (its target without `aims`), the physics steps, outcomes are judged. Returns
    /// false, stepping nothing, once the trial is over (every vehicle has an outcome and the
    /// settling time has passed, or the step limit and the settling time have).
    ///
    /// # Panics
    /// If `controllers` or `aims` do not have one entry per vehicle.
    pub fn step<C: Controller>(&mut self, controllers: &mut [C], aims: Option<&[PositionTarget]>) -> bool {
        let limits = self.limits;
        if self.steps >= limits.max_steps.saturating_add(limits.settle_steps) {
            return false;
        }
        if self.steps >= limits.max_steps || self.tracks.iter().all(|t| t.outcome.is_some()) {
            if self.settle_left == 0 {
                return false;
            }
            self.settle_left -= 1;
        }
        let n = self.tracks.len();
        assert_eq!(controllers.len(), n, "one controller per vehicle");
        let dt = self.sim.config().control_dt();
        for i in 0..n {
            if self.sim.vehicles()[i].status() == VehicleStatus::Flying {
                let truth = self.sim.vehicles()[i].state();
                let seen = if self.estimators.is_empty() { truth } else { &self.estimates[i].state };
                if let Some(range) = controllers[i].sensing_range_m() {
                    let estimated = (!self.estimators.is_empty()).then_some(seen);
                    sense(&self.sim, i, estimated, range, &self.sensing, self.scan_rngs.get_mut(i), &mut self.scratch);
                    controllers[i].sense(&self.scratch.sensed);
                    if let Some(k) = &mut self.kept {
                        k[i].clone_from(&self.scratch.sensed);
                    }
                }
                if let Some(e) = self.estimators.get(i).map(|_| &self.estimates[i]) {
                    // The estimate's horizontal σ, as the bridge reads it from ODOMETRY.
                    let var = e.position_var_m2;
                    controllers[i].set_position_std(var.x.max(var.y).sqrt());
                    controllers[i].set_estimate_delay(self.estimators[i].params().delay_s, dt);
                }
                let aim = aims.map_or(&self.targets[i], |a| &a[i]);
                self.commands[i] = controllers[i].update(seen, aim, dt);
            }
        }
        self.sim.step(&self.commands);
        for (i, e) in self.estimators.iter_mut().enumerate() {
            self.estimates[i] = e.step(self.sim.vehicles()[i].state(), dt);
        }
        self.steps += 1;
        for i in 0..n {
            let v = &self.sim.vehicles()[i];
            let t = &mut self.tracks[i];
            t.path.push(v.state().position_m);
            t.min_clear = clearance_below(&self.sim, i, t.min_clear);
            if t.outcome.is_some() || self.steps > limits.max_steps {
                continue;
            }
            t.outcome = judge(v, &self.targets[i], limits.reach_radius_m, self.steps as f64 * dt);
            if t.outcome.is_some_and(|o| matches!(o, Outcome::Reached { .. })) {
                t.reach_step = Some(t.path.len());
            }
        }
        true
    }

    /// The simulation (the vehicles' true states, the world).
    pub fn sim(&self) -> &Sim {
        &self.sim
    }

    /// Vehicle `i`'s target in the world.
    pub fn target(&self, i: usize) -> &PositionTarget {
        &self.targets[i]
    }

    /// Vehicle `i`'s outcome so far.
    pub fn outcome(&self, i: usize) -> Option<Outcome> {
        self.tracks[i].outcome
    }

    /// The state vehicle `i`'s controller sees (its estimate, or the truth).
    pub fn seen(&self, i: usize) -> &RigidBodyState {
        if self.estimators.is_empty() { self.sim.vehicles()[i].state() } else { &self.estimates[i].state }
    }

    /// What vehicle `i` sensed at its last update (empty unless the trial keeps readings).
    pub fn readings(&self, i: usize) -> &[ProximityReading] {
        self.kept.as_ref().map_or(&[], |k| &k[i])
    }

    /// Control steps flown.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The trial's result.
    pub fn finish(self) -> TrialResult {
        let dt = self.sim.config().control_dt();
        let vehicles = self
            .tracks
            .into_iter()
            .enumerate()
            .map(|(i, t)| {
                let error = (self.sim.vehicles()[i].state().position_m - self.targets[i].position_m).norm();
                let upto = t.reach_step.unwrap_or(t.path.len());
                vehicle_result(&self.names[i], t.outcome, error, t.min_clear, t.path, upto, dt)
            })
            .collect();
        TrialResult { vehicles, steps: self.steps }
    }
}

/// Buffers reused from step to step.
#[derive(Debug, Clone, Default)]
struct Scratch {
    others: Vec<crate::sensors::Vehicle2d>,
    sensed: Vec<ProximityReading>,
}

/// What vehicle `i` senses this step, into `scratch.sensed`: the ideal closest points (seen
/// from where its estimate puts it, when it flies on one) or the 72-sector scan clustered
/// about its estimate.
fn sense(
    sim: &Sim,
    i: usize,
    estimate: Option<&RigidBodyState>,
    range: f64,
    sensing: &Sensing,
    scan_rng: Option<&mut ComponentRng>,
    scratch: &mut Scratch,
) {
    let truth = sim.vehicles()[i].state();
    let seen = estimate.unwrap_or(truth);
    sim.others_2d(i, &mut scratch.others);
    let (others, sensed) = (&scratch.others, &mut scratch.sensed);
    match (sensing, scan_rng) {
        (Sensing::Scan { config, cluster, .. }, Some(rng)) => {
            let yaw = truth.attitude.euler_angles().2;
            let s = scan(sim.world(), &truth.position_m, yaw, others, config, rng);
            scan_obstacles(&s, &seen.position_m, seen.attitude.euler_angles().2, cluster, range, sensed);
        }
        _ => {
            ideal_proximity(sim.world(), &truth.position_m, others, range, sensed);
            if estimate.is_some() {
                for r in sensed.iter_mut() {
                    *r = seen_by_estimate(r, truth, seen);
                }
            }
        }
    }
}

/// A vehicle's outcome after a step at `time_s`, if it has one: collided, diverged, or within
/// the reach radius of its target.
fn judge(v: &crate::sim::SimVehicle, target: &PositionTarget, reach_radius_m: f64, time_s: f64) -> Option<Outcome> {
    match v.status() {
        VehicleStatus::Crashed { hit, time_s } => Some(Outcome::Collided { hit, time_s }),
        VehicleStatus::Diverged { time_s } => Some(Outcome::Diverged { time_s }),
        VehicleStatus::Flying | VehicleStatus::Landed => {
            let d = (v.state().position_m - target.position_m).norm();
            (d <= reach_radius_m).then_some(Outcome::Reached { time_s })
        }
    }
}

/// One vehicle's result: its outcome (timed out if none), final error, clearance, and the
/// path's curvature up to `upto` (the step it reached its target).
fn vehicle_result(
    name: &str,
    outcome: Option<Outcome>,
    final_error_m: f64,
    min_clearance_m: f64,
    path: Vec<Vec3>,
    upto: usize,
    dt: f64,
) -> VehicleResult {
    let kappa = curvatures(&path[..upto], dt);
    VehicleResult {
        name: name.to_string(),
        outcome: outcome.unwrap_or(Outcome::TimedOut),
        final_error_m,
        min_clearance_m,
        sharp_turns: sharp_turns(&kappa, SHARP_TURN_CURVATURE),
        mean_abs_curvature: mean_abs(&kappa),
        path_m: path,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{ApfDrlController, DrlCascade};
    use crate::estimate::EstimatePreset;
    use crate::vehicle::VehicleParams;
    use crate::world::scenario::{CrossingParams, crossing};

    fn fly(realism: Realism, seed: u64) -> TrialResult {
        let model = Quadrotor::new(VehicleParams::cf2x());
        let w = crossing(&CrossingParams::paper(0.9, 9), 3).unwrap().only_vehicle(0);
        let mut c: Vec<Box<dyn Controller>> = vec![Box::new(
            ApfDrlController::try_new(DrlCascade::shipped(model.clone()), crate::control::AvoidParams::fieldpilot())
                .unwrap(),
        )];
        let limits = TrialLimits { max_steps: 600, ..TrialLimits::default() };
        let setup = TrialSetup { realism, realism_seed: seed, ..TrialSetup::new(SimConfig::default(), limits) };
        run_trial_with(&w, &model, &mut c, &setup)
    }

    #[test]
    fn realism_off_is_the_papers_trial_and_an_estimate_is_seeded() {
        // The truth in still air: the same trial as the plain runner, bit for bit.
        let model = Quadrotor::new(VehicleParams::cf2x());
        let w = crossing(&CrossingParams::paper(0.9, 9), 3).unwrap().only_vehicle(0);
        let mut c: Vec<Box<dyn Controller>> = vec![Box::new(
            ApfDrlController::try_new(DrlCascade::shipped(model.clone()), crate::control::AvoidParams::fieldpilot())
                .unwrap(),
        )];
        let plain = run_trial(
            &w,
            &model,
            &mut c,
            SimConfig::default(),
            TrialLimits { max_steps: 600, ..TrialLimits::default() },
        );
        assert_eq!(fly(Realism::OFF, 9), plain);
        // An estimate: the same seed gives the same flight, another seed another, and the
        // flight is judged on the truth (its path is the true one, not the estimate's).
        let uwb = Realism { estimate: EstimateParams::preset(EstimatePreset::Uwb), wind: None };
        let (a, b, c) = (fly(uwb, 1), fly(uwb, 1), fly(uwb, 2));
        assert_eq!(a, b);
        assert_ne!(a.vehicles[0].path_m, c.vehicles[0].path_m);
        assert_ne!(a.vehicles[0].path_m, plain.vehicles[0].path_m);
        assert!(Realism::OFF.is_off() && !uwb.is_off());
        assert!(uwb.describe().contains("uwb"));
    }
}
