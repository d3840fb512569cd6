"""fieldpilot from Python: Gymnasium environments on the Rust quadrotor core (issue #32).

Importing the package registers, under the ``fieldpilot/`` namespace:

- ``fieldpilot/Angular-v0``, ``fieldpilot/Vertical-v0``, ``fieldpilot/Horizontal-v0``: the
  paper's three training tasks (§4.1; states Eq. 10-13, actions Eq. 15, reward Eq. 16);
- ``fieldpilot/Hover-v0`` and ``fieldpilot/Waypoint-v0``: gym-pybullet-drones-style tasks, with
  ``level="rpm"`` (default), ``"attitude"`` or ``"position"``;
- ``fieldpilot/Avoid-v0``: fly through a world with the APF + DRL hierarchy, the action moving
  the point it flies to (0: the target, as ``fieldpilot run --controller fieldpilot``).

``gymnasium.make(id, **kwargs)`` gives one environment; ``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")`` gives N stepped together in Rust. See
docs/python.md.
"""

from gymnasium.envs.registration import register

from fieldpilot.envs import FieldpilotEnv, FieldpilotVectorEnv

__all__ = ["FieldpilotEnv", "FieldpilotVectorEnv", "ENV_IDS"]

ENV_IDS = {
    "fieldpilot/Angular-v0": {"task": "angular"},
    "fieldpilot/Vertical-v0": {"task": "vertical"},
    "fieldpilot/Horizontal-v0": {"task": "horizontal"},
    "fieldpilot/Hover-v0": {"task": "hover"},
    "fieldpilot/Waypoint-v0": {"task": "waypoint"},
    "fieldpilot/Avoid-v0": {"task": "avoid"},
}

for _id, _kw in ENV_IDS.items():
    register(
        id=_id,
        entry_point="fieldpilot.envs:FieldpilotEnv",
        vector_entry_point="fieldpilot.envs:FieldpilotVectorEnv",
        kwargs=dict(_kw),
    )
