"""Does temporal filtering of the epistemic uncertainty help? (beyond the paper)

    python examples/temporal_filtering.py [--episodes 24] [--steps 25] [--ema 0.5 0.8] [--controlled-seeds 3]

Random-walk episodes of CVAEReloc-v0 (bundled model) from mapped and off-trajectory starts, with
the :class:`envs.wrappers.UncertaintyEMA` wrapper (weight ``--ema[0]``; the other weights are
computed from the raw values with :func:`envs.wrappers.ema`, which the wrapper's numbers are
checked against). At every step: the raw uncertainty, its EMAs, the distance to the mapped
trajectory and the closest-sample error. Reports, per signal, AUROC on-map (< 0.3 m and < 10 deg)
vs off-map (> 40 deg or > 0.7 m) and Spearman rho with the rotation distance, the lateral distance
and the closest-sample error; the same trajectories for every signal; and a paired bootstrap over
episodes (frames of one episode are correlated) of each signal's AUROC minus the raw one's (95 %
interval, 2000 resamples). Prints a Markdown table.

A random walk mixes two things: where the camera is and how it has just moved (off-map frames
are mostly reached by turning or pitching, on-map frames by not doing so). The second table
removes that confound: every episode makes the same moves (forward, turn left, back, turn right)
from a mapped start or from an OOD start (lateral 0.75 m, yaw 0.8 rad, pitch 0.3 rad), and the
signals at the last step are compared, on vs off, per OOD family and seed (``--controlled-seeds``).

(The env's former "sequence uncertainty" -- the samples carried through a window of frames by the
odometry -- is gone: this script measured it ranking OOD starts below mapped ones in the
controlled comparison, AUROC 0.00-0.44; it tracked motion, not place.)
"""

from __future__ import annotations

import argparse
import logging
import time

import numpy as np
from scipy.stats import spearmanr

from envs.cvae_reloc import CVAERelocEnv
from envs.wrappers import SMOOTHED_KEY, UncertaintyEMA, ema
from reloc.metrics import auroc
from reloc.runtime import set_threads

logger = logging.getLogger("temporal_filtering")

CONTROLLED_STARTS = (("lateral", 0.75), ("yaw", 0.8), ("pitch", 0.3))
CONTROLLED_MOVES = (0, 4, 1, 5)  # forward, turn left, back, turn right


def random_walks(env: UncertaintyEMA, episodes: int, steps: int, emas: tuple[float, ...]) -> dict:
    """Per-frame signals of ``episodes`` random walks (even episodes from mapped starts)."""
    cols: dict[str, list] = {"raw": [], **{f"EMA {a}": [] for a in emas}}
    dist_m, dist_deg, err, episode = [], [], [], []
    for ep in range(episodes):
        opts = {"start": "mapped"} if ep % 2 == 0 else {"ood_family": ("yaw", "lateral", "pitch")[ep % 3]}
        obs, info = env.reset(seed=ep, options=opts)
        rng = np.random.default_rng(ep)
        raw, wrapped = [], []
        for _ in range(steps):
            raw.append(info["uncertainty"])
            wrapped.append(float(obs[SMOOTHED_KEY][0]))
            dist_m.append(info["distance_to_map_m"])
            dist_deg.append(info["distance_to_map_deg"])
            err.append(info["closest_t_err_m"])
            episode.append(ep)
            obs, _, _, _, info = env.step(int(rng.integers(8)))
        raw = np.array(raw)
        if not np.allclose(ema(raw, env.alpha), wrapped, rtol=1e-4, atol=1e-3):
            raise RuntimeError("the wrapper's EMA differs from envs.wrappers.ema of the raw values")
        cols["raw"] += raw.tolist()
        for a in emas:
            cols[f"EMA {a}"] += ema(raw, a).tolist()
    return {
        "cols": cols,
        "m": np.array(dist_m),
        "deg": np.array(dist_deg),
        "err": np.array(err),
        "ep": np.array(episode),
    }


def controlled(env: CVAERelocEnv, a: float, seeds: int = 3, per_side: int = 6) -> str:
    """Same moves on and off the map: AUROC of each signal at the last step, per OOD start and seed."""
    lines = [
        f"Controlled: the same {len(CONTROLLED_MOVES)} moves {CONTROLLED_MOVES} from {per_side} mapped and "
        f"{per_side} OOD starts per seed; AUROC (OOD vs mapped) of each signal at the last step, one value per seed",
        "",
        f"| OOD start | raw | EMA {a} |",
        "|---|---|---|",
    ]
    for family, level in CONTROLLED_STARTS:
        res = {"raw": [], "ema": []}
        for seed in range(seeds):
            vals, lab = {"raw": [], "ema": []}, []
            for rep in range(2 * per_side):
                off = rep % 2 == 1
                opts = {"ood_family": family, "level": level} if off else {"start": "mapped"}
                _, info = env.reset(seed=1000 * seed + rep, options=opts)
                raw = [info["uncertainty"]]
                for act in CONTROLLED_MOVES:
                    _, _, _, _, info = env.step(act)
                    raw.append(info["uncertainty"])
                vals["raw"].append(raw[-1])
                vals["ema"].append(ema(np.array(raw), a)[-1])
                lab.append(off)
            for k in res:
                res[k].append(auroc(np.array(vals[k]), np.array(lab, dtype=float)))
        fmt = lambda v: " / ".join(f"{x:.2f}" for x in v)  # noqa: E731
        lines.append(f"| {family} {level} | {fmt(res['raw'])} | {fmt(res['ema'])} |")
    return "\n".join(lines)


def main(episodes: int = 24, steps: int = 25, emas=(0.5, 0.8), controlled_seeds: int = 3) -> str:
    set_threads(1)
    t0 = time.perf_counter()
    env = UncertaintyEMA(CVAERelocEnv(), alpha=emas[0])
    walk = random_walks(env, episodes, steps, tuple(emas))
    dm, dd, e, ep_arr = walk["m"], walk["deg"], walk["err"], walk["ep"]
    on = (dm < 0.3) & (dd < 10)
    off = (dd > 40) | (dm > 0.7)
    sel = on | off
    wall = time.perf_counter() - t0
    boot_rng = np.random.default_rng(0)
    boots = []  # resampled episode sets, each as a frame-index array
    for _ in range(2000):
        pick = boot_rng.integers(episodes, size=episodes)
        idx = np.concatenate([np.flatnonzero(ep_arr == p) for p in pick])
        idx = idx[sel[idx]]
        if off[idx].all() or not off[idx].any():
            continue
        boots.append(idx)

    def delta_ci(v: np.ndarray, ref: np.ndarray) -> str:
        d = [auroc(v[i], off[i]) - auroc(ref[i], off[i]) for i in boots]
        lo, hi = np.percentile(d, [2.5, 97.5])
        return f"{np.mean(d):+.3f} [{lo:+.3f}, {hi:+.3f}]"

    lines = [
        f"{episodes} episodes x {steps} random steps (bundled model, N = M = 32; {sel.sum()} labelled frames: "
        f"{on.sum()} on-map, {off.sum()} off-map; {wall:.0f} s)",
        "",
        "| signal | AUROC on- vs off-map | AUROC − raw (bootstrap 95 %) | ρ(u, rotation distance) | ρ(u, distance m) | ρ(u, closest t-err) |",
        "|---|---|---|---|---|---|",
    ]
    raw = np.asarray(walk["cols"]["raw"], dtype=float)
    for name, v in walk["cols"].items():
        v = np.asarray(v, dtype=float)
        diff = "" if name == "raw" else delta_ci(v, raw)
        lines.append(
            f"| {name} | {auroc(v[sel], off[sel]):.3f} | {diff} | {spearmanr(v, dd).statistic:.3f} | "
            f"{spearmanr(v, dm).statistic:.3f} | {spearmanr(v, e).statistic:.3f} |"
        )
    if controlled_seeds:
        lines += ["", controlled(env.unwrapped, emas[-1], controlled_seeds)]
    env.close()
    md = "\n".join(lines)
    print(md)
    return md


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=24)
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--ema", type=float, nargs="+", default=[0.5, 0.8])
    ap.add_argument("--controlled-seeds", type=int, default=3, help="0 skips the controlled comparison")
    a = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    main(a.episodes, a.steps, tuple(a.ema), a.controlled_seeds)
