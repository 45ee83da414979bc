"""A successful and a failed episode of a trained policy on CVAEReloc-v0, as an image strip.

    python examples/agent_episode_strip.py --policy outputs/agents/policies/ppo_confident_s0.zip
        [--family yaw] [--seed 10000] [--tries 16] [--frames 6] [--out docs/results/agents/episodes.png]

Runs the policy (deterministic) from seeded OOD starts of ``--family`` (reset seeds ``--seed``,
``--seed + 1``, ...) until it has one episode that reached success and one that
did not (at most ``--tries`` starts), each at most ``--max-steps`` steps, with ``render_mode="rgb_array"``
(the camera view beside the top-down map of the pose samples, ``envs.rendering``). Writes one row per
episode of ``--frames`` frames evenly spaced from the start to the last step, and a JSON beside the PNG
with each episode's start seed, length, success and final errors.
"""

from __future__ import annotations

import argparse
import logging
import shlex
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch
from stable_baselines3 import PPO

from envs.cvae_reloc import CVAERelocEnv
from reloc.io import atomic_path, atomic_write_json
from reloc.runtime import set_threads

logger = logging.getLogger("agent_episode_strip")


def run_episode(policy: PPO, env: CVAERelocEnv, seed: int, family: str, max_steps: int) -> dict:
    """One deterministic episode from the start ``seed``: its frames, success and final info."""
    obs, info = env.reset(seed=seed, options={"ood_family": family})
    frames, success = [env.render()], False
    for _ in range(max_steps):
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(int(action))
        frames.append(env.render())
        success |= bool(info["success"])
        if success or terminated or truncated:
            break
    return {
        "seed": seed,
        "frames": frames,
        "success": success,
        "length": len(frames) - 1,
        "final_t_err_m": float(info["t_err_m"]),
        "final_r_err_deg": float(info["r_err_deg"]),
        "final_distance_to_map_m": float(info["distance_to_map_m"]),
        "final_uncertainty": float(info["uncertainty"]),
    }


def main(args: argparse.Namespace, command: str) -> Path:
    set_threads(1)
    torch.manual_seed(0)
    policy = PPO.load(args.policy, device="cpu")
    env = CVAERelocEnv(render_mode="rgb_array", n_samples=args.n_samples, m_samples=args.m_samples)
    found: dict[bool, dict] = {}
    for k in range(args.tries):
        ep = run_episode(policy, env, args.seed + k, args.family, args.max_steps)
        logger.info("start %d: success %s in %d steps", ep["seed"], ep["success"], ep["length"])
        found.setdefault(ep["success"], ep)
        if len(found) == 2:
            break
    env.close()
    rows = [found[s] for s in (True, False) if s in found]
    fig, axes = plt.subplots(len(rows), args.frames, figsize=(2.6 * args.frames, 1.5 * len(rows)), squeeze=False)
    for r, ep in enumerate(rows):
        picks = np.linspace(0, len(ep["frames"]) - 1, args.frames).round().astype(int)
        for c, i in enumerate(picks):
            ax = axes[r, c]
            ax.imshow(ep["frames"][i])
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"step {i}", fontsize=7)
        verdict = "success" if ep["success"] else "failure"
        axes[r, 0].set_ylabel(f"{verdict}\nstart {ep['seed']}", fontsize=7)
    fig.suptitle(f"{Path(args.policy).stem} on {args.family} starts (camera view | top-down map of the samples)")
    fig.tight_layout()
    out = Path(args.out)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    atomic_write_json(
        out.with_suffix(".json"),
        {"command": command, "episodes": [{k: v for k, v in ep.items() if k != "frames"} for ep in rows]},
    )
    if len(rows) < 2:
        logger.warning("only %s episodes in %d starts", "successful" if True in found else "failed", args.tries)
    return out


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", required=True, help="a policy zip written by examples/train_agent.py")
    p.add_argument("--family", default="yaw")
    p.add_argument("--seed", type=int, default=10_000)
    p.add_argument("--tries", type=int, default=16)
    p.add_argument("--frames", type=int, default=6)
    p.add_argument("--max-steps", type=int, default=50)
    p.add_argument("--n-samples", type=int, default=16)
    p.add_argument("--m-samples", type=int, default=16)
    p.add_argument("--out", default="docs/results/agents/episodes.png")
    a = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if not Path(a.policy).is_file():
        p.error(f"--policy {a.policy}: no such file")
    if a.tries < 1 or a.frames < 2 or a.max_steps < 1:
        p.error("--tries and --max-steps must be >= 1 and --frames >= 2")
    print(main(a, "python " + shlex.join(sys.argv)))
