//! Training the paper's three motion controllers with TD3 (§4.1, §5.1).
//!
//! Order as in the paper: the angular and vertical networks are independent (fieldpilot
//! trains them on two threads at once, each with its own seeded streams, so the result is
//! the same as one after the other); the horizontal network is trained afterwards, flying
//! through the trained angular and vertical ones. A core that no training occupies (after
//! the short angular run, and during the horizontal one) runs part of each TD3 update of
//! the training still running ([`td3::Td3Helper`]); the policy files are the same to the
//! bit with any number of threads.

pub mod avoid;
pub mod batch;
pub mod env;
pub mod helper;
pub mod hover;
pub mod report;
pub mod tasks;
pub mod td3;

use crate::control::drl::{DrlPolicies, input_names};
use crate::nn::{Policy, PolicyFile, TrainingRecord};
use crate::rng::{component_rng, standard_normal, uniform};
use crate::vehicle::Quadrotor;
use env::{AngularEnv, Env, HorizontalEnv, VerticalEnv};
use std::sync::{Mutex, PoisonError};
use td3::{ReplayBuffer, Td3, Td3Config, Td3Helper};

/// The three controllers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControllerKind {
    /// α_a (pitch prototype).
    Angular,
    /// α_v.
    Vertical,
    /// α_h (x prototype).
    Horizontal,
}

impl ControllerKind {
    /// File stem and display name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Angular => "angular",
            Self::Vertical => "vertical",
            Self::Horizontal => "horizontal",
        }
    }
}

/// One episode's statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeLog {
    /// Which controller.
    pub controller: ControllerKind,
    /// 1-based episode number.
    pub episode: usize,
    /// Undiscounted return (sum of Eq. 16 rewards = |e_0| − |e_T|).
    pub episode_return: f64,
    /// |e| at the end of the episode.
    pub final_abs_error: f64,
    /// Mean critic loss over the episode's updates (NaN before the first update).
    pub critic_loss: f64,
    /// Environment steps so far.
    pub total_steps: usize,
}

/// Settings of one training run.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainConfig {
    /// TD3 hyperparameters.
    pub td3: Td3Config,
    /// Episodes per controller (the paper: 200).
    pub episodes: usize,
    /// Master seed.
    pub seed: u64,
    /// Control step (s; the paper: 0.02).
    pub control_dt: f64,
    /// Physics steps per control step.
    pub substeps: u32,
    /// Exploration noise σ of the horizontal network (the others use `td3.exploration_noise`).
    /// fieldpilot's choice, 0.2: with 0.1 the horizontal network learned a near bang-bang law
    /// that limit-cycled ±0.15 m around its target (0 of 100 point-to-point flights settled
    /// in 10 s); with 0.2, on the same angular and vertical networks, all 100 settled.
    pub horizontal_exploration_noise: f32,
    /// Train the angular and horizontal actors odd-symmetric ([`crate::nn::Policy`]).
    pub symmetric_actors: bool,
    /// Per-controller seeds [angular, vertical, horizontal] replacing `seed` where set.
    pub seed_overrides: [Option<u64>; 3],
    /// Cores [`train_selected`] may keep busy (1: one network after the other, no helper
    /// thread). Changes how long training takes, never what it computes.
    pub threads: usize,
    /// Domain randomisation of every episode (issue #28; `None`, the default, is the paper's
    /// training in still air on the exact model and state).
    pub randomize: Option<env::Randomize>,
}

impl TrainConfig {
    /// The seed that controller `kind` trains with.
    pub fn seed_of(&self, kind: ControllerKind) -> u64 {
        let k = match kind {
            ControllerKind::Angular => 0,
            ControllerKind::Vertical => 1,
            ControllerKind::Horizontal => 2,
        };
        self.seed_overrides[k].unwrap_or(self.seed)
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            td3: Td3Config::default(),
            episodes: 200,
            seed: 1,
            control_dt: 0.02,
            substeps: 10,
            horizontal_exploration_noise: 0.2,
            symmetric_actors: true,
            seed_overrides: [None; 3],
            threads: 1,
            randomize: None,
        }
    }
}

/// A trained controller and how it got there.
#[derive(Debug, Clone)]
pub struct Trained {
    /// Which one.
    pub kind: ControllerKind,
    /// The actor.
    pub actor: Policy,
    /// Learning curve.
    pub log: Vec<EpisodeLog>,
    /// Gradient updates performed.
    pub updates: u64,
    /// Environment steps taken.
    pub env_steps: usize,
}

impl Trained {
    /// The policy file for this network.
    pub fn policy_file(&self, cfg: &TrainConfig, vehicle: &str, steps: usize, command: &str) -> PolicyFile {
        let mut cfg = cfg.clone();
        if self.kind == ControllerKind::Horizontal {
            cfg.td3.exploration_noise = cfg.horizontal_exploration_noise;
        }
        cfg.td3.odd_actor = self.actor.odd;
        let cfg = &cfg;
        // f32 hyperparameters are written as the decimal they were given in (0.99, not 0.9900000095).
        let dec = |v: f32| v.to_string().parse::<f64>().unwrap_or(f64::from(v));
        let tail = &self.log[self.log.len().saturating_sub(10)..];
        let final_return = tail.iter().map(|l| l.episode_return).sum::<f64>() / tail.len().max(1) as f64;
        let t = &cfg.td3;
        let rec = TrainingRecord {
            command: command.into(),
            seed: cfg.seed_of(self.kind),
            episodes: cfg.episodes,
            episode_steps: steps,
            vehicle: vehicle.into(),
            control_dt_s: cfg.control_dt,
            physics_substeps: cfg.substeps,
            replay_size: t.replay_size,
            batch_size: t.batch_size,
            gamma: dec(t.gamma),
            tau: dec(t.tau),
            learning_rate: dec(t.learning_rate),
            policy_noise: dec(t.policy_noise),
            noise_clip: dec(t.noise_clip),
            policy_delay: t.policy_delay,
            exploration_noise: dec(t.exploration_noise),
            random_steps: t.random_steps,
            final_return,
            fieldpilot_version: env!("CARGO_PKG_VERSION").into(),
            kernel: t.kernel.name().into(),
        };
        PolicyFile::new(self.kind.name(), input_names(self.kind.name()), &self.actor, rec)
    }
}

/// A free core for whichever training can use it: a [`Td3Helper`] left here by the code
/// that knows a core has become free, claimed by a training at its next episode and left
/// here again when it ends.
#[derive(Debug)]
pub struct SpareCore {
    enabled: bool,
    helper: Mutex<Option<Td3Helper>>,
}

impl SpareCore {
    /// A place for a helper when `enabled`; otherwise [`SpareCore::free_one`] does nothing.
    pub fn new(enabled: bool) -> Self {
        Self { enabled, helper: Mutex::new(None) }
    }

    /// Never a helper.
    pub fn none() -> Self {
        Self::new(false)
    }

    /// Says a core is free: starts a helper unless one is already waiting (or none may be).
    /// A refused thread only means no help.
    pub fn free_one(&self) {
        if !self.enabled {
            return;
        }
        let mut h = self.helper.lock().unwrap_or_else(PoisonError::into_inner);
        if h.is_none() {
            match Td3Helper::start() {
                Ok(new) => *h = Some(new),
                Err(e) => tracing::warn!("training continues on one core: no helper thread ({e})"),
            }
        }
    }

    fn claim(&self) -> Option<Td3Helper> {
        self.helper.lock().unwrap_or_else(PoisonError::into_inner).take()
    }

    fn give_back(&self, helper: Td3Helper) {
        let mut h = self.helper.lock().unwrap_or_else(PoisonError::into_inner);
        if h.is_none() {
            *h = Some(helper);
        }
    }
}

/// Trains one actor on `env` with TD3: uniformly random actions for the first
/// `random_steps` steps, then the actor plus clipped Gaussian exploration noise; one
/// gradient update per environment step once a batch is available. `progress` sees
/// every finished episode.
pub fn train_env(
    kind: ControllerKind,
    env: &mut dyn Env,
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(&EpisodeLog),
) -> Trained {
    train_env_on(kind, env, cfg, &SpareCore::none(), progress)
}

/// [`train_env`], taking a helper from `spare` when one is there at an episode's start
/// (the same result either way, only sooner).
pub fn train_env_on(
    kind: ControllerKind,
    env: &mut dyn Env,
    cfg: &TrainConfig,
    spare: &SpareCore,
    progress: &mut dyn FnMut(&EpisodeLog),
) -> Trained {
    let mut helper = None;
    let tag = format!("train/{}", kind.name());
    let seed = cfg.seed_of(kind);
    let mut agent = Td3::new(env.state_dim(), 1, cfg.td3.clone(), seed, &tag);
    let mut buf = ReplayBuffer::new(env.state_dim(), 1, cfg.td3.replay_size);
    let mut env_rng = component_rng(seed, &format!("{tag}/env"));
    let mut act_rng = component_rng(seed, &format!("{tag}/explore"));
    let mut log = Vec::with_capacity(cfg.episodes);
    let mut total = 0usize;
    for episode in 1..=cfg.episodes {
        if helper.is_none() {
            helper = spare.claim();
        }
        let mut s = env.reset(&mut env_rng);
        let (mut ret, mut loss_sum, mut loss_n) = (0.0, 0.0, 0usize);
        let mut last_err;
        loop {
            let a = if total < cfg.td3.random_steps {
                uniform(&mut act_rng, -1.0, 1.0) as f32
            } else {
                (agent.act(&s) + cfg.td3.exploration_noise * standard_normal(&mut act_rng) as f32).clamp(-1.0, 1.0)
            };
            let st = env.step(a);
            buf.push(&s, &[a], st.reward, &st.state, st.terminated);
            ret += f64::from(st.reward);
            last_err = f64::from(st.state[0]).abs();
            total += 1;
            if buf.len() >= cfg.td3.batch_size {
                loss_sum += f64::from(agent.update_with(&buf, helper.as_ref()));
                loss_n += 1;
            }
            s = st.state;
            if st.terminated || st.truncated {
                break;
            }
        }
        let l = EpisodeLog {
            controller: kind,
            episode,
            episode_return: ret,
            final_abs_error: last_err,
            critic_loss: if loss_n > 0 { loss_sum / loss_n as f64 } else { f64::NAN },
            total_steps: total,
        };
        progress(&l);
        log.push(l);
    }
    if let Some(h) = helper {
        spare.give_back(h);
    }
    Trained { kind, actor: agent.policy(), log, updates: agent.updates(), env_steps: total }
}

/// Trains the angular controller.
pub fn train_angular(model: &Quadrotor, cfg: &TrainConfig, progress: &mut dyn FnMut(&EpisodeLog)) -> Trained {
    train_kind(ControllerKind::Angular, model, None, cfg, &SpareCore::none(), progress)
}

/// Trains the vertical controller.
pub fn train_vertical(model: &Quadrotor, cfg: &TrainConfig, progress: &mut dyn FnMut(&EpisodeLog)) -> Trained {
    train_kind(ControllerKind::Vertical, model, None, cfg, &SpareCore::none(), progress)
}

/// Trains the horizontal controller through trained angular and vertical networks.
pub fn train_horizontal(
    model: &Quadrotor,
    angular: &Policy,
    vertical: &Policy,
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(&EpisodeLog),
) -> Trained {
    train_kind(ControllerKind::Horizontal, model, Some((angular, vertical)), cfg, &SpareCore::none(), progress)
}

/// One controller's environment and settings: the angular and horizontal actors odd when
/// `cfg.symmetric_actors`, the horizontal network with its own exploration noise, flying
/// through `through` = (angular, vertical).
fn train_kind(
    kind: ControllerKind,
    model: &Quadrotor,
    through: Option<(&Policy, &Policy)>,
    cfg: &TrainConfig,
    spare: &SpareCore,
    progress: &mut dyn FnMut(&EpisodeLog),
) -> Trained {
    let (m, dt, sub) = (model.clone(), cfg.control_dt, cfg.substeps);
    let mut cfg = cfg.clone();
    let mut env: Box<dyn Env> = match kind {
        ControllerKind::Angular => {
            cfg.td3.odd_actor = cfg.symmetric_actors;
            Box::new(AngularEnv::new(m, dt, sub).randomized(cfg.randomize))
        }
        ControllerKind::Vertical => Box::new(VerticalEnv::new(m, dt, sub).randomized(cfg.randomize)),
        ControllerKind::Horizontal => {
            cfg.td3.exploration_noise = cfg.horizontal_exploration_noise;
            cfg.td3.odd_actor = cfg.symmetric_actors;
            let (a, v) = through.expect("the horizontal network is trained through two others");
            Box::new(HorizontalEnv::new(m, dt, sub, a.clone(), v.clone()).randomized(cfg.randomize))
        }
    };
    train_env_on(kind, env.as_mut(), &cfg, spare, progress)
}

/// Trains the networks `only` names (all three when `None`) in the paper's order: angular
/// and vertical in parallel (with `cfg.threads` ≥ 2), then horizontal, which flies through
/// the angular and vertical networks just trained or, when those were not trained here,
/// through `given` (e.g. the shipped ones). Each [`Trained`] comes back in that order.
/// With two or more threads, a core left free by a finished or absent network helps the
/// training that is still running ([`SpareCore`]).
pub fn train_selected(
    model: &Quadrotor,
    cfg: &TrainConfig,
    only: Option<ControllerKind>,
    given: &DrlPolicies,
    progress: &(dyn Fn(&EpisodeLog) + Sync),
) -> Vec<Trained> {
    let wants = |k: ControllerKind| only.is_none_or(|o| o == k);
    let parallel = cfg.threads >= 2;
    let spare = SpareCore::new(parallel);
    let spare = &spare;
    let both = wants(ControllerKind::Angular) && wants(ControllerKind::Vertical);
    if !both {
        // One network at a time from the start: the second core helps it.
        spare.free_one();
    }
    let (ang, ver) = std::thread::scope(|sc| {
        let run_a = move || {
            let t = train_kind(ControllerKind::Angular, model, None, cfg, spare, &mut |l| progress(l));
            spare.free_one();
            t
        };
        let on_its_own = (wants(ControllerKind::Angular) && parallel).then(|| sc.spawn(run_a));
        let first = (wants(ControllerKind::Angular) && !parallel).then(run_a);
        let v = wants(ControllerKind::Vertical).then(|| {
            let t = train_kind(ControllerKind::Vertical, model, None, cfg, spare, &mut |l| progress(l));
            spare.free_one();
            t
        });
        let a = first.or_else(|| on_its_own.map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))));
        (a, v)
    });
    let mut out: Vec<Trained> = ang.into_iter().chain(ver).collect();
    if wants(ControllerKind::Horizontal) {
        let pick = |k: ControllerKind, fallback: &Policy| {
            out.iter().find(|t| t.kind == k).map_or_else(|| fallback.clone(), |t| t.actor.clone())
        };
        let (a, v) = (pick(ControllerKind::Angular, &given.angular), pick(ControllerKind::Vertical, &given.vertical));
        out.push(train_kind(ControllerKind::Horizontal, model, Some((&a, &v)), cfg, spare, &mut |l| progress(l)));
    }
    out
}

/// Trains all three in the paper's order (angular and vertical in parallel, then
/// horizontal) and returns them with the assembled policies.
pub fn train_all(
    model: &Quadrotor,
    cfg: &TrainConfig,
    progress: &(dyn Fn(&EpisodeLog) + Sync),
) -> ([Trained; 3], DrlPolicies) {
    let mut t = train_selected(model, cfg, None, &DrlPolicies::shipped(), progress).into_iter();
    let (Some(ang), Some(ver), Some(hor)) = (t.next(), t.next(), t.next()) else {
        unreachable!("train_selected(None) trains all three")
    };
    let policies =
        DrlPolicies { angular: ang.actor.clone(), vertical: ver.actor.clone(), horizontal: hor.actor.clone() };
    ([ang, ver, hor], policies)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::ComponentRng;
    use env::{Env, Step, reward};

    /// x' = x + 0.1 a on x ∈ [−1, 1], reward Eq. (16); the optimum is a = −sign(x)
    /// until the target is reached.
    struct Line {
        x: f64,
        steps: usize,
    }

    impl Env for Line {
        fn state_dim(&self) -> usize {
            1
        }
        fn episode_steps(&self) -> usize {
            30
        }
        fn reset(&mut self, rng: &mut ComponentRng) -> Vec<f32> {
            self.x = uniform(rng, -1.0, 1.0);
            self.steps = 0;
            vec![self.x as f32]
        }
        fn step(&mut self, a: f32) -> Step {
            let x0 = self.x;
            self.x += 0.1 * f64::from(a);
            self.steps += 1;
            Step {
                state: vec![self.x as f32],
                reward: reward(x0, self.x),
                terminated: false,
                truncated: self.steps >= 30,
            }
        }
    }

    #[test]
    fn td3_learns_the_known_optimum_of_a_one_dimensional_task() {
        let cfg = TrainConfig {
            episodes: 60,
            td3: Td3Config { batch_size: 128, random_steps: 300, ..Td3Config::default() },
            ..TrainConfig::default()
        };
        let t = train_env(ControllerKind::Angular, &mut Line { x: 0.0, steps: 0 }, &cfg, &mut |_| {});
        let act = |x: f32| t.actor.eval1(&[x]);
        for (x, bound) in [(0.3f32, 0.5), (0.6, 0.8), (0.9, 0.8)] {
            assert!(act(x) < -bound, "mu({x}) = {}", act(x));
            assert!(act(-x) > bound, "mu({}) = {}", -x, act(-x));
        }
    }

    #[test]
    fn the_thread_count_changes_nothing_in_what_is_trained() {
        // All three networks, short: with two threads angular and vertical run at once and
        // a helper joins whichever training runs alone (vertical after angular, horizontal).
        let model = Quadrotor::new(crate::vehicle::VehicleParams::cf2x());
        let base = TrainConfig {
            episodes: 3,
            td3: Td3Config { batch_size: 128, ..Td3Config::default() },
            ..TrainConfig::default()
        };
        let run = |threads: usize| {
            let cfg = TrainConfig { threads, ..base.clone() };
            let t = train_selected(&model, &cfg, None, &DrlPolicies::shipped(), &|_| {});
            // Debug prints every f32 and f64 exactly (and NaN as NaN, unlike ==).
            t.iter().map(|t| format!("{:?} {:?} {:?} {}", t.kind, t.actor, t.log, t.updates)).collect::<Vec<_>>()
        };
        let one = run(1);
        assert_eq!(one.len(), 3);
        assert_eq!(one, run(2));
        // And the horizontal network alone (the helper from its first episode).
        let only = |threads: usize| {
            let cfg = TrainConfig { threads, ..base.clone() };
            let t = train_selected(&model, &cfg, Some(ControllerKind::Horizontal), &DrlPolicies::shipped(), &|_| {});
            format!("{:?} {:?}", t[0].actor, t[0].log)
        };
        assert_eq!(only(1), only(2));
    }

    #[test]
    fn odd_actor_learns_the_same_optimum_and_is_exactly_odd() {
        // The task is mirror-symmetric (x → −x, a → −a), so an odd actor fits it.
        let cfg = TrainConfig {
            episodes: 60,
            td3: Td3Config { batch_size: 128, random_steps: 300, odd_actor: true, ..Td3Config::default() },
            ..TrainConfig::default()
        };
        let t = train_env(ControllerKind::Angular, &mut Line { x: 0.0, steps: 0 }, &cfg, &mut |_| {});
        assert!(t.actor.odd);
        assert_eq!(t.actor.eval1(&[0.0]), 0.0);
        for x in [0.3f32, 0.6, 0.9] {
            assert_eq!(t.actor.eval1(&[x]), -t.actor.eval1(&[-x]));
            assert!(t.actor.eval1(&[x]) < -0.5, "mu({x}) = {}", t.actor.eval1(&[x]));
        }
    }
}
