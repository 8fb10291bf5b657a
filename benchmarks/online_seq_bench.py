"""Online look-ahead cost per step at 20 rogues: the horizon MNN against the sequence MNN, one run.

    python benchmarks/online_seq_bench.py [--steps 300] [--repeats 3] [--weights synthetic,synthetic-seq]
    OPENBLAS_NUM_THREADS=1 python benchmarks/online_seq_bench.py   # one BLAS thread

The default scenario (80 normal + 20 rogue vehicles, ego on autopilot, 20 Hz); the time of the
online predictor's `update` (reading the traffic, the look-ahead of every rogue, live accuracy),
CPU time of the calling thread (on a shared machine wall time mostly measures the other jobs;
the env runs BLAS on this one thread), after 80 warm-up steps that make every rogue ready. The
variants run interleaved, `--repeats` times each (same seed); per variant the repeat with the
lowest median is shown, with its mean, and the ratio of medians to the first variant.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from roguesim import envs

WARMUP = 80


def update_times(prediction: object, steps: int) -> tuple[int, np.ndarray]:
    """(rogues predicted, per-step update CPU seconds of this thread) over `steps` steps after the warm-up."""
    env = envs.RogueHighwayEnv(config={"ego_autopilot": True, "prediction": prediction})
    env.reset(seed=0)
    op = env.unwrapped.online_predictor
    update, times = op.update, []

    def timed(e: object) -> object:
        t0 = time.thread_time()
        out = update(e)
        times.append(time.thread_time() - t0)
        return out

    op.update = timed  # type: ignore[method-assign]
    for _ in range(WARMUP + steps):
        env.step(None)
    return len(op.current.ids), np.array(times[WARMUP:])


def main() -> None:
    """Print both variants side by side."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--weights", default="synthetic,synthetic-seq", help="comma-separated weights names")
    args = ap.parse_args()
    names = [w.strip() for w in args.weights.split(",") if w.strip()]
    best: dict[str, tuple[int, np.ndarray]] = {}
    for _ in range(max(1, args.repeats)):
        for name in names:
            n, t = update_times({"weights": name}, args.steps)
            if name not in best or np.median(t) < np.median(best[name][1]):
                best[name] = (n, t)
    base = np.median(best[names[0]][1])
    print(f"{'weights':<22}{'rogues':>7}{'median ms':>11}{'mean ms':>9}{'vs ' + names[0]:>20}")
    for name in names:
        n, t = best[name]
        med = np.median(t)
        print(f"{name:<22}{n:>7}{med * 1e3:>11.3f}{t.mean() * 1e3:>9.3f}{med / base:>19.2f}x")


if __name__ == "__main__":
    main()
