"""Agents of ``CVAEReloc-v0`` on the same seeded OOD starts: episode records, success rates, bootstrap intervals.

    venv = CVAERelocVectorEnv(16, max_episode_steps=50)
    records = evaluate_on_starts(agent, venv, families=("yaw", "lateral"), episodes=32, seed=10_000, name="random")
    table = summarize_episodes(records)                # per agent and family: success rate with a 95 % interval

Start ``j`` of family ``f`` (the ``i``-th of ``families``) is ``reset(seed=seed + FAMILY_SEED_STRIDE * i + j,
options={"ood_family": f})``: a random non-zero level of the scene's levels of ``f``, a random pose of the
test path, the CVAE's random draws, all from that seed. Every agent evaluated with the same ``seed``
starts from the same poses with the same first observation. An episode ends at its first success (so
that agents trained without termination, ``reward="uncertainty"``, are scored alike), at termination or
at the env's time limit. :class:`EpisodeTracker` keeps the same statistics during training (learning
curves from the per-step infos).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np
from gymnasium.vector import AutoresetMode

from .vector import CVAERelocVectorEnv

logger = logging.getLogger(__name__)

__all__ = [
    "FAMILY_SEED_STRIDE",
    "Policy",
    "EpisodeRecord",
    "EpisodeTracker",
    "start_seed",
    "evaluate_on_starts",
    "bootstrap_interval",
    "episode_stats",
    "paired_difference_interval",
    "summarize_episodes",
]

FAMILY_SEED_STRIDE = 100_000
"""Seeds of family i's starts begin at ``seed + FAMILY_SEED_STRIDE * i`` (at most this many starts per family)."""


class Policy(Protocol):
    """What :func:`evaluate_on_starts` calls: SB3's ``predict`` (an SB3 model, :mod:`envs.agents`)."""

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False) -> tuple[Any, Any]: ...


@dataclass(frozen=True)
class EpisodeRecord:
    """One episode: its start (index, reset seed, the first observation's uncertainty and the start's distance
    to the mapped trajectory), return (the env's reward), length, whether it reached success, final state."""

    agent: str
    family: str
    start: int
    seed: int
    start_uncertainty: float
    start_distance_to_map_m: float
    start_distance_to_map_deg: float
    episode_return: float
    length: int
    success: bool
    final_uncertainty: float
    final_t_err_m: float
    final_r_err_deg: float
    final_distance_to_map_m: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class EpisodeTracker:
    """Running return, length and success of ``num_envs`` envs; :meth:`update` after each step gives the
    statistics of the episodes that ended in it (success = reached at any step of the episode)."""

    def __init__(self, num_envs: int) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self.returns = np.zeros(self.num_envs)
        self.lengths = np.zeros(self.num_envs, dtype=np.int64)
        self.succeeded = np.zeros(self.num_envs, dtype=bool)

    def update(self, rewards, dones, infos: Mapping[str, Any]) -> list[dict[str, float]]:
        """``rewards`` (K,), ``dones`` (K,) of one step; ``infos``: (K,) arrays ``success``, ``uncertainty``,
        ``t_err_m``, ``r_err_deg``, ``distance_to_map_m`` of that step (the final step's for ended envs).
        -> one dict per ended env: ``env``, ``episode_return``, ``length``, ``success``, ``final_*``."""
        K = self.num_envs
        rewards = np.asarray(rewards, dtype=np.float64).reshape(-1)
        dones = np.asarray(dones, dtype=bool).reshape(-1)
        if rewards.shape != (K,) or dones.shape != (K,):
            raise ValueError(f"rewards and dones must have shape ({K},), got {rewards.shape} and {dones.shape}")
        keys = ("success", "uncertainty", "t_err_m", "r_err_deg", "distance_to_map_m")
        missing = [k for k in keys if k not in infos]
        if missing:
            raise ValueError(f"infos lack {missing}; CVAEReloc-v0 reports {list(keys)}")
        step = {k: np.asarray(infos[k]).reshape(-1) for k in keys}
        self.returns += rewards
        self.lengths += 1
        self.succeeded |= step["success"].astype(bool)
        ended = []
        for i in np.flatnonzero(dones):
            ended.append(
                {
                    "env": int(i),
                    "episode_return": float(self.returns[i]),
                    "length": int(self.lengths[i]),
                    "success": bool(self.succeeded[i]),
                    "final_uncertainty": float(step["uncertainty"][i]),
                    "final_t_err_m": float(step["t_err_m"][i]),
                    "final_r_err_deg": float(step["r_err_deg"][i]),
                    "final_distance_to_map_m": float(step["distance_to_map_m"][i]),
                }
            )
        self.returns[dones], self.lengths[dones], self.succeeded[dones] = 0.0, 0, False
        return ended


def start_seed(seed: int, family_index: int, start: int) -> int:
    """The reset seed of start ``start`` of the ``family_index``-th family."""
    if not 0 <= start < FAMILY_SEED_STRIDE:
        raise ValueError(f"start must be in [0, {FAMILY_SEED_STRIDE}), got {start}")
    return int(seed) + FAMILY_SEED_STRIDE * int(family_index) + int(start)


def evaluate_on_starts(
    policy: Policy,
    venv: CVAERelocVectorEnv,
    families: Sequence[str],
    episodes: int,
    *,
    seed: int = 10_000,
    name: str = "agent",
    deterministic: bool = True,
    progress: Any = None,
) -> list[EpisodeRecord]:
    """Run ``policy`` for ``episodes`` seeded starts of each family (see the module docstring).

    ``venv``: a :class:`~envs.vector.CVAERelocVectorEnv` with a time limit (``max_episode_steps``) and
    ``NEXT_STEP`` autoreset; its K cameras run K starts at once (the last batch of a family is padded
    with further seeds whose episodes are dropped). ``progress``: an object with ``update(n)`` (tqdm),
    advanced by one per finished episode. -> ``len(families) * episodes`` records.
    """
    if not isinstance(venv, CVAERelocVectorEnv):
        raise ValueError(f"venv must be a CVAERelocVectorEnv, got {type(venv).__name__}")
    if venv.max_episode_steps is None:
        raise ValueError("venv needs a time limit (max_episode_steps) for evaluation episodes to end")
    if venv.autoreset_mode != AutoresetMode.NEXT_STEP:
        raise ValueError(f"venv must use autoreset_mode=NEXT_STEP, got {venv.autoreset_mode!r}")
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    families = list(families)
    if not families:
        raise ValueError("families must name at least one OOD family")
    K = venv.num_envs
    records: list[EpisodeRecord] = []
    for fi, family in enumerate(families):
        for offset in range(0, episodes, K):
            starts = np.arange(offset, offset + K)
            seeds = [start_seed(seed, fi, int(j)) for j in starts]
            obs, reset_info = venv.reset(seed=seeds, options={"ood_family": family})
            tracker = EpisodeTracker(K)
            active = starts < episodes
            episode_start = np.ones(K, dtype=bool)
            while active.any():
                actions, _ = policy.predict(obs, episode_start=episode_start, deterministic=deterministic)
                obs, rewards, terminated, truncated, infos = venv.step(actions)
                episode_start[:] = False
                done = terminated | truncated | np.asarray(infos["success"], dtype=bool)
                for ep in tracker.update(rewards, done & active, infos):
                    i = ep.pop("env")
                    start = {
                        "start_uncertainty": float(reset_info["uncertainty"][i]),
                        "start_distance_to_map_m": float(reset_info["distance_to_map_m"][i]),
                        "start_distance_to_map_deg": float(reset_info["distance_to_map_deg"][i]),
                    }
                    records.append(
                        EpisodeRecord(agent=name, family=family, start=int(starts[i]), seed=seeds[i], **start, **ep)
                    )
                    if progress is not None:
                        progress.update(1)
                active &= ~done
    records.sort(key=lambda r: (families.index(r.family), r.start))
    return records


def bootstrap_interval(
    values: Iterable[float], *, level: float = 0.95, n_resamples: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``values`` (n,): resample with replacement ``n_resamples``
    times with ``np.random.default_rng(seed)``. -> (low, high); (nan, nan) for no values."""
    x = np.asarray(list(values), dtype=np.float64)
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    if x.size == 0:
        return math.nan, math.nan
    means = np.random.default_rng(seed).choice(x, size=(n_resamples, x.size), replace=True).mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def paired_difference_interval(
    a: Sequence[float], b: Sequence[float], *, level: float = 0.95, n_resamples: int = 2000, seed: int = 0
) -> tuple[float, float, float]:
    """Mean of ``a - b`` over paired entries (the same starts) and its percentile bootstrap interval
    (resampling the pairs). -> (difference, low, high)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"a and b must be 1-d arrays of the same length (paired), got {a.shape} and {b.shape}")
    d = a - b
    lo, hi = bootstrap_interval(d, level=level, n_resamples=n_resamples, seed=seed)
    return (float(d.mean()) if d.size else math.nan), lo, hi


def episode_stats(records: Sequence[EpisodeRecord]) -> dict[str, float]:
    """Mean return and length, median final uncertainty and errors of ``records`` (at least one)."""
    return {
        "mean_return": float(np.mean([r.episode_return for r in records])),
        "mean_length": float(np.mean([r.length for r in records])),
        "final_uncertainty_median": float(np.median([r.final_uncertainty for r in records])),
        "final_t_err_m_median": float(np.median([r.final_t_err_m for r in records])),
        "final_r_err_deg_median": float(np.median([r.final_r_err_deg for r in records])),
    }


def summarize_episodes(
    records: Iterable[EpisodeRecord], *, level: float = 0.95, n_resamples: int = 2000, seed: int = 0
) -> list[dict[str, Any]]:
    """Per agent and family (plus family ``"all"`` per agent): ``n``, ``success_rate`` with its bootstrap
    interval ``success_low`` / ``success_high``, mean return and length, median final uncertainty (robust to
    its clip at 1e5 nats on views without structure) and translation / rotation error. Rows in the order agents and families first appear."""
    records = list(records)
    agents = list(dict.fromkeys(r.agent for r in records))
    families = list(dict.fromkeys(r.family for r in records))
    rows = []
    for agent in agents:
        for family in [*families, "all"]:
            sel = [r for r in records if r.agent == agent and (family == "all" or r.family == family)]
            if not sel:
                continue
            success = [float(r.success) for r in sel]
            lo, hi = bootstrap_interval(success, level=level, n_resamples=n_resamples, seed=seed)
            rows.append(
                {
                    "agent": agent,
                    "family": family,
                    "n": len(sel),
                    "success_rate": float(np.mean(success)),
                    "success_low": lo,
                    "success_high": hi,
                    **episode_stats(sel),
                }
            )
    return rows
