"""Train the paper's horizontal network with stable-baselines3's TD3 on fieldpilot/Horizontal-v0,
save it in fieldpilot's policy file format, and evaluate it with `fieldpilot eval controllers`.

    python python/examples/train_sb3_td3.py --steps 60000 --out sb3-policies
    fieldpilot eval controllers --policies sb3-policies

The horizontal task flies through the shipped angular and vertical networks (as `fieldpilot
train` trains it after them); the output directory gets those two beside the new
horizontal.toml, so that it is a complete set for `--policies`. The network is SB3's TD3
actor as it is (ReLU hidden layers, tanh output) with the paper's 32 x 32 hidden widths and
hyperparameters (§4.1: replay 10,000, batch 512, gamma 0.99, tau 0.1, Adam 1e-3, policy noise
0.2 clipped at 0.5, delay 2, exploration sigma 0.2), but without fieldpilot's odd symmetry
(SB3's actor has none), so it is written with `symmetry = "none"`.
"""

from __future__ import annotations

import argparse
import pathlib
import shutil
import subprocess
import sys

import gymnasium as gym
import numpy as np

import fieldpilot  # noqa: F401  (registers the environments)

REPO = pathlib.Path(__file__).resolve().parents[2]


def write_policy(model, path: pathlib.Path, command: str, steps: int, seed: int, final_return: float) -> None:
    """The TD3 actor as a fieldpilot policy file, written by fieldpilot's own writer
    (`fieldpilot._core.save_policy`: src/nn/file.rs's format, the inputs' names and checks)."""
    import torch

    from fieldpilot._core import save_policy

    layers = []
    for lin in (m for m in model.actor.mu.modules() if isinstance(m, torch.nn.Linear)):
        w = lin.weight.detach().cpu().numpy().astype(np.float32)  # (out, in); the file is input-major
        b = lin.bias.detach().cpu().numpy().astype(np.float32)
        layers.append((w.shape[1], w.shape[0], w.T.reshape(-1).tolist(), b.tolist()))
    training = {
        "command": command,
        "seed": seed,
        "episodes": steps // 500,
        "episode_steps": 500,
        "vehicle": "cf2x",
        "control_dt_s": 0.02,
        "physics_substeps": 10,
        "replay_size": model.buffer_size,
        "batch_size": model.batch_size,
        "gamma": float(model.gamma),
        "tau": float(model.tau),
        "learning_rate": float(model.learning_rate),
        "policy_noise": float(model.target_policy_noise),
        "noise_clip": float(model.target_noise_clip),
        "policy_delay": model.policy_delay,
        "exploration_noise": 0.2,
        "random_steps": model.learning_starts,
        "final_return": float(final_return),
        "fieldpilot_version": "0.1.0",
        "kernel": "stable-baselines3",
    }
    save_policy(str(path), "horizontal", layers, training)


def actor_output(model, obs: np.ndarray) -> np.ndarray:
    """The deterministic actor's output for observations (n, 6)."""
    import torch

    with torch.no_grad():
        return model.actor(torch.as_tensor(obs, dtype=torch.float32)).cpu().numpy()


def train(steps: int, seed: int):
    """TD3 on fieldpilot/Horizontal-v0 for `steps` steps; the model and the mean return of its
    last ten episodes."""
    import torch
    from stable_baselines3 import TD3
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.noise import NormalActionNoise

    torch.set_num_threads(1)
    env = Monitor(gym.make("fieldpilot/Horizontal-v0"))
    model = TD3(
        "MlpPolicy",
        env,
        learning_rate=1e-3,
        buffer_size=10_000,
        learning_starts=min(1_000, steps // 2),
        batch_size=512,
        tau=0.1,
        gamma=0.99,
        policy_delay=2,
        target_policy_noise=0.2,
        target_noise_clip=0.5,
        action_noise=NormalActionNoise(np.zeros(1), 0.2 * np.ones(1)),
        policy_kwargs={"net_arch": [32, 32]},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    model.learn(total_timesteps=steps)
    returns = [float(r) for r in env.get_episode_rewards()[-10:]]
    return model, (float(np.mean(returns)) if returns else 0.0)


def save(model, out: pathlib.Path, steps: int, seed: int, final: float) -> pathlib.Path:
    """A complete --policies directory: the shipped angular and vertical networks and the
    trained horizontal one."""
    out.mkdir(parents=True, exist_ok=True)
    for name in ("angular", "vertical"):
        shutil.copy(REPO / "policies" / f"{name}.toml", out / f"{name}.toml")
    command = f"python/examples/train_sb3_td3.py --steps {steps} --seed {seed}"
    write_policy(model, out / "horizontal.toml", command, steps, seed, final)
    return out / "horizontal.toml"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=60_000, help="environment steps to train (500 per episode)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path("sb3-policies"))
    ap.add_argument("--fieldpilot", default=str(REPO / "target" / "release" / "fieldpilot"),
                    help="the fieldpilot binary for the evaluation")
    ap.add_argument("--no-eval", action="store_true", help="train and save only")
    a = ap.parse_args(argv)
    model, final = train(a.steps, a.seed)
    path = save(model, a.out, a.steps, a.seed, final)
    print(f"trained {a.steps} steps; mean return of the last ten episodes {final:.3f}; wrote {path}")
    if a.no_eval:
        return 0
    r = subprocess.run([a.fieldpilot, "eval", "controllers", "--policies", str(a.out)], text=True)
    return r.returncode


if __name__ == "__main__":
    sys.exit(main())
