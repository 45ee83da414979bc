"""Start-up time of the batched and the async vector env, each in a fresh interpreter (prints, writes JSON).

    python examples/bench_startup.py [--rounds 2] [--out docs/results/perf/startup.json]

Per round, for ``batched`` (``vector_entry_point``, K = 2) and ``async`` (2 spawned workers): a fresh
Python process times ``gym.make_vec`` + ``reset(seed=0)`` and the first ``step``, as a new script would
(the interpreter's own start and ``import envs`` are not counted). The modes alternate within a round.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shlex
import subprocess
import sys
from pathlib import Path

from reloc.io import atomic_write_json

logger = logging.getLogger("bench_startup")

CHILD = """
import sys, time
import gymnasium as gym
import envs  # noqa: F401
mode = sys.argv[1]
t0 = time.perf_counter()
if mode == "batched":
    vec = gym.make_vec("CVAEReloc-v0", num_envs=2, vectorization_mode="vector_entry_point", torch_threads=1)
else:
    vec = gym.make_vec("CVAEReloc-v0", num_envs=2, vectorization_mode="async", vector_kwargs={"context": "spawn"})
vec.reset(seed=0)
t1 = time.perf_counter()
vec.step(vec.action_space.sample())
t2 = time.perf_counter()
vec.close()
print(f"RESULT {t1 - t0:.3f} {t2 - t1:.4f}")
"""


def time_mode(mode: str) -> dict[str, float]:
    env = {**os.environ, "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "egl"), "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", CHILD, mode], capture_output=True, text=True, env=env, check=True)
    line = next(x for x in done.stdout.splitlines() if x.startswith("RESULT "))
    make_reset, first_step = (float(v) for v in line.split()[1:])
    return {"make_vec_and_reset_s": make_reset, "first_step_s": first_step}


def main(rounds: int, out: Path, command: str) -> dict:
    runs: dict[str, list[dict[str, float]]] = {"batched": [], "async": []}
    for r in range(rounds):
        for mode in runs:
            runs[mode].append(time_mode(mode))
            logger.info("round %d %s: %s", r, mode, runs[mode][-1])
    result = {"command": command, "num_envs": 2, "rounds": rounds, "runs": runs}
    atomic_write_json(out, result)
    print(json.dumps(runs, indent=1))
    return result


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("docs/results/perf/startup.json"))
    a = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if a.rounds < 1:
        ap.error("--rounds must be >= 1")
    main(a.rounds, a.out, "python " + shlex.join(sys.argv))
