"""PPO on CVAEReloc-v0 against the random, the uncertainty-seeking and the oracle agents, with learning curves.

    python examples/train_agent.py [--steps 40000] [--num-envs 16] [--seeds 0 1 2] [--rewards confident]
        [--train-families lateral yaw pitch] [--eval-families lateral yaw pitch]
        [--eval-episodes 32] [--max-episode-steps 50] [--out outputs/agents]

1. Training: for every reward of ``--rewards`` and seed of ``--seeds``, Stable-Baselines3 PPO
   (``MultiInputPolicy`` with :class:`envs.sb3.CVAERelocExtractor`) on the batched vector env
   (``envs.sb3.make_sb3_vec_env``: ``--num-envs`` cameras in one process, one backbone batch per step),
   episodes from OOD starts of ``--train-families``, ``--steps`` env steps (0: no training, the
   baselines only). Every rollout adds a point to the learning curve: mean return, success rate
   (success reached at any step), median final uncertainty and final error of the episodes that ended
   in it; the baselines' evaluation success rates are drawn on it as lines.
2. Evaluation: each trained policy (deterministic), the random agent, the uncertainty-seeking agent and
   the oracle (:mod:`envs.agents`; the oracle is greedy on the true distance to the map: the task's
   ceiling) on the same seeded OOD starts (:func:`envs.evaluation.evaluate_on_starts`:
   ``--eval-episodes`` per family of ``--eval-families``, seeds from ``--eval-seed``, not training's; an
   episode ends at its first success or after ``--max-episode-steps``): success rate with a 95 %
   bootstrap interval over the starts, median final uncertainty and error; per reward, the seeds pooled
   (per-start means) and the paired difference to each baseline. Success is the env's: the medoid within
   the checkpoint's own mapped accuracy (:attr:`envs.core.RelocCore.success_thresholds`) and the raw
   uncertainty below the mapped 90th percentile; the resolved thresholds are written beside the figures.
3. Writes ``learning_curve.{csv,png}``, ``evaluation.{json,md}``, ``evaluation_episodes.csv`` and
   ``policies/ppo_<reward>_s<seed>.zip`` under ``--out``; ``evaluation.json`` also holds the training's
   env-steps/s per seed.

Rewards (``envs.rewards``): ``confident`` (default) = 0.1 * clip(U_prev - U, -10, 10) - 0.01, plus 1 and
the end of the episode once the raw uncertainty is below the mapped 90th percentile, uses no ground truth;
``uncertainty`` is the same without the bonus and never terminates; ``confident_correct`` gives the
bonus and the end on success (ground truth).
"""

from __future__ import annotations

import argparse
import csv
import io
import logging
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from tqdm import tqdm

from envs.agents import OracleAgent, make_agent
from envs.evaluation import (
    EpisodeRecord,
    EpisodeTracker,
    bootstrap_interval,
    episode_stats,
    evaluate_on_starts,
    paired_difference_interval,
    summarize_episodes,
)
from envs.observation import UNCERTAINTY_BOUNDS
from envs.rewards import REWARDS
from envs.sb3 import CVAERelocExtractor, make_sb3_vec_env
from envs.starts import DEFAULT_START_FAMILIES, check_start_families
from envs.vector import CVAERelocVectorEnv
from reloc.io import atomic_path, atomic_write_json, atomic_write_text
from reloc.runtime import set_threads

logger = logging.getLogger("train_agent")

BASELINES = ("random", "uncertainty_seeking", "oracle")
"""The agents every PPO policy is compared with; ``oracle`` (greedy on the true distance to the map) is the
task's ceiling."""
U_CLIP = UNCERTAINTY_BOUNDS[1]  # the observed uncertainty's upper bound: a non-finite score
CURVE_FIELDS = (
    "reward",
    "seed",
    "env_steps",
    "episodes",
    "mean_return",
    "success_rate",
    "final_uncertainty_median",
    "final_uncertainty_clipped_rate",
    "final_t_err_m_median",
    "final_r_err_deg_median",
)


def _positive_int(name: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise ValueError(f"{name} must be a positive integer, got {v!r}")
    return int(v)


@dataclass(frozen=True)
class TrainAgentConfig:
    """Options of :func:`main` (see the module docstring); checked in ``__post_init__``."""

    out: str = "outputs/agents"
    steps: int = 40_000
    num_envs: int = 16
    seeds: tuple[int, ...] = (0, 1, 2)
    rewards: tuple[str, ...] = ("confident",)
    train_families: tuple[str, ...] = DEFAULT_START_FAMILIES
    eval_families: tuple[str, ...] = DEFAULT_START_FAMILIES
    eval_episodes: int = 32
    eval_seed: int = 10_000
    max_episode_steps: int = 50
    n_samples: int = 16
    m_samples: int = 16
    checkpoint: str | None = None
    n_steps: int = 64
    batch_size: int = 256
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.95
    ent_coef: float = 0.01
    net_arch: tuple[int, ...] = (128, 128)
    deterministic: bool = True
    threads: int = 1
    progress: bool = True
    observe_change: bool = False
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        s = object.__setattr__
        if isinstance(self.steps, bool) or not isinstance(self.steps, (int, np.integer)) or self.steps < 0:
            raise ValueError(
                f"steps must be a non-negative integer (0: evaluate the baselines only), got {self.steps!r}"
            )
        s(self, "steps", int(self.steps))
        for name in ("num_envs", "eval_episodes", "max_episode_steps", "n_samples", "m_samples"):
            s(self, name, _positive_int(name, getattr(self, name)))
        for name in ("n_steps", "batch_size", "n_epochs", "threads"):
            s(self, name, _positive_int(name, getattr(self, name)))
        seeds = tuple(self.seeds)
        if not seeds or len(set(seeds)) != len(seeds) or not all(isinstance(x, int) and x >= 0 for x in seeds):
            raise ValueError(f"seeds must be distinct non-negative integers, got {self.seeds!r}")
        s(self, "seeds", seeds)
        rewards = tuple(self.rewards)
        if not rewards or len(set(rewards)) != len(rewards) or any(r not in REWARDS for r in rewards):
            raise ValueError(f"rewards must be distinct names of {sorted(REWARDS)}, got {self.rewards!r}")
        s(self, "rewards", rewards)
        s(self, "train_families", check_start_families(self.train_families))
        s(self, "eval_families", check_start_families(self.eval_families))
        if not 0 < self.gamma <= 1 or not self.learning_rate > 0 or self.ent_coef < 0:
            raise ValueError(
                "gamma must be in (0, 1], learning_rate > 0 and ent_coef >= 0, "
                f"got {self.gamma}, {self.learning_rate}, {self.ent_coef}"
            )
        s(self, "net_arch", tuple(_positive_int("net_arch", w) for w in self.net_arch))
        if (self.n_steps * self.num_envs) % self.batch_size:
            raise ValueError(
                f"batch_size must divide n_steps * num_envs = {self.n_steps * self.num_envs}, got {self.batch_size}"
            )

    def env_arguments(self) -> dict[str, Any]:
        """Env keyword arguments shared by training and evaluation."""
        kw = {"n_samples": self.n_samples, "m_samples": self.m_samples, **self.env_kwargs}
        if self.observe_change:
            kw["observe_change"] = True
        if self.checkpoint is not None:
            kw["checkpoint"] = self.checkpoint
        return kw


class CurveCallback(BaseCallback):
    """Learning curve from the training env's per-step infos: one row per rollout (env steps so far,
    the episodes that ended during it); a tqdm bar over env steps."""

    def __init__(self, reward: str, seed: int, total: int, progress: bool) -> None:
        super().__init__()
        self.reward, self.seed = reward, seed
        self.rows: list[dict[str, Any]] = []
        self._ended: list[dict[str, float]] = []
        self._tracker: EpisodeTracker | None = None
        self._bar = tqdm(total=total, desc=f"PPO {reward} seed {seed}", unit="step", disable=not progress)

    def _on_step(self) -> bool:
        infos = self.locals["infos"]
        if self._tracker is None:
            self._tracker = EpisodeTracker(len(infos))
        keys = ("success", "uncertainty", "t_err_m", "r_err_deg", "distance_to_map_m")
        step = {k: np.array([info[k] for info in infos]) for k in keys}
        self._ended += self._tracker.update(self.locals["rewards"], self.locals["dones"], step)
        self._bar.update(len(infos))
        return True

    def _on_rollout_end(self) -> None:
        ended, self._ended = self._ended, []
        row = {"reward": self.reward, "seed": self.seed, "env_steps": int(self.num_timesteps), "episodes": len(ended)}
        if ended:
            row.update(
                mean_return=float(np.mean([e["episode_return"] for e in ended])),
                success_rate=float(np.mean([e["success"] for e in ended])),
                final_uncertainty_median=float(np.median([e["final_uncertainty"] for e in ended])),
                final_uncertainty_clipped_rate=float(np.mean([e["final_uncertainty"] >= U_CLIP for e in ended])),
                final_t_err_m_median=float(np.median([e["final_t_err_m"] for e in ended])),
                final_r_err_deg_median=float(np.median([e["final_r_err_deg"] for e in ended])),
            )
        else:
            row.update({k: float("nan") for k in CURVE_FIELDS[4:]})
        self.rows.append(row)
        logger.debug("%s", row)

    def _on_training_end(self) -> None:
        self._bar.close()


def train_policy(cfg: TrainAgentConfig, reward: str, seed: int, out: Path) -> tuple[PPO, list[dict[str, Any]]]:
    """Train one PPO policy; save it to ``out/policies/ppo_<reward>_s<seed>.zip``. -> (model, curve rows)."""
    venv = make_sb3_vec_env(  # the env's own observations: CVAERelocExtractor brings them to order one
        cfg.num_envs,
        bounded=False,
        max_episode_steps=cfg.max_episode_steps,
        reward=reward,
        start="ood",
        start_families=cfg.train_families,
        **cfg.env_arguments(),
    )
    venv.seed(seed)
    model = PPO(
        "MultiInputPolicy",
        venv,
        n_steps=cfg.n_steps,
        batch_size=cfg.batch_size,
        n_epochs=cfg.n_epochs,
        learning_rate=cfg.learning_rate,
        gamma=cfg.gamma,
        ent_coef=cfg.ent_coef,
        policy_kwargs={"features_extractor_class": CVAERelocExtractor, "net_arch": list(cfg.net_arch)},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    callback = CurveCallback(reward, seed, cfg.steps, cfg.progress)
    t0 = time.perf_counter()
    model.learn(total_timesteps=cfg.steps, callback=callback)
    logger.info("PPO %s seed %d: %d env steps in %.0f s", reward, seed, model.num_timesteps, time.perf_counter() - t0)
    with atomic_path(out / "policies" / f"ppo_{reward}_s{seed}.zip") as tmp:
        model.save(tmp)
    venv.close()
    return model, callback.rows


def _pooled_row(records: Sequence[EpisodeRecord], agent: str, family: str) -> dict[str, Any]:
    """Seeds pooled: the per-start mean success over seeds, bootstrapped over starts."""
    by_start: dict[tuple[str, int], list[EpisodeRecord]] = {}
    for r in records:
        by_start.setdefault((r.family, r.start), []).append(r)
    per_start = [np.mean([r.success for r in rs]) for rs in by_start.values()]
    lo, hi = bootstrap_interval(per_start)
    return {
        "agent": agent,
        "family": family,
        "n": len(records),
        "starts": len(per_start),
        "success_rate": float(np.mean(per_start)),
        "success_low": lo,
        "success_high": hi,
        **episode_stats(records),
    }


def _success_by_start(records: Sequence[EpisodeRecord], agents: Sequence[str], family: str) -> np.ndarray:
    """(starts,) mean success over ``agents`` (e.g. the seeds of one reward) per start of ``family``."""
    sel = [r for r in records if r.agent in agents and (family == "all" or r.family == family)]
    keys = sorted({(r.family, r.start) for r in sel})
    return np.array([np.mean([r.success for r in sel if (r.family, r.start) == k]) for k in keys])


def evaluate(cfg: TrainAgentConfig, policies: dict[str, PPO]) -> tuple[list[EpisodeRecord], dict[str, float]]:
    """Every policy and baseline on the same seeded starts. -> (the episode records, the task's success
    criterion as the env resolved it: thresholds in m and deg, the confident raw uncertainty)."""
    venv = CVAERelocVectorEnv(
        cfg.num_envs, max_episode_steps=cfg.max_episode_steps, reward="confident_correct", **cfg.env_arguments()
    )
    t_m, r_deg = venv.core.success_thresholds
    task = {
        "success_t_m": t_m,
        "success_r_deg": r_deg,
        "confident_uncertainty": venv.core.confident_uncertainty,
        "success_quantile": venv.config.success_quantile,
    }
    agents: dict[str, Any] = dict(policies)
    for name in BASELINES:
        if name == "oracle":
            agents[name] = OracleAgent(venv)
        else:
            agents[name] = make_agent(name, venv.single_action_space, seed=cfg.eval_seed)
    total = len(agents) * len(cfg.eval_families) * cfg.eval_episodes
    records: list[EpisodeRecord] = []
    with tqdm(total=total, desc="evaluation", unit="episode", disable=not cfg.progress) as bar:
        for name, agent in agents.items():
            t0 = time.perf_counter()
            records += evaluate_on_starts(
                agent,
                venv,
                cfg.eval_families,
                cfg.eval_episodes,
                seed=cfg.eval_seed,
                name=name,
                deterministic=cfg.deterministic,
                progress=bar,
            )
            logger.info("evaluated %s in %.0f s", name, time.perf_counter() - t0)
    venv.close()
    return records, task


def summarize(cfg: TrainAgentConfig, records: Sequence[EpisodeRecord]) -> dict[str, Any]:
    """Per agent and family, the seeds of each reward pooled, and PPO minus each baseline (paired by start)."""
    rows = summarize_episodes(records)
    pooled, differences = [], []
    for reward in cfg.rewards if cfg.steps else ():
        names = [f"ppo_{reward}_s{seed}" for seed in cfg.seeds]
        for family in [*cfg.eval_families, "all"]:
            sel = [r for r in records if r.agent in names and family in ("all", r.family)]
            pooled.append(_pooled_row(sel, f"ppo_{reward} (seeds pooled)", family))
            ppo = _success_by_start(records, names, family)
            for base in BASELINES:
                d, lo, hi = paired_difference_interval(ppo, _success_by_start(records, [base], family))
                differences.append(
                    {
                        "agent": f"ppo_{reward}",
                        "baseline": base,
                        "family": family,
                        "difference": d,
                        "low": lo,
                        "high": hi,
                    }
                )
    return {"per_agent": rows, "pooled": pooled, "paired_differences": differences}


def write_curve(
    path_csv: Path, path_png: Path, rows: list[dict[str, Any]], baselines: dict[str, float] | None = None
) -> None:
    """The learning curve as CSV and PNG; ``baselines`` (agent -> success rate over all evaluation starts)
    are drawn as horizontal lines on the success panel."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(CURVE_FIELDS), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    atomic_write_text(path_csv, buf.getvalue())
    panels = (
        ("mean_return", "mean return", "linear"),
        ("success_rate", "success rate (any step)", "linear"),
        ("final_uncertainty_median", "final uncertainty, median (nats)", "symlog"),
        (
            "final_uncertainty_clipped_rate",
            "episodes ending at the upper bound: a non-finite score (fraction)",
            "linear",
        ),
        ("final_t_err_m_median", "final translation error, median (m)", "log"),
    )
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.6))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    rewards = list(dict.fromkeys(r["reward"] for r in rows))
    for ax, (key, label, scale) in zip(axes, panels):
        for reward in rewards:
            color = colors[rewards.index(reward) % len(colors)]
            seeds = list(dict.fromkeys(r["seed"] for r in rows if r["reward"] == reward))
            curves = []
            for seed in seeds:
                sel = [r for r in rows if r["reward"] == reward and r["seed"] == seed]
                x = np.array([r["env_steps"] for r in sel])
                y = np.array([r[key] for r in sel], dtype=float)
                ax.plot(x, y, color=color, alpha=0.3, lw=0.8)
                curves.append((x, y))
            n = min(len(x) for x, _ in curves)
            mean = np.nanmean([y[:n] for _, y in curves], axis=0)
            ax.plot(curves[0][0][:n], mean, color=color, lw=2, label=f"{reward} (mean of {len(seeds)} seeds)")
        if key == "success_rate":
            for j, (name, rate) in enumerate((baselines or {}).items()):
                ax.axhline(rate, color="k", ls=("--", ":", "-.")[j % 3], lw=1, label=f"{name} (evaluation)")
        ax.set_xlabel("env steps")
        ax.set_ylabel(label)
        ax.set_yscale(scale)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[1].legend(fontsize=7)
    fig.suptitle("PPO on CVAEReloc-v0: episodes ended in each rollout (per reward and seed)")
    fig.tight_layout()
    with atomic_path(path_png) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def _interval(row: dict[str, Any]) -> str:
    return f"{row['success_rate']:.2f} [{row['success_low']:.2f}, {row['success_high']:.2f}]"


def evaluation_markdown(cfg: TrainAgentConfig, summary: dict[str, Any], task: dict[str, float], command: str) -> str:
    lines = [
        "# PPO vs baselines on CVAEReloc-v0: same seeded OOD starts",
        "",
        f"`{command}`",
        "",
        f"{cfg.eval_episodes} starts per family (seed {cfg.eval_seed}), episodes end at the first success or after "
        f"{cfg.max_episode_steps} steps; success = medoid within {task['success_t_m']:.2f} m / "
        f"{task['success_r_deg']:.1f} deg (the {task['success_quantile']:.0%} quantile of the checkpoint's own errors "
        f"on mapped views, unless set) and raw uncertainty below {task['confident_uncertainty']:.3g} (the mapped 90th "
        "percentile). Success rate [95 % bootstrap interval over starts]; median final uncertainty U (symlog of the "
        f"raw) and translation error (m). PPO {'deterministic (argmax)' if cfg.deterministic else 'stochastic'}; "
        "oracle = greedy on the true distance to the map (the ceiling).",
        "",
    ]
    families = [*cfg.eval_families, "all"]
    lines += ["| agent | " + " | ".join(families) + " |", "|---" * (len(families) + 1) + "|"]
    rows = summary["per_agent"] + summary["pooled"]
    agents = list(dict.fromkeys(r["agent"] for r in rows))
    for agent in agents:
        cells = {r["family"]: r for r in rows if r["agent"] == agent}
        lines.append(f"| {agent} | " + " | ".join(_interval(cells[f]) if f in cells else "" for f in families) + " |")
    lines += ["", "Median final uncertainty / translation error (m):", ""]
    lines += ["| agent | " + " | ".join(families) + " |", "|---" * (len(families) + 1) + "|"]
    for agent in agents:
        cells = {r["family"]: r for r in rows if r["agent"] == agent}
        lines.append(
            f"| {agent} | "
            + " | ".join(
                f"{cells[f]['final_uncertainty_median']:.3g} / {cells[f]['final_t_err_m_median']:.3g}"
                if f in cells
                else ""
                for f in families
            )
            + " |"
        )
    lines += [
        "",
        "Paired difference in success rate, PPO (seeds averaged per start) minus baseline [95 % interval]:",
        "",
    ]
    lines += ["| PPO | baseline | " + " | ".join(families) + " |", "|---" * (len(families) + 2) + "|"]
    diffs = summary["paired_differences"]
    for key in dict.fromkeys((d["agent"], d["baseline"]) for d in diffs):
        cells = {d["family"]: d for d in diffs if (d["agent"], d["baseline"]) == key}
        lines.append(
            f"| {key[0]} | {key[1]} | "
            + " | ".join(
                f"{cells[f]['difference']:+.2f} [{cells[f]['low']:+.2f}, {cells[f]['high']:+.2f}]" for f in families
            )
            + " |"
        )
    return "\n".join(lines) + "\n"


EPISODE_FIELDS = tuple(EpisodeRecord.__dataclass_fields__)


def write_evaluation(
    out: Path,
    cfg: TrainAgentConfig,
    records: Sequence[EpisodeRecord],
    timings: dict[str, float],
    command: str,
    task: dict[str, float],
    throughput: dict[str, float] | None = None,
) -> str:
    """``evaluation.json`` (config, seconds, summary), ``evaluation_episodes.csv`` (one row per episode) and
    ``evaluation.md`` under ``out``. -> the Markdown."""
    summary = summarize(cfg, records)
    atomic_write_json(
        out / "evaluation.json",
        {
            "command": command,
            "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()},
            "seconds": {k: round(v, 1) for k, v in timings.items()},
            "train_env_steps_per_s": throughput or {},
            "task": task,
            **summary,
        },
    )
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(EPISODE_FIELDS), lineterminator="\n")
    writer.writeheader()
    for r in records:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.to_dict().items()})
    atomic_write_text(out / "evaluation_episodes.csv", buf.getvalue())
    md = evaluation_markdown(cfg, summary, task, command)
    atomic_write_text(out / "evaluation.md", md)
    return md


def main(cfg: TrainAgentConfig, command: str = "python examples/train_agent.py") -> Path:
    plt.switch_backend("Agg")
    set_threads(cfg.threads)  # 1 on a shared CPU (envs/README.md, "Threads")
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    policies: dict[str, PPO] = {}
    curve: list[dict[str, Any]] = []
    timings: dict[str, float] = {}
    throughput: dict[str, float] = {}
    for reward in cfg.rewards if cfg.steps else ():
        for seed in cfg.seeds:
            t = time.perf_counter()
            model, rows = train_policy(cfg, reward, seed, out)
            name = f"ppo_{reward}_s{seed}"
            timings[f"train {name}"] = time.perf_counter() - t
            throughput[name] = model.num_timesteps / timings[f"train {name}"]
            policies[name] = model
            curve += rows
            write_curve(out / "learning_curve.csv", out / "learning_curve.png", curve)
    t = time.perf_counter()
    records, task = evaluate(cfg, policies)
    timings["evaluation"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0
    md = write_evaluation(out, cfg, records, timings, command, task, throughput)
    if curve:
        rates = {r["agent"]: r["success_rate"] for r in summarize_episodes(records) if r["family"] == "all"}
        write_curve(out / "learning_curve.csv", out / "learning_curve.png", curve, {b: rates[b] for b in BASELINES})
    print(md)
    logger.info("done in %.0f s -> %s", timings["total"], out)
    return out


def parse_args(argv: Sequence[str] | None = None) -> TrainAgentConfig:
    d = TrainAgentConfig()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=d.out)
    p.add_argument("--steps", type=int, default=d.steps, help="env steps per training run (0: baselines only)")
    p.add_argument("--num-envs", type=int, default=d.num_envs)
    p.add_argument("--seeds", type=int, nargs="+", default=list(d.seeds))
    p.add_argument("--rewards", nargs="+", default=list(d.rewards), choices=sorted(REWARDS))
    p.add_argument("--train-families", nargs="+", default=list(d.train_families))
    p.add_argument("--eval-families", nargs="+", default=list(d.eval_families))
    p.add_argument("--eval-episodes", type=int, default=d.eval_episodes, help="starts per family")
    p.add_argument("--eval-seed", type=int, default=d.eval_seed)
    p.add_argument("--max-episode-steps", type=int, default=d.max_episode_steps)
    p.add_argument("--n-samples", type=int, default=d.n_samples)
    p.add_argument("--m-samples", type=int, default=d.m_samples)
    p.add_argument("--checkpoint", default=None, help="CVAE checkpoint (default: the bundled model)")
    p.add_argument("--n-steps", type=int, default=d.n_steps, help="PPO rollout length per env")
    p.add_argument("--batch-size", type=int, default=d.batch_size)
    p.add_argument("--n-epochs", type=int, default=d.n_epochs)
    p.add_argument("--learning-rate", type=float, default=d.learning_rate)
    p.add_argument("--stochastic", action="store_true", help="evaluate PPO with sampled actions (default: argmax)")
    p.add_argument(
        "--observe-change",
        action="store_true",
        help="the policy also observes U_t - U_(t-1) (the env's observe_change=True): what the hill climber compares",
    )
    p.add_argument("--threads", type=int, default=d.threads)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("-v", "--verbose", action="store_true")
    a = p.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if a.verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s"
    )
    return TrainAgentConfig(
        out=a.out,
        steps=a.steps,
        num_envs=a.num_envs,
        seeds=tuple(a.seeds),
        rewards=tuple(a.rewards),
        train_families=tuple(a.train_families),
        eval_families=tuple(a.eval_families),
        eval_episodes=a.eval_episodes,
        eval_seed=a.eval_seed,
        max_episode_steps=a.max_episode_steps,
        n_samples=a.n_samples,
        m_samples=a.m_samples,
        checkpoint=a.checkpoint,
        n_steps=a.n_steps,
        batch_size=a.batch_size,
        n_epochs=a.n_epochs,
        learning_rate=a.learning_rate,
        deterministic=not a.stochastic,
        observe_change=a.observe_change,
        threads=a.threads,
        progress=not a.no_progress,
    )


if __name__ == "__main__":
    main(parse_args(), command="python " + shlex.join(sys.argv))
