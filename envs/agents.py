"""Baseline agents of ``CVAEReloc-v0``: a random agent and an uncertainty-seeking (hill-climbing) agent.

Both follow Stable-Baselines3's ``predict`` signature, so an evaluation loop treats them and a trained
SB3 policy alike::

    agent = make_agent("uncertainty_seeking", env.action_space, seed=0)
    action, _ = agent.predict(obs)                                  # single env: obs of one camera
    actions, _ = agent.predict(batch_obs, episode_start=starts)     # vector env: (K, ...) observations

``episode_start`` (K,) bool marks the envs whose observation is the first of an episode: their
per-episode state is reset (SB3 passes the same flag to recurrent policies). A batch is recognised by
``obs["uncertainty"]`` of shape (K, 1) (a single camera's is (1,)).

| name | acts on | what it does |
|---|---|---|
| ``random`` | nothing | uniform actions (``Discrete``: each action equally likely; ``Box``: uniform in the box) |
| ``uncertainty_seeking`` | ``obs["uncertainty"]`` only (no ground truth) | keep an action while the uncertainty does not rise; when it rises, undo the action (its inverse), then pick a new random action |
| ``oracle`` (:class:`OracleAgent`) | the env's true camera poses (ground truth) | greedy on the distance to the mapped trajectory; on the map, walks along it |

The oracle is the task's ceiling, not a method: it reads the true poses from the env it is given
(``OracleAgent(env)``), so it is built from an env rather than from an action space.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from synth_scenes import distance_to_trajectory, pose_from_xyz_yaw_pitch

from .actions import DISCRETE_MOTIONS, CameraSteps, apply_motion

__all__ = [
    "RandomAgent",
    "UncertaintySeekingAgent",
    "OracleAgent",
    "steps_off_map",
    "AGENTS",
    "make_agent",
    "INVERSE_ACTION",
]

INVERSE_ACTION = np.array([int(np.flatnonzero((DISCRETE_MOTIONS == -m).all(1))[0]) for m in DISCRETE_MOTIONS])
"""(8,): the discrete action whose motion undoes action i (forward <-> backward, turn left <-> right, ...)."""


def _check_action_space(action_space: Any, owner: str) -> spaces.Space:
    ok = isinstance(action_space, spaces.Discrete) or (
        isinstance(action_space, spaces.Box) and len(action_space.shape) == 1
    )
    if not ok:
        raise ValueError(f"{owner} needs a Discrete or a 1-d Box action space, got {action_space!r}")
    return action_space


def _batch_size(obs: Mapping[str, np.ndarray]) -> tuple[int, bool]:
    """(K, batched) from ``obs["uncertainty"]``: (K, 1) for a batch, (1,) for one camera."""
    if not isinstance(obs, Mapping) or "uncertainty" not in obs:
        raise ValueError("obs must be a CVAEReloc-v0 observation dict with an 'uncertainty' entry")
    u = np.asarray(obs["uncertainty"])
    if u.shape == (1,):
        return 1, False
    if u.ndim == 2 and u.shape[1] == 1 and u.shape[0] >= 1:
        return u.shape[0], True
    raise ValueError(f"obs['uncertainty'] must have shape (1,) or (K, 1), got {u.shape}")


def _starts(episode_start: Any, k: int) -> np.ndarray:
    if episode_start is None:
        return np.zeros(k, dtype=bool)
    starts = np.asarray(episode_start, dtype=bool).reshape(-1)
    if starts.shape != (k,):
        raise ValueError(f"episode_start must have {k} entries (one per env), got shape {np.shape(episode_start)}")
    return starts


class RandomAgent:
    """Uniform random actions from ``action_space`` (the single env's), drawn with ``np.random.default_rng(seed)``."""

    def __init__(self, action_space: spaces.Space, seed: int | None = None) -> None:
        self.action_space = _check_action_space(action_space, "RandomAgent")
        self.rng = np.random.default_rng(seed)

    def sample(self, k: int) -> np.ndarray:
        """k random actions: (k,) for Discrete, (k, d) for a Box."""
        space = self.action_space
        if isinstance(space, spaces.Discrete):
            return int(space.start) + self.rng.integers(int(space.n), size=k)
        return self.rng.uniform(space.low, space.high, size=(k, *space.shape)).astype(space.dtype)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = False) -> tuple[Any, None]:
        """-> (actions (K,) or (K, d), None); one camera's observation gives one action."""
        k, batched = _batch_size(obs)
        _starts(episode_start, k)
        actions = self.sample(k)
        return (actions if batched else (int(actions[0]) if actions.ndim == 1 else actions[0])), None


class UncertaintySeekingAgent:
    """Hill climbing on the observed uncertainty (observation only, no ground truth), one state per env.

    Per env: keep the current action while ``uncertainty`` does not rise; when it rises, play the
    inverse action once (undo), then draw a new random action. ``Discrete(8)`` undoes with
    :data:`INVERSE_ACTION`, a ``Box`` with the negated motion. The state of env i is reset at its
    ``episode_start`` (and at the first call).
    """

    def __init__(self, action_space: spaces.Space, seed: int | None = None) -> None:
        space = _check_action_space(action_space, "UncertaintySeekingAgent")
        if isinstance(space, spaces.Discrete) and (int(space.n) != len(DISCRETE_MOTIONS) or int(space.start) != 0):
            raise ValueError(f"UncertaintySeekingAgent needs CVAEReloc-v0's Discrete(8) actions, got {space!r}")
        self.action_space = space
        self._random = RandomAgent(space, seed)
        self.action: np.ndarray | None = None  # (K,) or (K, d): the action each env keeps playing
        self.prev_u = np.zeros(0)  # (K,): the last uncertainty seen (nan: none yet)
        self.undone = np.zeros(0, dtype=bool)  # (K,): the last action played was an undo

    def _inverse(self, actions: np.ndarray) -> np.ndarray:
        return INVERSE_ACTION[actions] if isinstance(self.action_space, spaces.Discrete) else -actions

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = False) -> tuple[Any, None]:
        """-> (actions (K,) or (K, d), None); one camera's observation gives one action."""
        k, batched = _batch_size(obs)
        starts = _starts(episode_start, k)
        u = np.asarray(obs["uncertainty"], dtype=np.float64).reshape(k)
        if self.action is None or len(self.prev_u) != k:
            self.action, self.prev_u, self.undone = self._random.sample(k), np.full(k, np.nan), np.zeros(k, bool)
        elif starts.any():
            self.action[starts] = self._random.sample(int(starts.sum()))
            self.prev_u[starts], self.undone[starts] = np.nan, False
        redirect = self.undone.copy()  # the previous action was undone: pick a new direction
        if redirect.any():
            self.action[redirect] = self._random.sample(int(redirect.sum()))
        worse = ~redirect & ~np.isnan(self.prev_u) & (u > self.prev_u)  # got worse: undo it
        out = self.action.copy()
        out[worse] = self._inverse(self.action[worse])
        self.undone = worse
        self.prev_u = u.copy()
        if batched:
            return out, None
        return (int(out[0]) if out.ndim == 1 else out[0]), None


def steps_off_map(world_from_cam: np.ndarray, mapped: np.ndarray, steps: CameraSteps) -> np.ndarray:
    """Distance of poses (k, 4, 4) to the mapped poses (M, 4, 4) in steps: ``d_m / move_m + d_rad / turn_rad``
    (:func:`synth_scenes.distance_to_trajectory`). -> (k,); below 0.5 is within half a step of the map."""
    d_m, d_deg = distance_to_trajectory(world_from_cam, mapped)
    return d_m / steps.move_m + np.radians(d_deg) / steps.turn_rad


class OracleAgent:
    """Greedy on the ground-truth distance to the mapped trajectory: the task's ceiling (it cheats by design).

    ``env``: a ``CVAEReloc-v0`` env (single, any wrapper) or a :class:`~envs.vector.CVAERelocVectorEnv` with
    ``Discrete(8)`` actions; the oracle reads its cameras' true poses. Per camera and step, every action's
    next pose is simulated with the env's own motion model (:func:`envs.actions.apply_motion`, collisions
    included, no rendering) and scored by its distance to the map in steps: ``d_m / move_step +
    d_deg / turn_step_deg`` (:func:`synth_scenes.distance_to_trajectory`). The oracle plays the action that
    lowers that distance most. Where none lowers it, the camera is on the map: it walks along the map
    (forward, or backward after a collision or a step off the map of more than half a step), so the view
    changes until the estimate is confident and correct. Deterministic; ``seed`` is accepted for the
    :func:`make_agent` signature and unused.
    """

    def __init__(self, env: Any, seed: int | None = None) -> None:
        core = getattr(getattr(env, "unwrapped", env), "core", None)
        if core is None or not hasattr(core, "world_from_cam"):
            raise ValueError(f"OracleAgent needs a CVAEReloc-v0 env (single or vector), got {type(env).__name__}")
        if core.cfg.continuous:
            raise ValueError("OracleAgent needs the discrete env (continuous=False)")
        self.core = core
        self.direction = np.zeros(0, dtype=np.int64)  # (K,): the along-map action of each camera (0 fwd, 1 back)

    def _cost(self, world_from_cam: np.ndarray) -> np.ndarray:
        return steps_off_map(world_from_cam, self.core.mapped_reference, self.core.steps)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True) -> tuple[Any, None]:
        """-> (actions (K,), None) for the env's K cameras (one int for a single env)."""
        core = self.core
        k, batched = _batch_size(obs)
        if k != core.num_envs:
            raise ValueError(f"OracleAgent: obs has {k} cameras, its env {core.num_envs}")
        starts = _starts(episode_start, k)
        if len(self.direction) != k:
            self.direction = np.zeros(k, dtype=np.int64)
        self.direction[starts] = 0
        idx = np.arange(k)
        now = self._cost(core.world_from_cam(idx))  # (K,)
        A = len(DISCRETE_MOTIONS)
        pos, yaw, pitch = np.repeat(core.position, A, 0), np.repeat(core.yaw, A), np.repeat(core.pitch, A)
        motions = np.tile(DISCRETE_MOTIONS, (k, 1))
        pos, yaw, pitch, blocked = apply_motion(pos, yaw, pitch, motions, core.steps, core.scene.free_space_contains)
        roll = np.repeat(core.roll, A)
        poses = np.stack([pose_from_xyz_yaw_pitch(*pos[j], yaw[j], pitch[j], roll[j]) for j in range(k * A)])
        cost = self._cost(poses).reshape(k, A)
        blocked = blocked.reshape(k, A)
        best = cost.argmin(1)
        improves = cost[idx, best] < now - 1e-9
        along = self.direction.copy()
        off = blocked[idx, along] | (cost[idx, along] > now + 0.5)
        self.direction[off] = 1 - self.direction[off]
        along = np.where(off, self.direction, along)
        actions = np.where(improves, best, along).astype(np.int64)
        return (actions if batched else int(actions[0])), None


AGENTS: dict[str, Callable[..., Any]] = {"random": RandomAgent, "uncertainty_seeking": UncertaintySeekingAgent}
"""The baseline agents by name: ``AGENTS[name](action_space, seed=...)`` (the oracle: :class:`OracleAgent`)."""


def make_agent(name: str, action_space: spaces.Space, seed: int | None = None):
    """The baseline agent ``name`` of :data:`AGENTS`; ``ValueError`` listing the names otherwise."""
    try:
        cls = AGENTS[name]
    except (KeyError, TypeError):
        raise ValueError(f"agent must be one of {sorted(AGENTS)}, got {name!r}") from None
    return cls(action_space, seed=seed)
