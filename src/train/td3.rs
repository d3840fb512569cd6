//! TD3 (Fujimoto et al. 2018) as the paper uses it (§3.3, Eq. 7–9, Table 1): twin
//! critics, target networks, target-policy smoothing, delayed actor updates.

use crate::nn::{Adam, Cache, Grads, Kernel, Mlp, OutputActivation, Policy};
use crate::rng::{ComponentRng, component_rng, standard_normal};
use rand_core::Rng;

/// TD3 hyperparameters. Defaults are the paper's Table 1, plus fieldpilot's choices for
/// what the paper leaves open (exploration noise, warm-up steps), documented per field.
#[derive(Debug, Clone, PartialEq)]
pub struct Td3Config {
    /// Replay buffer size D (Table 1: 1e4).
    pub replay_size: usize,
    /// Mini-batch size N (Table 1: 512).
    pub batch_size: usize,
    /// Discount γ (Table 1: 0.99).
    pub gamma: f32,
    /// Target update rate τ (Table 1: 0.1).
    pub tau: f32,
    /// Adam learning rate δ for actor and critics (Table 1: 1e-3).
    pub learning_rate: f32,
    /// Target policy smoothing noise σ̃ of Eq. (7) (Table 1: 0.2).
    pub policy_noise: f32,
    /// Its clip c (Table 1: 0.5).
    pub noise_clip: f32,
    /// Critic updates per actor update d (Table 1: 2).
    pub policy_delay: usize,
    /// Exploration: Gaussian noise σ added to the actor's action, then clipped to [−1, 1].
    /// Not in the paper; 0.1 is TD3's reference value. (The horizontal network uses
    /// [`crate::train::TrainConfig::horizontal_exploration_noise`] instead.)
    pub exploration_noise: f32,
    /// Uniformly random actions for this many environment steps before the actor acts
    /// (fills the buffer with diverse data). Not in the paper; fieldpilot uses 0: on the
    /// angular task 2 000 random steps (20 episodes of random torques) left the buffer full
    /// of tumbling states and the actor collapsed to a constant, saturated output.
    pub random_steps: usize,
    /// Hidden layer widths of actor and critics (the paper: two layers of 32).
    pub hidden: Vec<usize>,
    /// Train the actor as an odd function, μ(s) = (net(s) − net(−s)) / 2 (see
    /// [`crate::nn::Policy`]); for problems whose mirror image negates state and action.
    pub odd_actor: bool,
    /// The kernel of the batched passes ([`Kernel::Fused`] by default; the shipped policies
    /// were trained with [`Kernel::Reference`]).
    pub kernel: Kernel,
}

impl Default for Td3Config {
    fn default() -> Self {
        Self {
            replay_size: 10_000,
            batch_size: 512,
            gamma: 0.99,
            tau: 0.1,
            learning_rate: 1e-3,
            policy_noise: 0.2,
            noise_clip: 0.5,
            policy_delay: 2,
            exploration_noise: 0.1,
            random_steps: 0,
            hidden: vec![32, 32],
            odd_actor: false,
            kernel: Kernel::default(),
        }
    }
}

/// A ring buffer of transitions `(s, a, r, s', terminated)`. Time-limit truncations are
/// stored as not terminated, so the target bootstraps through them.
#[derive(Debug, Clone)]
pub struct ReplayBuffer {
    state_dim: usize,
    action_dim: usize,
    capacity: usize,
    len: usize,
    next: usize,
    s: Vec<f32>,
    a: Vec<f32>,
    r: Vec<f32>,
    s2: Vec<f32>,
    terminated: Vec<f32>,
}

impl ReplayBuffer {
    /// An empty buffer.
    pub fn new(state_dim: usize, action_dim: usize, capacity: usize) -> Self {
        Self {
            state_dim,
            action_dim,
            capacity,
            len: 0,
            next: 0,
            s: vec![0.0; capacity * state_dim],
            a: vec![0.0; capacity * action_dim],
            r: vec![0.0; capacity],
            s2: vec![0.0; capacity * state_dim],
            terminated: vec![0.0; capacity],
        }
    }

    /// Stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Adds a transition, overwriting the oldest when full.
    pub fn push(&mut self, s: &[f32], a: &[f32], r: f32, s2: &[f32], terminated: bool) {
        let k = self.next;
        self.s[k * self.state_dim..(k + 1) * self.state_dim].copy_from_slice(s);
        self.a[k * self.action_dim..(k + 1) * self.action_dim].copy_from_slice(a);
        self.r[k] = r;
        self.s2[k * self.state_dim..(k + 1) * self.state_dim].copy_from_slice(s2);
        self.terminated[k] = if terminated { 1.0 } else { 0.0 };
        self.next = (k + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }
}

/// The TD target of Eq. (8): `r + γ (1 − terminated) min(Q₁', Q₂')`.
#[inline]
pub fn td_target(r: f32, terminated: f32, q1_next: f32, q2_next: f32, gamma: f32) -> f32 {
    r + gamma * (1.0 - terminated) * q1_next.min(q2_next)
}

/// Scratch of the actor's batched passes.
#[derive(Debug, Clone, Default)]
struct ActorBufs {
    cache: Cache,
    /// [s; −s] for an odd actor.
    input: Vec<f32>,
    /// The actor's actions (n × action_dim).
    out: Vec<f32>,
}

/// The learner: actor, twin critics, their targets and optimisers.
#[derive(Debug, Clone)]
pub struct Td3 {
    cfg: Td3Config,
    state_dim: usize,
    action_dim: usize,
    actor: Mlp,
    actor_target: Mlp,
    critics: [Mlp; 2],
    critic_targets: [Mlp; 2],
    actor_opt: Adam,
    critic_opts: [Adam; 2],
    rng: ComponentRng,
    updates: u64,
    // Scratch, reused every update.
    idx: Vec<usize>,
    bs: Vec<f32>,
    ba: Vec<f32>,
    br: Vec<f32>,
    bs2: Vec<f32>,
    bd: Vec<f32>,
    x: Vec<f32>,
    y: Vec<f32>,
    dq: Vec<f32>,
    da: Vec<f32>,
    actor_bufs: ActorBufs,
    cache_q: [Cache; 2],
    grads_a: Grads,
    grads_q: [Grads; 2],
}

impl Td3 {
    /// A fresh learner; every network is initialised from the stream of `(seed, tag)`.
    pub fn new(state_dim: usize, action_dim: usize, cfg: Td3Config, seed: u64, tag: &str) -> Self {
        let mut init = component_rng(seed, &format!("{tag}/init"));
        let mut widths = vec![state_dim];
        widths.extend_from_slice(&cfg.hidden);
        widths.push(action_dim);
        let actor = Mlp::new(&widths, OutputActivation::Tanh, &mut init);
        let mut cw = vec![state_dim + action_dim];
        cw.extend_from_slice(&cfg.hidden);
        cw.push(1);
        let critics =
            [Mlp::new(&cw, OutputActivation::Linear, &mut init), Mlp::new(&cw, OutputActivation::Linear, &mut init)];
        let lr = cfg.learning_rate;
        Self {
            state_dim,
            action_dim,
            actor_target: actor.clone(),
            critic_targets: critics.clone(),
            actor_opt: Adam::new(&actor, lr),
            critic_opts: [Adam::new(&critics[0], lr), Adam::new(&critics[1], lr)],
            grads_a: actor.zero_grads(),
            grads_q: [critics[0].zero_grads(), critics[1].zero_grads()],
            actor,
            critics,
            rng: component_rng(seed, &format!("{tag}/updates")),
            updates: 0,
            idx: Vec::new(),
            bs: Vec::new(),
            ba: Vec::new(),
            br: Vec::new(),
            bs2: Vec::new(),
            bd: Vec::new(),
            x: Vec::new(),
            y: Vec::new(),
            dq: Vec::new(),
            da: Vec::new(),
            actor_bufs: ActorBufs::default(),
            cache_q: [Cache::default(), Cache::default()],
            cfg,
        }
    }

    /// The actor μ_α as a policy.
    pub fn policy(&self) -> Policy {
        Policy { net: self.actor.clone(), odd: self.cfg.odd_actor }
    }

    /// μ_α(s) for one state (single action).
    pub fn act(&self, s: &[f32]) -> f32 {
        crate::nn::eval_single(&self.actor, self.cfg.odd_actor, s)
    }

    /// Batched actor output into `b.out` (n × action_dim); for an odd actor the network
    /// runs on [s; −s] and `out = (y₊ − y₋) / 2`. Leaves `b.cache` ready for the backward pass.
    fn actor_forward(net: &Mlp, kernel: Kernel, odd: bool, s: &[f32], n: usize, b: &mut ActorBufs) {
        b.out.clear();
        if !odd {
            net.forward_with(kernel, s, n, &mut b.cache);
            b.out.extend_from_slice(b.cache.output());
            return;
        }
        b.input.clear();
        b.input.extend_from_slice(s);
        b.input.extend(s.iter().map(|v| -v));
        net.forward_with(kernel, &b.input, 2 * n, &mut b.cache);
        let y = b.cache.output();
        let ad = y.len() / (2 * n);
        for k in 0..n * ad {
            b.out.push(0.5 * (y[k] - y[n * ad + k]));
        }
    }

    /// The hyperparameters.
    pub fn config(&self) -> &Td3Config {
        &self.cfg
    }

    /// Critic updates so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Q₁(s, a) for one pair (diagnostics and tests).
    pub fn q1(&self, s: &[f32], a: &[f32]) -> f32 {
        let mut x = s.to_vec();
        x.extend_from_slice(a);
        let mut y = [0f32];
        self.critics[0].forward_one(&x, &mut y);
        y[0]
    }

    fn concat(x: &mut Vec<f32>, s: &[f32], a: &[f32], sd: usize, ad: usize, n: usize) {
        x.clear();
        x.resize(n * (sd + ad), 0.0);
        for (k, row) in x.chunks_exact_mut(sd + ad).enumerate() {
            let (xs, xa) = row.split_at_mut(sd);
            copy_row(xs, &s[k * sd..(k + 1) * sd]);
            copy_row(xa, &a[k * ad..(k + 1) * ad]);
        }
    }

    /// One TD3 update from a mini-batch of `buf`: both critics towards Eq. (8)'s target
    /// with the smoothed target action of Eq. (7); every `policy_delay` updates, the actor
    /// along Eq. (9) and all targets by τ. Returns the mean critic loss.
    pub fn update(&mut self, buf: &ReplayBuffer) -> f32 {
        let (sd, ad) = (self.state_dim, self.action_dim);
        let n = self.cfg.batch_size.min(buf.len()).max(1);
        self.idx.clear();
        for _ in 0..n {
            self.idx.push((self.rng.next_u64() % buf.len() as u64) as usize);
        }
        for (v, len) in [(&mut self.bs, sd), (&mut self.ba, ad), (&mut self.bs2, sd)] {
            v.clear();
            v.resize(n * len, 0.0);
        }
        self.br.clear();
        self.bd.clear();
        for (j, &k) in self.idx.iter().enumerate() {
            copy_row(&mut self.bs[j * sd..(j + 1) * sd], &buf.s[k * sd..(k + 1) * sd]);
            copy_row(&mut self.ba[j * ad..(j + 1) * ad], &buf.a[k * ad..(k + 1) * ad]);
            self.br.push(buf.r[k]);
            copy_row(&mut self.bs2[j * sd..(j + 1) * sd], &buf.s2[k * sd..(k + 1) * sd]);
            self.bd.push(buf.terminated[k]);
        }
        // Eq. (7): target action with clipped Gaussian smoothing noise.
        let odd = self.cfg.odd_actor;
        let kernel = self.cfg.kernel;
        Self::actor_forward(&self.actor_target, kernel, odd, &self.bs2, n, &mut self.actor_bufs);
        let mut a2: Vec<f32> = self.actor_bufs.out.clone();
        for v in &mut a2 {
            let eps = (self.cfg.policy_noise * standard_normal(&mut self.rng) as f32)
                .clamp(-self.cfg.noise_clip, self.cfg.noise_clip);
            *v = (*v + eps).clamp(-1.0, 1.0);
        }
        Self::concat(&mut self.x, &self.bs2, &a2, sd, ad, n);
        self.critic_targets[0].forward_with(kernel, &self.x, n, &mut self.cache_q[0]);
        self.critic_targets[1].forward_with(kernel, &self.x, n, &mut self.cache_q[1]);
        self.y.clear();
        for k in 0..n {
            let (q1, q2) = (self.cache_q[0].output()[k], self.cache_q[1].output()[k]);
            self.y.push(td_target(self.br[k], self.bd[k], q1, q2, self.cfg.gamma));
        }
        // Eq. (8): both critics.
        Self::concat(&mut self.x, &self.bs, &self.ba, sd, ad, n);
        let mut loss = 0.0;
        for c in 0..2 {
            self.critics[c].forward_with(kernel, &self.x, n, &mut self.cache_q[c]);
            self.dq.clear();
            for k in 0..n {
                let d = self.cache_q[c].output()[k] - self.y[k];
                loss += d * d / (2 * n) as f32;
                self.dq.push(2.0 * d / n as f32);
            }
            self.grads_q[c].clear();
            self.critics[c].backward_with(kernel, &self.dq, &mut self.cache_q[c], Some(&mut self.grads_q[c]), false);
            self.critic_opts[c].step(&mut self.critics[c], &self.grads_q[c]);
        }
        self.updates += 1;
        // Eq. (9): delayed actor update, ascending Q₁(s, μ(s)).
        if self.updates.is_multiple_of(self.cfg.policy_delay.max(1) as u64) {
            Self::actor_forward(&self.actor, kernel, odd, &self.bs, n, &mut self.actor_bufs);
            let a_pi = self.actor_bufs.out.clone();
            Self::concat(&mut self.x, &self.bs, &a_pi, sd, ad, n);
            self.critics[0].forward_with(kernel, &self.x, n, &mut self.cache_q[0]);
            self.dq.clear();
            self.dq.resize(n, -1.0 / n as f32);
            self.critics[0].backward_with(kernel, &self.dq, &mut self.cache_q[0], None, true);
            self.da.clear();
            let gx = self.cache_q[0].input_grad();
            for k in 0..n {
                self.da.extend_from_slice(&gx[k * (sd + ad) + sd..(k + 1) * (sd + ad)]);
            }
            if odd {
                // out = (y₊ − y₋)/2  ⇒  dL/dy₊ = dL/dout / 2, dL/dy₋ = −dL/dout / 2.
                let half: Vec<f32> = self.da.iter().map(|g| 0.5 * g).collect();
                self.da.clear();
                self.da.extend_from_slice(&half);
                self.da.extend(half.iter().map(|g| -g));
            }
            self.grads_a.clear();
            self.actor.backward_with(kernel, &self.da, &mut self.actor_bufs.cache, Some(&mut self.grads_a), false);
            self.actor_opt.step(&mut self.actor, &self.grads_a);
            let tau = self.cfg.tau;
            self.actor_target.soft_update(&self.actor, tau);
            for c in 0..2 {
                self.critic_targets[c].soft_update(&self.critics[c], tau);
            }
        }
        loss
    }
}

/// `dst.copy_from_slice(src)` for the short rows of a mini-batch (a state, an action)
/// without a call into libc: with the length unknown at compile time every row was a
/// `memcpy` call of 4–28 bytes, thousands per update (11 % of a TD3 update's profile,
/// issue #16). The widths the networks have are copied as fixed-size arrays.
#[inline(always)]
fn copy_row(dst: &mut [f32], src: &[f32]) {
    macro_rules! fixed {
        ($($n:literal)*) => {
            match src.len() {
                $($n => {
                    let d: &mut [f32; $n] = dst.try_into().expect("row lengths agree");
                    *d = src.try_into().expect("matched length");
                })*
                _ => dst.copy_from_slice(src),
            }
        };
    }
    fixed!(1 2 3 4 5 6 7 8 9 10 11 12);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn td_target_bootstraps_only_through_non_terminal_transitions() {
        // Eq. (8) with the smaller of the twin targets.
        assert_eq!(td_target(1.0, 0.0, 2.0, 3.0, 0.5), 2.0);
        // A terminal transition (collision, goal) does not bootstrap …
        assert_eq!(td_target(1.0, 1.0, 2.0, 3.0, 0.5), 1.0);
        // … and the buffer stores truncation as non-terminal.
        let mut b = ReplayBuffer::new(1, 1, 2);
        b.push(&[0.0], &[0.0], 0.0, &[0.0], false);
        b.push(&[0.0], &[0.0], 0.0, &[0.0], true);
        assert_eq!(b.terminated, vec![0.0, 1.0]);
        b.push(&[5.0], &[0.0], 0.0, &[0.0], false);
        assert_eq!((b.len(), b.s[0]), (2, 5.0), "ring buffer overwrites the oldest");
    }
}
