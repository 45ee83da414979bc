"""Does temporal filtering of the epistemic uncertainty help? (beyond the paper)

    python examples/temporal_filtering.py [--episodes 48] [--steps 25] [--ema 0.5 0.8] [--window 4]

Random-walk episodes of CVAEReloc-v0 (bundled model) from mapped and off-trajectory starts. At
every step: the raw uncertainty, its exponential moving averages along the trajectory (computed
from the raw values; the env's ``uncertainty_ema`` gives the same numbers), the env's sequence
uncertainty over the last ``--window`` frames (``uncertainty_window``: the current samples carried
to the earlier frames by the camera's motion and scored there), the distance to the mapped
trajectory and the closest-sample error. Reports, per signal, AUROC on-map (< 0.3 m and < 10 deg)
vs off-map (> 40 deg or > 0.7 m) and Spearman rho with the rotation distance, the lateral
distance and the closest-sample error; the same trajectories for every signal; and a paired
bootstrap over episodes (frames of one episode are correlated) of each signal's AUROC minus the
raw one's (95 % interval, 2000 resamples). Prints a Markdown table.

A random walk mixes two things: where the camera is and how it has just moved (off-map frames
are mostly reached by turning or pitching, on-map frames by not doing so). The second table
removes that confound: every episode makes the same moves (forward, turn left, back, turn right)
from a mapped start or from an OOD start (lateral 0.75 m, yaw 0.8 rad, pitch 0.3 rad), and the
signals at the last step are compared, on vs off, per OOD family and seed (``--controlled-seeds``).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.stats import spearmanr


def ema(values: np.ndarray, a: float) -> np.ndarray:
    """s_0 = u_0, s_t = a s_{t-1} + (1 - a) u_t (the env's ``uncertainty_smoothed``)."""
    out = np.empty_like(values, dtype=float)
    for t, u in enumerate(values):
        out[t] = u if t == 0 else a * out[t - 1] + (1 - a) * u
    return out


def main(episodes: int = 24, steps: int = 25, emas=(0.5, 0.8), window: int = 4, controlled_seeds: int = 3) -> str:
    from envs.cvae_reloc import CVAERelocEnv
    from reloc.metrics import auroc
    from reloc.train import set_threads

    set_threads()
    t0 = time.perf_counter()
    env = CVAERelocEnv(uncertainty_window=window, uncertainty_ema=emas[0] if emas else 0.0)
    cols: dict[str, list] = {"raw": [], f"sequence {window}": [], **{f"EMA {a}": [] for a in emas}}
    dist_m, dist_deg, err, episode = [], [], [], []
    for ep in range(episodes):
        opts = {"start": "mapped"} if ep % 2 == 0 else {"ood_family": ("yaw", "lateral", "pitch")[ep % 3]}
        obs, info = env.reset(seed=ep, options=opts)
        rng = np.random.default_rng(ep)
        raw, seq, env_ema = [], [], []
        for t in range(steps):
            raw.append(info["uncertainty"])
            seq.append(info["uncertainty_sequence"])
            env_ema.append(info["uncertainty_smoothed"])
            dist_m.append(info["distance_to_map_m"])
            dist_deg.append(info["distance_to_map_deg"])
            err.append(info["closest_t_err_m"])
            episode.append(ep)
            obs, r, term, trunc, info = env.step(int(rng.integers(8)))
        raw = np.array(raw)
        if emas:
            assert np.allclose(ema(raw, emas[0]), env_ema, rtol=1e-5, atol=1e-4), "EMA differs from the env's"
        cols["raw"] += raw.tolist()
        cols[f"sequence {window}"] += seq
        for a in emas:
            cols[f"EMA {a}"] += ema(raw, a).tolist()
    env.close()
    dm, dd, e = np.array(dist_m), np.array(dist_deg), np.array(err)
    on = (dm < 0.3) & (dd < 10)
    off = (dd > 40) | (dm > 0.7)
    sel = on | off
    wall = time.perf_counter() - t0
    ep_arr = np.array(episode)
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
        f"{episodes} episodes x {steps} random steps (bundled model, N = M = 32, sequence window {window}; "
        f"{sel.sum()} labelled frames: {on.sum()} on-map, {off.sum()} off-map; {wall:.0f} s)",
        "",
        "| signal | AUROC on- vs off-map | AUROC − raw (bootstrap 95 %) | ρ(u, rotation distance) | ρ(u, distance m) | ρ(u, closest t-err) |",
        "|---|---|---|---|---|---|",
    ]
    raw = np.asarray(cols["raw"], dtype=float)
    for name, v in cols.items():
        v = np.asarray(v, dtype=float)
        diff = "" if name == "raw" else delta_ci(v, raw)
        lines.append(
            f"| {name} | {auroc(v[sel], off[sel]):.3f} | {diff} | {spearmanr(v, dd).statistic:.3f} | "
            f"{spearmanr(v, dm).statistic:.3f} | {spearmanr(v, e).statistic:.3f} |"
        )
    if controlled_seeds:
        lines += ["", controlled(window, emas[-1] if emas else 0.8, controlled_seeds)]
    md = "\n".join(lines)
    print(md)
    return md


CONTROLLED_STARTS = (("lateral", 0.75), ("yaw", 0.8), ("pitch", 0.3))
CONTROLLED_MOVES = (0, 4, 1, 5)  # forward, turn left, back, turn right


def controlled(window: int, a: float, seeds: int = 3, per_side: int = 6) -> str:
    """Same moves on and off the map: AUROC of each signal at the last step, per OOD start and seed."""
    from envs.cvae_reloc import CVAERelocEnv
    from reloc.metrics import auroc

    env = CVAERelocEnv(uncertainty_window=window, uncertainty_ema=a)
    lines = [
        f"Controlled: the same {len(CONTROLLED_MOVES)} moves {CONTROLLED_MOVES} from {per_side} mapped and "
        f"{per_side} OOD starts per seed; AUROC (OOD vs mapped) of each signal at the last step, "
        f"one value per seed",
        "",
        f"| OOD start | raw | EMA {a} | sequence {window} |",
        "|---|---|---|---|",
    ]
    for family, level in CONTROLLED_STARTS:
        res = {"raw": [], "ema": [], "seq": []}
        for seed in range(seeds):
            vals, lab = {"raw": [], "ema": [], "seq": []}, []
            for rep in range(2 * per_side):
                off = rep % 2 == 1
                opts = {"ood_family": family, "level": level} if off else {"start": "mapped"}
                env.reset(seed=1000 * seed + rep, options=opts)
                for act in CONTROLLED_MOVES:
                    _, _, _, _, info = env.step(act)
                vals["raw"].append(info["uncertainty"])
                vals["ema"].append(info["uncertainty_smoothed"])
                vals["seq"].append(info["uncertainty_sequence"])
                lab.append(off)
            for k in res:
                res[k].append(auroc(np.array(vals[k]), np.array(lab, dtype=float)))
        fmt = lambda v: " / ".join(f"{x:.2f}" for x in v)  # noqa: E731
        lines.append(f"| {family} {level} | {fmt(res['raw'])} | {fmt(res['ema'])} | {fmt(res['seq'])} |")
    env.close()
    return "\n".join(lines)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=24)
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--ema", type=float, nargs="*", default=[0.5, 0.8])
    ap.add_argument("--window", type=int, default=4)
    ap.add_argument("--controlled-seeds", type=int, default=3, help="0 skips the controlled comparison")
    a = ap.parse_args()
    main(a.episodes, a.steps, tuple(a.ema), a.window, a.controlled_seeds)
