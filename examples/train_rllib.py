"""PPO on CVAEReloc-v0 with RLlib (N env runners), and the same task with Stable-Baselines3 for comparison.

    python examples/train_rllib.py [--env-runners 2] [--iterations 3] [--batch 512] [--out outputs/rllib]
        [--framework rllib sb3] [--max-episode-steps 50] [--n-samples 16] [--m-samples 16]

RLlib (``envs.rllib.register_rllib_env``: the env in Ray's registry): a local Ray instance, PPO with
``--env-runners`` env runners of one env each (one torch thread each), ``--batch`` env steps per
iteration, ``FlattenObservations`` in the env-to-module connector, a [128, 128] MLP.
SB3: the batched vector env with K = ``--env-runners`` cameras in this process
(``envs.sb3.make_sb3_vec_env``), PPO ``MultiInputPolicy`` (which flattens the ``Dict`` alike), rollouts of
``--batch`` env steps, the same env keyword arguments, learning rate, discount, epochs and minibatch size.

Printed per iteration for both: env steps sampled so far, the mean return of the last 100 finished
episodes (RLlib's ``episode_return_mean`` window), episodes so far, wall seconds; written to
``rllib_vs_sb3.json`` under ``--out``. A few iterations show that both train and what an env step
costs in each; they are no evidence of learning (see ``examples/train_agent.py`` for that).
"""

from __future__ import annotations

import argparse
import collections
import logging
import os
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from envs.rllib import RLLIB_INSTALL, register_rllib_env
from envs.sb3 import make_sb3_vec_env
from reloc.io import atomic_write_json
from reloc.runtime import set_threads

logger = logging.getLogger("train_rllib")

FRAMEWORKS = ("rllib", "sb3")
RETURN_WINDOW = 100  # RLlib's default metrics_num_episodes_for_smoothing


@dataclass(frozen=True)
class TrainRLlibConfig:
    """Options of :func:`main` (see the module docstring)."""

    out: str = "outputs/rllib"
    env_runners: int = 2
    iterations: int = 3
    batch: int = 512
    minibatch: int = 128
    epochs: int = 4
    lr: float = 3e-4
    gamma: float = 0.95
    seed: int = 0
    frameworks: tuple[str, ...] = FRAMEWORKS
    max_episode_steps: int = 50
    env_kwargs: dict[str, Any] = field(default_factory=lambda: {"n_samples": 16, "m_samples": 16})

    def __post_init__(self) -> None:
        for name in ("env_runners", "iterations", "batch", "minibatch", "epochs", "max_episode_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if self.batch % self.env_runners or self.batch % self.minibatch:
            raise ValueError(
                f"batch must be a multiple of env_runners and of minibatch, got {self.batch}, "
                f"{self.env_runners}, {self.minibatch}"
            )
        frameworks = tuple(self.frameworks)
        if not frameworks or any(f not in FRAMEWORKS for f in frameworks):
            raise ValueError(f"frameworks must name some of {FRAMEWORKS}, got {self.frameworks!r}")
        object.__setattr__(self, "frameworks", frameworks)

    def env_config(self) -> dict[str, Any]:
        return {**self.env_kwargs, "max_episode_steps": self.max_episode_steps}


def _row(iteration: int, steps: int, returns: Sequence[float], episodes: int, seconds: float) -> dict[str, Any]:
    mean = float(np.mean(returns)) if len(returns) else float("nan")
    row = {"iteration": iteration, "env_steps": int(steps), "return_mean": mean, "episodes": int(episodes)}
    row["seconds"] = round(seconds, 2)
    return row


def train_rllib(cfg: TrainRLlibConfig) -> list[dict[str, Any]]:
    """PPO with RLlib on a new local Ray instance (shut down at the end). -> one row per iteration."""
    try:
        # Deferred: Ray is an optional extra (rllib) and slow to import.
        import ray  # noqa: PLC0415
        from ray.rllib.algorithms.ppo import PPOConfig  # noqa: PLC0415
        from ray.rllib.connectors.env_to_module import FlattenObservations  # noqa: PLC0415
        from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig  # noqa: PLC0415
    except ImportError as e:
        raise SystemExit(f"train_rllib.py --framework rllib needs Ray with RLlib: {RLLIB_INSTALL}") from e
    name = register_rllib_env()
    # a fresh local instance (not a cluster another process started); worker env vars from this process
    ray.init(
        address="local",
        num_cpus=cfg.env_runners + 1,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": {"OMP_NUM_THREADS": "1", "PYTHONPATH": os.environ.get("PYTHONPATH", "")}},
    )
    try:
        config = (
            PPOConfig()
            .environment(name, env_config=cfg.env_config())
            .env_runners(
                num_env_runners=cfg.env_runners,
                num_envs_per_env_runner=1,
                num_cpus_per_env_runner=1,
                rollout_fragment_length=cfg.batch // cfg.env_runners,
                env_to_module_connector=lambda env, spaces=None, device=None: FlattenObservations(),
            )
            .training(
                train_batch_size_per_learner=cfg.batch,
                minibatch_size=cfg.minibatch,
                num_epochs=cfg.epochs,
                lr=cfg.lr,
                gamma=cfg.gamma,
            )
            .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=[128, 128]))
            .debugging(seed=cfg.seed)
        )
        t0 = time.perf_counter()
        algo = config.build_algo()
        logger.info("RLlib: built PPO with %d env runners in %.1f s", cfg.env_runners, time.perf_counter() - t0)
        rows = []
        for it in range(1, cfg.iterations + 1):
            t = time.perf_counter()
            result = algo.train()
            runners = result["env_runners"]
            row = {
                "iteration": it,
                "env_steps": int(runners["num_env_steps_sampled_lifetime"]),
                "return_mean": float(runners.get("episode_return_mean", float("nan"))),
                "episodes": int(runners.get("num_episodes_lifetime", 0)),
                "seconds": round(time.perf_counter() - t, 2),
            }
            rows.append(row)
            print(f"rllib iteration {it}: {row}")
        algo.stop()
    finally:
        ray.shutdown()
    return rows


class ReturnWindowCallback(BaseCallback):
    """One row per SB3 rollout: env steps, mean return of the last 100 finished episodes, episodes, seconds."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[dict[str, Any]] = []
        self.returns: collections.deque = collections.deque(maxlen=RETURN_WINDOW)
        self.episodes = 0
        self.running: np.ndarray | None = None
        self.t = time.perf_counter()

    def _on_training_start(self) -> None:
        self.running, self.t = np.zeros(self.training_env.num_envs), time.perf_counter()

    def _on_step(self) -> bool:
        self.running += self.locals["rewards"]
        for i in np.flatnonzero(self.locals["dones"]):
            self.returns.append(float(self.running[i]))
            self.running[i], self.episodes = 0.0, self.episodes + 1
        return True

    def _on_rollout_end(self) -> None:
        row = _row(
            len(self.rows) + 1, self.num_timesteps, list(self.returns), self.episodes, time.perf_counter() - self.t
        )
        self.rows.append(row)
        print(f"sb3 iteration {row['iteration']}: {row}")
        self.t = time.perf_counter()


def train_sb3(cfg: TrainRLlibConfig) -> list[dict[str, Any]]:
    """The same task with SB3 PPO on the batched vector env (K = env_runners). -> one row per rollout."""
    K = cfg.env_runners
    venv = make_sb3_vec_env(
        K, max_episode_steps=cfg.max_episode_steps, bounded=False, **cfg.env_kwargs
    )  # as RLlib sees it
    venv.seed(cfg.seed)
    callback = ReturnWindowCallback()
    model = PPO(
        "MultiInputPolicy",
        venv,
        n_steps=cfg.batch // K,
        batch_size=cfg.minibatch,
        n_epochs=cfg.epochs,
        learning_rate=cfg.lr,
        gamma=cfg.gamma,
        policy_kwargs={"net_arch": [128, 128]},
        seed=cfg.seed,
        device="cpu",
        verbose=0,
    )
    model.learn(total_timesteps=cfg.iterations * cfg.batch, callback=callback)
    venv.close()
    return callback.rows


def main(cfg: TrainRLlibConfig, command: str = "python examples/train_rllib.py") -> Path:
    set_threads(1)  # this process: SB3's env and learner; RLlib's runners set their own (envs.rllib)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {"command": command, "config": asdict(cfg)}
    for framework in cfg.frameworks:
        t0 = time.perf_counter()
        rows = train_rllib(cfg) if framework == "rllib" else train_sb3(cfg)
        total = time.perf_counter() - t0
        steps = rows[-1]["env_steps"] if rows else 0
        results[framework] = {"iterations": rows, "seconds_total": round(total, 1), "env_steps": steps}
        logger.info("%s: %d env steps in %.1f s (%.1f env-steps/s incl. setup)", framework, steps, total, steps / total)
    path = atomic_write_json(out / "rllib_vs_sb3.json", results)
    print("\n| framework | iteration | env steps | return (last 100 episodes) | episodes | seconds |")
    print("|---|---|---|---|---|---|")
    for framework in cfg.frameworks:
        for r in results[framework]["iterations"]:
            print(
                f"| {framework} | {r['iteration']} | {r['env_steps']} | {r['return_mean']:.3f} | "
                f"{r['episodes']} | {r['seconds']} |"
            )
        print(f"| {framework} total (with setup) | | | | | {results[framework]['seconds_total']} |")
    return path


if __name__ == "__main__":
    d = TrainRLlibConfig()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=d.out)
    p.add_argument("--env-runners", type=int, default=d.env_runners)
    p.add_argument("--iterations", type=int, default=d.iterations)
    p.add_argument("--batch", type=int, default=d.batch, help="env steps per iteration")
    p.add_argument("--minibatch", type=int, default=d.minibatch)
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--framework", nargs="+", default=list(FRAMEWORKS), choices=FRAMEWORKS)
    p.add_argument("--max-episode-steps", type=int, default=d.max_episode_steps)
    p.add_argument("--n-samples", type=int, default=16)
    p.add_argument("--m-samples", type=int, default=16)
    a = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    main(
        TrainRLlibConfig(
            out=a.out,
            env_runners=a.env_runners,
            iterations=a.iterations,
            batch=a.batch,
            minibatch=a.minibatch,
            seed=a.seed,
            frameworks=tuple(a.framework),
            max_episode_steps=a.max_episode_steps,
            env_kwargs={"n_samples": a.n_samples, "m_samples": a.m_samples},
        ),
        command="python " + shlex.join(sys.argv),
    )
