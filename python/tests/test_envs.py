"""fieldpilot's Gymnasium environments (issue #32): Gymnasium's own checker, seeding, the
vector environment against single ones, bit-for-bit agreement with `fieldpilot train
rollout` (the Rust core through the CLI), bad input, and a short stable-baselines3 run whose
policy is loaded back by fieldpilot."""

from __future__ import annotations

import copy
import os
import pathlib
import subprocess
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import fieldpilot
from fieldpilot import FieldpilotEnv, FieldpilotVectorEnv
from fieldpilot._core import Policy

REPO = pathlib.Path(__file__).resolve().parents[2]
BIN = pathlib.Path(os.environ.get("FIELDPILOT_BIN", REPO / "target" / "release" / "fieldpilot"))

KINDS = [
    ("fieldpilot/Angular-v0", {}),
    ("fieldpilot/Vertical-v0", {}),
    ("fieldpilot/Horizontal-v0", {}),
    ("fieldpilot/Horizontal-v0", {"randomize": True}),
    ("fieldpilot/Hover-v0", {"level": "rpm"}),
    ("fieldpilot/Hover-v0", {"level": "attitude"}),
    ("fieldpilot/Waypoint-v0", {"level": "position"}),
    ("fieldpilot/Waypoint-v0", {"level": "attitude", "randomize": True}),
    ("fieldpilot/Avoid-v0", {"family": "wall", "max_steps": 300}),
    ("fieldpilot/Avoid-v0", {"family": "crossing", "estimate": "uwb", "wind_mps": 2.0, "max_steps": 300}),
]


@pytest.mark.parametrize("env_id,kw", KINDS)
def test_gymnasiums_env_checker_passes(env_id, kw):
    env = gym.make(env_id, render_mode="rgb_array", **kw)
    with warnings.catch_warnings():
        # Unbounded Box observations (positions, rates) are what they are.
        warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value is")
        check_env(env.unwrapped, skip_render_check=False)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs) and set(info) <= {"episode_seed"}
    frame = env.render()
    assert frame.shape == (256, 512, 3) and frame.dtype == np.uint8 and (frame != 255).any()


@pytest.mark.parametrize("env_id,kw", KINDS)
def test_same_seed_same_episode_other_seed_other_episode(env_id, kw):
    def run(seed):
        env = gym.make(env_id, **kw)
        rng = np.random.default_rng(0)
        out = [env.reset(seed=seed)[0]]
        for _ in range(60):
            o, r, te, tr, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            out.append(np.append(o, [r, te, tr]))
            if te or tr:
                out.append(env.reset()[0])
        return np.concatenate(out)

    a, b, c = run(5), run(5), run(6)
    assert np.array_equal(a, b)
    if "Hover" not in env_id or kw.get("randomize"):
        # Hover starts at the same place with the same target unless randomised.
        assert not np.array_equal(a, c)


def test_terminated_and_truncated_follow_gymnasium():
    env = gym.make("fieldpilot/Hover-v0")
    env.reset(seed=0)
    # Hover rotor speeds: nothing happens until the 8 s limit, which truncates (400 steps).
    for k in range(1, 401):
        _, _, te, tr, _ = env.step(np.zeros(4, np.float32))
        assert not te and tr == (k == 400)
    env.reset(seed=0)
    # One side's rotors at +5 %, the other's at -5 %: the tilt limit terminates the episode.
    for _ in range(400):
        _, _, te, tr, _ = env.step(np.array([1, -1, -1, 1], np.float32))
        if te or tr:
            break
    assert te and not tr


def rollout_cli(tmp_path, task, seed, actions, **kw):
    act = tmp_path / "actions.csv"
    # str() of a NumPy float32 is its shortest decimal, which reads back as the same f32.
    act.write_text("".join(",".join(str(np.float32(x)) for x in row) + "\n" for row in actions))
    cmd = [str(BIN), "train", "rollout", "--task", task, "--seed", str(seed), "--actions", str(act)]
    if "level" in kw:
        cmd += ["--level", kw["level"]]
    if kw.get("randomize"):
        cmd += ["--randomize"]
    text = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    rows = [line.split(",") for line in text.strip().splitlines()]
    obs = [np.array([np.float32(x) for x in r[1:-3]], dtype=np.float32) for r in rows]
    rest = [(np.float32(r[-3]), r[-2] == "1", r[-1] == "1") for r in rows]
    return obs, rest


@pytest.mark.parametrize(
    "task,kw",
    [("angular", {}), ("horizontal", {"randomize": True}), ("hover", {"level": "rpm"}),
     ("waypoint", {"level": "attitude", "randomize": True}), ("waypoint", {"level": "position"})],
)
def test_a_seeded_rollout_is_bitwise_fieldpilots_own(tmp_path, task, kw):
    env = FieldpilotEnv(task=task, **kw)
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1.2, 1.2, (150, env.action_space.shape[0])).astype(np.float32)
    obs, rest = rollout_cli(tmp_path, task, 11, actions, **kw)
    o, _ = env.reset(seed=11)
    assert np.array_equal(o, obs[0])
    for k, a in enumerate(actions, start=1):
        o, r, te, tr, _ = env.step(a)
        assert np.array_equal(o, obs[k]), f"step {k}"
        assert (np.float32(r), te, tr) == rest[k], f"step {k}"
        if te or tr:
            break
    assert len(obs) == k + 1


@pytest.mark.parametrize(
    "family,est,extra",
    [("crossing", "truth", []), ("pocket-u", "uwb", ["--wind", "2"]), ("pocket-l", "truth", ["--fp-plan"]),
     ("wall", "truth", ["--fp-cruise", "1.5"])],
)
def test_avoid_with_action_zero_is_fieldpilot_run_bit_for_bit(tmp_path, family, est, extra):
    kw = {"family": family, "estimate": est, "wind_mps": 2.0 if "--wind" in extra else 0.0, "plan": "--fp-plan" in extra,
          "cruise": 1.5 if "--fp-cruise" in extra else 0.0}
    env = FieldpilotEnv(task="avoid", **kw)
    obs, info = env.reset(seed=3)
    assert obs.shape == (44,)
    path = [env.state()[:3].copy()]
    while True:
        _, _, te, tr, _ = env.step(np.zeros(3, np.float32))
        path.append(env.state()[:3].copy())
        if te or tr:
            break
    world = tmp_path / "world.toml"
    world.write_text(env.core.world_toml(0))
    csv = tmp_path / "path.csv"
    subprocess.run([str(BIN), "run", "--world", str(world), "--controller", "fieldpilot", "--seed",
                    str(info["episode_seed"]), "--estimate", est, "--path-csv", str(csv), *extra],
                   check=True, capture_output=True, text=True)
    rows = [line.split(",") for line in csv.read_text().splitlines()[1:]]
    first = rows[0][1]
    theirs = [np.array([float(x) for x in r[3:6]]) for r in rows if r[1] == first]
    assert len(theirs) >= len(path)
    for k, (a, b) in enumerate(zip(path, theirs)):
        assert np.array_equal(a, b), f"step {k}: {a} against fieldpilot run's {b}"


def test_the_vector_env_steps_each_sub_env_as_the_single_env_with_seed_plus_k():
    n, seed = 7, 40
    venv = gym.make_vec("fieldpilot/Waypoint-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        level="attitude", episode_s=0.5)
    singles = [FieldpilotEnv(task="waypoint", level="attitude", episode_s=0.5) for _ in range(n)]
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    obs, _ = venv.reset(seed=seed)
    assert obs.shape == (n, 12) and obs.dtype == np.float32
    ended = [False] * n
    for k, e in enumerate(singles):
        assert np.array_equal(e.reset(seed=seed + k)[0], obs[k])
    rng = np.random.default_rng(1)
    resets = 0
    for _ in range(80):
        acts = rng.uniform(-1, 1, (n, 4)).astype(np.float32)
        obs, rew, term, trunc, _ = venv.step(acts)
        for k, e in enumerate(singles):
            if ended[k]:  # next-step autoreset: this step is the reset
                want = (e.reset()[0], 0.0, False, False)
                resets += 1
                ended[k] = False
            else:
                o, r, te, tr, _ = e.step(acts[k])
                want = (o, r, te, tr)
                ended[k] = te or tr
            assert np.array_equal(obs[k], want[0]) and rew[k] == want[1]
            assert (bool(term[k]), bool(trunc[k])) == (want[2], want[3])
    assert resets >= n, "every sub-environment went through an autoreset"


def test_the_avoid_vector_env_autoresets_into_new_worlds():
    venv = FieldpilotVectorEnv(3, task="avoid", family="wall", max_steps=40)
    obs, _ = venv.reset(seed=7)
    single = FieldpilotEnv(task="avoid", family="wall", max_steps=40)
    assert np.array_equal(single.reset(seed=8)[0], obs[1])
    seeds = {venv.core.episode_seed(0)}
    for t in range(90):
        obs, rew, term, trunc, _ = venv.step(np.zeros((3, 3), np.float32))
        o, r, te, tr, _ = single.step(np.zeros(3, np.float32)) if t < 40 else (obs[1], rew[1], False, False, None)
        if t < 40:
            assert np.array_equal(o, obs[1]) and (te, tr) == (bool(term[1]), bool(trunc[1]))
        seeds.add(venv.core.episode_seed(0))
    assert trunc.dtype == bool and len(seeds) >= 2, "the 40-step episodes ended and new worlds began"


def test_copies_step_on_their_own():
    env = FieldpilotEnv(task="waypoint", level="position")
    env.reset(seed=2)
    twin = copy.deepcopy(env)
    a = np.array([0.5, -0.2, 0.1], np.float32)
    assert np.array_equal(env.step(a)[0], twin.step(a)[0])
    env.step(a)
    assert not np.array_equal(env.core.state(0), twin.core.state(0))


def test_bad_input_is_refused_with_a_reason():
    with pytest.raises(ValueError, match="unknown task"):
        FieldpilotEnv(task="hovr")
    with pytest.raises(ValueError, match="unknown action level"):
        FieldpilotEnv(level="thrust")
    with pytest.raises(ValueError, match="episode_s"):
        FieldpilotEnv(episode_s=0.0)
    with pytest.raises(ValueError):
        FieldpilotEnv(vehicle="/nonexistent.toml")
    with pytest.raises(ValueError, match="shape"):
        FieldpilotVectorEnv(3).core.step(np.zeros((2, 4), np.float32))
    with pytest.raises(ValueError, match="unknown world family"):
        FieldpilotEnv(task="avoid", family="maze")
    with pytest.raises(ValueError, match="unknown estimate"):
        FieldpilotEnv(task="avoid", estimate="gps")
    with pytest.raises(ValueError, match="avoidance task only"):
        FieldpilotEnv(task="hover", family="wall")
    env = FieldpilotEnv()
    env.reset(seed=0)
    o, *_ = env.step(np.array([np.nan, np.inf, -np.inf, 0], np.float32))
    assert np.isfinite(o).all(), "a non-finite action entry counts as 0 (or the bound)"


def test_sb3_td3_trains_the_horizontal_network_and_fieldpilot_flies_the_saved_file(tmp_path):
    pytest.importorskip("stable_baselines3")
    import sys

    sys.path.insert(0, str(REPO / "python" / "examples"))
    import train_sb3_td3 as ex

    model, _ = ex.train(1500, 1)
    path = ex.save(model, tmp_path / "policies", 1500, 1, 0.0)
    text = path.read_text()
    assert 'symmetry = "none"' in text and 'kernel = "stable-baselines3"' in text
    # fieldpilot's reading of the file gives the actor's outputs (f32, summed in another order).
    obs = np.random.default_rng(0).uniform(-3, 3, (200, 6)).astype(np.float32)
    theirs = ex.actor_output(model, obs).reshape(-1)
    mine = Policy(str(path))(obs)
    assert np.allclose(mine, theirs, rtol=0, atol=2e-6), np.abs(mine - theirs).max()
    r = subprocess.run([str(BIN), "eval", "controllers", "--policies", str(path.parent), "--steps", "2",
                        "--flights", "1"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "horizontal" in r.stdout.lower(), r.stdout[-2000:]
