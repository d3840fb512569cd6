//! The avoidance task (issue #32): the first vehicle of a world flies to its target through
//! the APF + DRL hierarchy, and the agent moves the point it flies to. With the action 0 the
//! point is the target itself, and the trajectory is `fieldpilot run`'s for the same world,
//! controller and seed, bit for bit; other actions push the point up to `aim_m` away (the
//! paper's own idea: the APF pushes the target the motion controllers see, Eq. 17–25).
//!
//! Observation (the controller's view: the estimate when one is set, the readings as it
//! sensed them): `[p − p_goal (3, m), v (3, m/s, world), roll, pitch, yaw (rad), ω (3, rad/s,
//! body)]` then, for the `k` nearest readings by horizontal distance, `[dx, dy, dz (m, world,
//! closest point − p), 1]` and `[0, 0, 0, 0]` for each missing one. Reward: the progress to
//! the goal on the truth, `|e_t| − |e_{t+1}|` (Eq. 16's form), −10 on a collision or
//! divergence, +10 on reaching (within the reach radius). Terminated at an outcome, truncated
//! at the trial's step limit (60 s).

use super::env::Step;
use crate::control::{ApfDrlController, AvoidParams, Avoider, Controller, DrlCascade, PositionTarget};
use crate::math::Vec3;
use crate::rng::ComponentRng;
use crate::sim::{Outcome, Trial, TrialSetup};
use crate::vehicle::{Quadrotor, RigidBodyState};
use crate::world::World;
use crate::world::families::Family;
use crate::world::scenario::{CrossingParams, crossing};
use rand_core::Rng;

/// Where an episode's world comes from.
#[derive(Debug, Clone)]
pub enum WorldSource {
    /// The same world every episode.
    Fixed(Box<World>),
    /// A new world of a real-world family every episode (`Family::world(seed)`).
    Family(Family),
    /// A new paper forest crossing every episode (`crossing(paper(d_min, n))`).
    Crossing {
        /// Smallest surface gap (m).
        d_min_m: f64,
        /// Cylinders.
        n: usize,
    },
}

impl WorldSource {
    /// The source called `name`: `crossing` (a paper forest: `d_min_m`, `n`; the densest is
    /// 0.7 m, 15), `wall` (one door), `wall2`, `pocket-u`, `pocket-l`, or one of the other
    /// families of [`Family::defaults`] by its name (`buildings`, `corridor`, `mixed`, `swarm`).
    pub fn named(name: &str, d_min_m: f64, n: usize) -> Result<Self, String> {
        use crate::world::families::PocketShape;
        let family = match name {
            "crossing" => return Ok(Self::Crossing { d_min_m, n }),
            "wall" => Some(Family::Wall { doors: 1 }),
            "wall2" => Some(Family::Wall { doors: 2 }),
            "pocket-u" => Some(Family::Pocket { shape: PocketShape::U }),
            "pocket-l" => Some(Family::Pocket { shape: PocketShape::L }),
            other => Family::defaults()
                .into_iter()
                .find(|f| f.name() == other && !matches!(f, Family::Wall { .. } | Family::Pocket { .. })),
        };
        family.map(Self::Family).ok_or_else(|| {
            format!("unknown world family {name:?} (crossing, wall, wall2, pocket-u, pocket-l, buildings, corridor, mixed, swarm)")
        })
    }

    fn world(&self, seed: u64) -> Result<World, String> {
        match self {
            Self::Fixed(w) => Ok((**w).clone()),
            Self::Family(f) => f.world(seed).map_err(|e| e.to_string()),
            Self::Crossing { d_min_m, n } => {
                crossing(&CrossingParams::paper(*d_min_m, *n), seed).map_err(|e| e.to_string())
            }
        }
    }
}

/// One avoidance environment.
#[derive(Debug, Clone)]
pub struct AvoidTask {
    source: WorldSource,
    model: Quadrotor,
    setup: TrialSetup,
    avoid: AvoidParams,
    k: usize,
    aim_m: f64,
    trial: Option<Trial>,
    controllers: Vec<ApfDrlController>,
    error: f64,
    /// The seed of this episode's world (generated sources) and its estimate noise and gusts.
    episode_seed: u64,
}

impl AvoidTask {
    /// Episodes of `source` flown by `model` as `setup` says (its realism seed is drawn per
    /// episode), every vehicle by the APF + DRL controller with `avoid` (fieldpilot's method
    /// by default: [`AvoidTask::default_avoid`]); `k` readings observed; actions push the aim
    /// up to `aim_m`.
    pub fn new(
        source: WorldSource,
        model: Quadrotor,
        setup: TrialSetup,
        avoid: AvoidParams,
        k: usize,
        aim_m: f64,
    ) -> Result<Self, String> {
        if !(aim_m.is_finite() && aim_m >= 0.0) {
            return Err(format!("aim_m must be a non-negative number of metres, got {aim_m}"));
        }
        ApfDrlController::try_new(DrlCascade::shipped(model.clone()), avoid).map_err(|e| e.to_string())?;
        let w = source.world(0)?;
        if w.vehicles.is_empty() {
            return Err("the world has no vehicles".into());
        }
        Ok(Self {
            source,
            model,
            setup,
            avoid,
            k,
            aim_m,
            trial: None,
            controllers: Vec::new(),
            error: 0.0,
            episode_seed: 0,
        })
    }

    /// fieldpilot's method with its defaults, as `--controller fieldpilot` flies it.
    pub fn default_avoid() -> AvoidParams {
        Avoider::Fieldpilot.params(&AvoidParams::default())
    }

    /// Length of an observation.
    pub fn obs_dim(&self) -> usize {
        12 + 4 * self.k
    }

    /// Steps per episode (the trial's limit).
    pub fn episode_steps(&self) -> usize {
        self.setup.limits.max_steps as usize
    }

    /// This episode's seed: of its world (generated sources), estimate noise and gusts —
    /// `fieldpilot run --world W --seed S` flies the same episode.
    pub fn episode_seed(&self) -> u64 {
        self.episode_seed
    }

    /// This episode's world.
    pub fn world(&self) -> Option<&World> {
        self.trial.as_ref().map(|t| t.sim().world())
    }

    /// Starts an episode: its seed from `rng`, its world, fresh controllers.
    ///
    /// # Panics
    /// If a generated world cannot be made for the drawn seed (the families' generators retry
    /// until they can).
    pub fn reset(&mut self, rng: &mut ComponentRng) -> Vec<f32> {
        self.episode_seed = rng.next_u64();
        let world = self.source.world(self.episode_seed).unwrap_or_else(|e| panic!("world generation: {e}"));
        let setup = TrialSetup { realism_seed: self.episode_seed, ..self.setup.clone() };
        self.controllers = (0..world.vehicles.len())
            .map(|_| {
                let mut c = ApfDrlController::try_new(DrlCascade::shipped(self.model.clone()), self.avoid)
                    .unwrap_or_else(|e| panic!("checked in new: {e}"));
                c.reset();
                c
            })
            .collect();
        let trial = Trial::new(&world, &self.model, &setup, true);
        self.error = (trial.sim().vehicles()[0].state().position_m - trial.target(0).position_m).norm();
        self.trial = Some(trial);
        self.observe()
    }

    /// One control step with `action` (3 entries in [−1, 1], clipped; a non-finite entry
    /// counts as 0): vehicle 0 flies to its target + `action · aim_m`.
    ///
    /// # Panics
    /// Before the first [`AvoidTask::reset`], or if `action` has fewer than 3 entries.
    pub fn step(&mut self, action: &[f32]) -> Step {
        let trial = self.trial.as_mut().unwrap_or_else(|| panic!("step before reset"));
        let a = |i: usize| if action[i].is_finite() { f64::from(action[i]).clamp(-1.0, 1.0) } else { 0.0 };
        let n = self.controllers.len();
        let mut aims: Vec<PositionTarget> = (0..n).map(|i| *trial.target(i)).collect();
        aims[0].position_m += Vec3::new(a(0), a(1), a(2)) * self.aim_m;
        let stepped = trial.step(&mut self.controllers, Some(&aims));
        let e0 = self.error;
        self.error = (trial.sim().vehicles()[0].state().position_m - trial.target(0).position_m).norm();
        let (bonus, terminated) = match trial.outcome(0) {
            Some(Outcome::Reached { .. }) => (10.0, true),
            Some(_) => (-10.0, true),
            None => (0.0, false),
        };
        let truncated = !terminated && (!stepped || trial.steps() >= self.setup.limits.max_steps);
        Step { state: self.observe(), reward: (e0 - self.error + bonus) as f32, terminated, truncated }
    }

    /// Vehicle 0's true state.
    ///
    /// # Panics
    /// Before the first [`AvoidTask::reset`].
    pub fn state(&self) -> &RigidBodyState {
        self.trial.as_ref().unwrap_or_else(|| panic!("state before reset")).sim().vehicles()[0].state()
    }

    fn observe(&self) -> Vec<f32> {
        let Some(t) = &self.trial else { return vec![0.0; self.obs_dim()] };
        let s = t.seen(0);
        let e = s.position_m - t.target(0).position_m;
        let (r, p, y) = s.attitude.euler_angles();
        let (v, w) = (s.velocity_mps, s.body_rate_radps);
        let mut o: Vec<f32> =
            [e.x, e.y, e.z, r, p, y, v.x, v.y, v.z, w.x, w.y, w.z].iter().map(|&x| x as f32).collect();
        let mut near: Vec<_> = t.readings(0).iter().collect();
        near.sort_by(|a, b| a.horizontal_distance_m.total_cmp(&b.horizontal_distance_m));
        for k in 0..self.k {
            match near.get(k) {
                Some(r) => {
                    let d = r.closest_point_m - s.position_m;
                    o.extend([d.x as f32, d.y as f32, d.z as f32, 1.0]);
                }
                None => o.extend([0.0; 4]),
            }
        }
        o
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::component_rng;
    use crate::sim::{SimConfig, TrialLimits, run_trial_with};
    use crate::vehicle::VehicleParams;

    fn task(source: WorldSource) -> AvoidTask {
        let setup = TrialSetup::new(SimConfig::default(), TrialLimits::default());
        let m = Quadrotor::new(VehicleParams::cf2x());
        AvoidTask::new(source, m, setup, AvoidTask::default_avoid(), 8, 2.0).unwrap()
    }

    #[test]
    fn action_zero_flies_the_trial_of_run_trial_with_bit_for_bit() {
        let mut t = task(WorldSource::Crossing { d_min_m: 0.7, n: 15 });
        t.reset(&mut component_rng(4, "t"));
        let world = t.world().unwrap().clone();
        let mut path = vec![t.state().position_m];
        loop {
            let s = t.step(&[0.0; 3]);
            path.push(t.state().position_m);
            if s.terminated || s.truncated {
                break;
            }
        }
        let m = Quadrotor::new(VehicleParams::cf2x());
        let mut cs: Vec<Box<dyn Controller>> = (0..world.vehicles.len())
            .map(|_| {
                Box::new(ApfDrlController::try_new(DrlCascade::shipped(m.clone()), AvoidTask::default_avoid()).unwrap())
                    as Box<dyn Controller>
            })
            .collect();
        let setup = TrialSetup {
            realism_seed: t.episode_seed(),
            ..TrialSetup::new(SimConfig::default(), TrialLimits::default())
        };
        let r = run_trial_with(&world, &m, &mut cs, &setup);
        assert!(r.vehicles[0].outcome.is_success(), "{:?}", r.vehicles[0].outcome);
        assert_eq!(&r.vehicles[0].path_m[..path.len()], &path[..], "the same path to the bit");
    }

    #[test]
    fn a_pocket_family_gives_new_worlds_readings_and_the_reward_of_progress() {
        let mut t = task(WorldSource::named("pocket-u", 0.7, 15).unwrap());
        let o1 = t.reset(&mut component_rng(1, "t"));
        let w1 = t.world().unwrap().clone();
        assert_eq!(o1.len(), 44);
        let mut total = 0.0;
        let mut seen_wall = false;
        for _ in 0..400 {
            let s = t.step(&[0.0; 3]);
            total += f64::from(s.reward);
            seen_wall |= s.state[15] == 1.0;
        }
        assert!(seen_wall, "the pocket's wall is among the readings");
        assert!(total > 1.0, "it flew towards the goal: {total}");
        t.reset(&mut component_rng(2, "t"));
        assert_ne!(t.world().unwrap(), &w1, "another episode, another world");
        assert!(WorldSource::named("nowhere", 0.7, 15).unwrap_err().contains("pocket-u"));
    }
}
