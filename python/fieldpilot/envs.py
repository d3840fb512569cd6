"""Gymnasium environments on fieldpilot's Rust core (issue #32).

Every environment is a ``fieldpilot._core.Batch``: the pure Rust environments of
``src/train/env.rs`` (the paper's three training tasks) and ``src/train/hover.rs`` (hover and
waypoint tasks at gym-pybullet-drones' action levels), stepped in Rust with the GIL released.
``FieldpilotEnv`` is one of them as a ``gymnasium.Env``; ``FieldpilotVectorEnv`` is N of
them as a ``gymnasium.vector.VectorEnv`` stepped in one call. docs/python.md lists the
spaces with their units.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from fieldpilot._core import CONTROL_DT, Batch

TASKS = ("angular", "vertical", "horizontal", "hover", "waypoint", "avoid")
LEVELS = ("rpm", "attitude", "position")


AVOID_KEYS = ("world", "family", "dmin", "count", "k", "aim_m", "estimate", "wind_mps", "wind_from_deg", "max_steps", "plan", "cruise")


def _core(task: str, n: int, level: str, randomize: bool, policies, vehicle, episode_s: float, autoreset: bool,
          avoid: dict[str, Any]) -> Batch:
    """The Rust batch for `task`; the avoidance task takes the AVOID_KEYS options."""
    if task == "avoid":
        if randomize or policies is not None or vehicle is not None:
            raise ValueError("the avoidance task flies the shipped networks on the bundled vehicle, not randomised")
        return Batch.avoidance(n, autoreset=autoreset, **avoid)
    if avoid:
        raise ValueError(f"{sorted(avoid)}: options of the avoidance task only")
    return Batch(task, n, level, randomize, policies, vehicle, episode_s, autoreset)


def _spaces(core: Batch) -> tuple[spaces.Box, spaces.Box]:
    obs = spaces.Box(-np.inf, np.inf, shape=(core.obs_dim,), dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(core.act_dim,), dtype=np.float32)
    return obs, act


def _draw(state: np.ndarray, target: np.ndarray | None, size: int = 256) -> np.ndarray:
    """An RGB picture (size x 2*size): the top view (x right, y up) and the side view (x
    right, z up), 4 m across, centred on the target (or the vehicle), the vehicle a blue
    dot with its body x axis in red, the target a green cross."""
    img = np.full((size, 2 * size, 3), 255, dtype=np.uint8)
    img[:, size - 1 : size + 1] = 200
    centre = target if target is not None else state[:3]
    scale = size / 4.0
    w, x, y, z = state[6:10]
    forward = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])

    def put(u: float, v: float, off: int, colour: tuple[int, int, int], r: int) -> None:
        cu = int(round(size / 2 + u * scale)) + off
        cv = int(round(size / 2 - v * scale))
        lo_u, hi_u = max(off, cu - r), min(off + size, cu + r + 1)
        lo_v, hi_v = max(0, cv - r), min(size, cv + r + 1)
        if lo_u < hi_u and lo_v < hi_v:
            img[lo_v:hi_v, lo_u:hi_u] = colour

    for off, (a, b) in ((0, (0, 1)), (size, (0, 2))):
        rel = state[:3] - centre
        if target is not None:
            for t in np.linspace(-0.15, 0.15, 7):
                put(t, 0, off, (0, 160, 0), 1)
                put(0, t, off, (0, 160, 0), 1)
        for t in np.linspace(0, 0.3, 8):
            put(rel[a] + t * forward[a], rel[b] + t * forward[b], off, (220, 0, 0), 1)
        put(rel[a], rel[b], off, (0, 60, 220), 4)
    return img


class FieldpilotEnv(gym.Env):
    """One fieldpilot task as a Gymnasium environment.

    ``task``: ``angular``, ``vertical``, ``horizontal`` (the paper's §4.1 training tasks, as
    ``fieldpilot train`` flies them), ``hover`` or ``waypoint`` (with ``level`` ``rpm``,
    ``attitude`` or ``position``). ``randomize``: every episode's mass, motor lag, wind and
    estimate preset drawn as ``fieldpilot train --randomize``. ``policies``: a directory of
    trained networks (``fieldpilot train --out``) for the tasks that fly them; the shipped ones
    by default. The environment truncates its own episodes (no TimeLimit wrapper needed).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1 / CONTROL_DT))}

    def __init__(
        self,
        task: str = "hover",
        level: str = "rpm",
        randomize: bool = False,
        policies: str | None = None,
        vehicle: str | None = None,
        episode_s: float = 8.0,
        render_mode: str | None = None,
        **avoid: Any,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not one of {self.metadata['render_modes']}")
        self.task, self.level = task, level
        self.render_mode = render_mode
        self.core = _core(task, 1, level, randomize, policies, vehicle, episode_s, False, avoid)
        self.observation_space, self.action_space = _spaces(self.core)
        self._seeded = False
        self._last_obs: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            # Never seeded: a stream of its own, drawn from Gymnasium's entropy-seeded RNG.
            seed = int(self.np_random.integers(0, 2**63 - 1))
        self._seeded = True
        obs = self.core.reset([seed])[0]
        self._last_obs = obs
        info = {}
        if self.task == "avoid":
            info["episode_seed"] = self.core.episode_seed(0)
        return obs, info

    def step(self, action):
        a = np.asarray(action, dtype=np.float32).reshape(1, self.core.act_dim)
        obs, rew, term, trunc = self.core.step(a)
        self._last_obs = obs[0]
        return obs[0], float(rew[0]), bool(term[0]), bool(trunc[0]), {}

    def state(self) -> np.ndarray:
        """The true state: position (3), velocity (3), quaternion w, x, y, z (4), body rates
        (3), rotor speeds (4, rpm)."""
        return self.core.state(0)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        s = self.state()
        target = None
        if self.task in ("hover", "waypoint", "avoid") and self._last_obs is not None:
            target = s[:3] - self._last_obs[:3].astype(np.float64)
        return _draw(s, target)


class FieldpilotVectorEnv(VectorEnv):
    """``num_envs`` environments of one task stepped in one call into Rust (no Python loop
    per environment, the GIL released, four vehicles' physics at a time), with Gymnasium's
    next-step autoreset. ``reset(seed=s)`` seeds sub-environment k with ``s + k``, as
    Gymnasium's own vector environments do, so sub-environment k replays
    ``FieldpilotEnv.reset(seed=s + k)`` step for step."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 64,
        task: str = "hover",
        level: str = "rpm",
        randomize: bool = False,
        policies: str | None = None,
        vehicle: str | None = None,
        episode_s: float = 8.0,
        **avoid: Any,
    ):
        self.core = _core(task, num_envs, level, randomize, policies, vehicle, episode_s, True, avoid)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces(self.core)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._seeded = False

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        if isinstance(seed, int):
            seeds: list[int | None] = [seed + k for k in range(self.num_envs)]
        elif seed is None:
            seeds = [None] * self.num_envs
        else:
            seeds = list(seed)
        if seed is not None:
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random(seeds[0])
        if not self._seeded and all(s is None for s in seeds):
            base = int(self.np_random.integers(0, 2**62))
            seeds = [base + k for k in range(self.num_envs)]
        self._seeded = True
        return self.core.reset(seeds), {}

    def step(self, actions):
        a = np.ascontiguousarray(actions, dtype=np.float32).reshape(self.num_envs, self.core.act_dim)
        obs, rew, term, trunc = self.core.step(a)
        return obs, rew.astype(np.float64), term, trunc, {}
