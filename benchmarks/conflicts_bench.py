"""What the conflict warnings cost per step at 20 rogues: the warnings alone, and the whole step.

The default scenario (80 normal + 20 rogue vehicles, ego on autopilot, seed 0) with the sequence
MNN (`synthetic-seq`: 6 modes per rogue, so each warning's risk is computed over every mode) is
stepped past the 3 s history so that every rogue is ready. Then:
- the warnings alone: `conflict_warnings` (bodies gathered from the road, the risk of every pair,
  the threshold) on each of `--steps` recorded steps, CPU time, best of `--repeats`;
- the step: `env.step()` with `conflict_margin` None and 1.0, interleaved, best of `--repeats`
  (a difference of two noisy figures on a shared machine: the first figure is the one to read).

    python benchmarks/conflicts_bench.py --steps 400 --repeats 5
"""

from __future__ import annotations

import argparse
import time

from roguesim.envs import RogueHighwayEnv
from roguesim.envs.conflict_warnings import conflict_warnings, road_bodies

TARGET_MS = 0.2  # warnings per step at 20 rogues


def _env(margin: float | None, weights: str, seed: int, warmup: int) -> RogueHighwayEnv:
    env = RogueHighwayEnv(
        config={
            "ego_autopilot": True,
            "terminate_on_ego_crash": False,
            "conflict_margin": margin,
            "prediction": {"weights": weights},
        }
    )
    env.reset(seed=seed)
    for _ in range(warmup):
        env.step(None)
    return env


def warnings_ms(weights: str, steps: int, warmup: int, seed: int, repeats: int) -> tuple[float, int, float]:
    """(best CPU ms per step of the warnings alone, rogues ready, warnings per step) over recorded steps."""
    env = _env(None, weights, seed, warmup)
    recorded = []
    for _ in range(steps):
        env.step(None)
        op = env.online_predictor
        assert op is not None  # prediction is on by default
        recorded.append((road_bodies(env), op.current))
    ready = int(recorded[-1][1].ready.sum())
    env.close()
    best, raised = float("inf"), 0
    for _ in range(repeats):
        raised = 0
        t0 = time.process_time()
        for bodies, p in recorded:
            w = conflict_warnings(bodies, p.ids, p.ready, p.positions, p.offsets, 1.0, p.modes, p.mode_probs)
            raised += len(w["rogue_ids"])
        best = min(best, (time.process_time() - t0) / steps * 1e3)
    return best, ready, raised / steps


def step_ms(margin: float | None, weights: str, steps: int, warmup: int, seed: int) -> float:
    """CPU milliseconds per `env.step()` after `warmup` untimed steps."""
    env = _env(margin, weights, seed, warmup)
    t0 = time.process_time()
    for _ in range(steps):
        env.step(None)
    env.close()
    return (time.process_time() - t0) / steps * 1e3


def main(argv: list[str] | None = None) -> int:
    """Print the warnings' own cost against the target, and both step times."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--warmup", type=int, default=70)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--weights", default="synthetic-seq")
    args = parser.parse_args(argv)
    own, ready, per_step = warnings_ms(args.weights, args.steps, args.warmup, args.seed, args.repeats)
    verdict = "met" if own <= TARGET_MS else "missed"
    print(
        f"warnings alone: {own:.3f} ms/step ({ready} rogues ready, {per_step:.1f} warnings/step); "
        f"target <= {TARGET_MS} ms: {verdict}"
    )
    best: dict[float | None, float] = {None: float("inf"), 1.0: float("inf")}
    for _ in range(args.repeats):
        for margin in best:
            best[margin] = min(
                best[margin], step_ms(margin, args.weights, args.steps, args.warmup, args.seed)
            )
    off, on = best[None], best[1.0]
    print(
        f"step: warnings off {off:.3f} ms, on {on:.3f} ms: "
        f"{on - off:+.3f} ms ({100 * (on - off) / off:+.1f} %)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
