"""Speed of fieldpilot's Gymnasium environments from Python (issue #32), side by side in one run:

    python python/benches/envs.py     # after `pip install ./python`

Prints the median over 7 repetitions of vehicle control steps per second (50 Hz steps, each
10 RK4 physics steps) for one environment through `gymnasium.make` (with Gymnasium's
wrappers), the same unwrapped, the vector environment at 64 and 256 sub-environments, and the
avoidance task (a step flies the paper's densest crossing's three vehicles with the APF +
DRL hierarchy and ideal sensing); zero actions, episodes reset as they end. Compare the rows of one run (the machine is shared).
"""

from __future__ import annotations

import statistics
import time

import gymnasium as gym
import numpy as np

import fieldpilot


def single(env, steps: int) -> float:
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, np.float32)
    t = time.perf_counter()
    for _ in range(steps):
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()
    return steps / (time.perf_counter() - t)


def vector(n: int, task: str, calls: int) -> float:
    v = fieldpilot.FieldpilotVectorEnv(n, task=task)
    v.reset(seed=0)
    a = np.zeros((n, v.single_action_space.shape[0]), np.float32)
    t = time.perf_counter()
    for _ in range(calls):
        v.step(a)
    return n * calls / (time.perf_counter() - t)


def main() -> None:
    cases = {
        "Hover-v0 (rpm), gymnasium.make": lambda: single(gym.make("fieldpilot/Hover-v0"), 20_000),
        "Hover-v0 (rpm), unwrapped": lambda: single(gym.make("fieldpilot/Hover-v0").unwrapped, 20_000),
        "Horizontal-v0, gymnasium.make": lambda: single(gym.make("fieldpilot/Horizontal-v0"), 20_000),
        "vector, 64 hover": lambda: vector(64, "hover", 2_000),
        "vector, 256 hover": lambda: vector(256, "hover", 500),
        "vector, 64 horizontal": lambda: vector(64, "horizontal", 2_000),
        "Avoid-v0 (3 vehicles), unwrapped": lambda: single(gym.make("fieldpilot/Avoid-v0").unwrapped, 3_000),
        "vector, 64 avoid": lambda: vector(64, "avoid", 50),
    }
    runs: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(7):
        for k, f in cases.items():  # interleaved, so drift in the machine's load hits every case
            runs[k].append(f())
    for k, v in runs.items():
        print(f"{k:<34} median {statistics.median(v):>12,.0f} steps/s   (min {min(v):,.0f}, max {max(v):,.0f})")


if __name__ == "__main__":
    main()
