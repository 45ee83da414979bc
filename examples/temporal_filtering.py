"""Does temporal filtering of the epistemic uncertainty help? (beyond the paper)

    python examples/temporal_filtering.py [--episodes 24] [--steps 25] [--ema 0.5 0.8] [--window 4]

Random-walk episodes of CVAEReloc-v0 (bundled model) from mapped and off-trajectory starts. At
every step: the raw uncertainty, its exponential moving averages along the trajectory (computed
from the raw values; the env's ``uncertainty_ema`` gives the same numbers), the env's sequence
uncertainty over the last ``--window`` frames (``uncertainty_window``: the current samples carried
to the earlier frames by the camera's motion and scored there), the distance to the mapped
trajectory and the closest-sample error. Reports, per signal, AUROC on-map (< 0.3 m and < 10 deg)
vs off-map (> 40 deg or > 0.7 m) and Spearman rho with the rotation distance, the lateral
distance and the closest-sample error; the same trajectories for every signal. Prints a Markdown
table.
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


def main(episodes: int = 24, steps: int = 25, emas=(0.5, 0.8), window: int = 4) -> str:
    from envs.cvae_reloc import CVAERelocEnv
    from reloc.metrics import auroc
    from reloc.train import set_threads

    set_threads()
    t0 = time.perf_counter()
    env = CVAERelocEnv(uncertainty_window=window, uncertainty_ema=emas[0] if emas else 0.0)
    cols: dict[str, list] = {"raw": [], f"sequence {window}": [], **{f"EMA {a}": [] for a in emas}}
    dist_m, dist_deg, err = [], [], []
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
    lines = [f"{episodes} episodes x {steps} random steps (bundled model, N = M = 32, sequence window {window}; "
             f"{sel.sum()} labelled frames: {on.sum()} on-map, {off.sum()} off-map; {wall:.0f} s)", "",
             "| signal | AUROC on- vs off-map | ρ(u, rotation distance) | ρ(u, distance m) | ρ(u, closest t-err) |",
             "|---|---|---|---|---|"]
    for name, v in cols.items():
        v = np.asarray(v, dtype=float)
        lines.append(f"| {name} | {auroc(v[sel], off[sel]):.3f} | {spearmanr(v, dd).statistic:.3f} | "
                     f"{spearmanr(v, dm).statistic:.3f} | {spearmanr(v, e).statistic:.3f} |")
    md = "\n".join(lines)
    print(md)
    return md


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=24)
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--ema", type=float, nargs="*", default=[0.5, 0.8])
    ap.add_argument("--window", type=int, default=4)
    a = ap.parse_args()
    main(a.episodes, a.steps, tuple(a.ema), a.window)
