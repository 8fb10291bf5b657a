"""Step time of rogue-highway-v0 with and without online MNN prediction (20 rogue vehicles), side by side.

    python benchmarks/online_bench.py [--steps 600] [--repeats 3] [--weights ngsim-paper]

One process, same scenario and seed for every variant: the array engine, 80 normal + 20 rogue vehicles
+ the ego on autopilot, 20 Hz, Kinematics observation every step. Variants, interleaved and
repeated (the best run of each is reported, the least disturbed on a shared machine):
- no prediction;
- prediction with the given weights at their own rate (NGSIM weights: 10 Hz, 50-step roll-out on
  two phase states per vehicle, interpolated to 20 Hz);
- the same network declared at 20 Hz (100-step roll-out: the cost of the simulator-rate weights);
- that, plus the observation wrapper (K = 5 nearest rogue vehicles, 10 points every 0.5 s);
- the 20 Hz variant with the NumPy roll-out (predictor.mnn_rollout) instead of the compiled kernel;
- a horizon network reading traffic context (`--horizon-weights`, or one of the default sizes:
  2 + 3 context inputs, 16 hidden, 50 output points every 0.1 s at 20 Hz), which takes one
  traffic snapshot and computes every rogue's context each step.

    python benchmarks/online_bench.py --first-step

measures instead the first prediction in a fresh process (import, env, reset, first step) with an
empty kernel cache and again with the cache the first run left (issue: a 2.7 s compile stall).
Times are CPU seconds of this process per env.step(), after warm-up steps that also make every
rogue vehicle ready (so every step rolls out all of them).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

from roguesim import envs
from roguesim.envs.online import OnlinePredictor
from roguesim.envs.prediction_settings import load_prediction_weights
from roguesim.envs.wrappers import RoguePredictionObservation


def _config(prediction: dict | bool) -> dict:
    return {
        "ego_autopilot": True,
        "normal_vehicles_count": 80,
        "rogue_vehicles_count": 20,
        "duration": 10_000,
        "prediction": prediction,
    }


def horizon_network(path: str | None, dt: float):
    """The horizon weights to time: a file, or a network of the default sizes (cost is size only)."""
    from roguesim.predictor import MNNParams
    from roguesim.predictor.train import HORIZON_DEFAULTS

    if path:
        return load_prediction_weights(path)
    every = round(0.1 / dt)
    return MNNParams.initial(
        HORIZON_DEFAULTS["hidden"],
        50.0,
        seed=0,
        dt=dt,
        inputs=("dx", "dy", *HORIZON_DEFAULTS["context"]),
        horizon=tuple(range(every, round(5.0 / dt) + 1, every)),
        settings={"warmup": 10},
    )


def _make(variant: str, weights: str, horizon_weights: str | None = None) -> object:
    """An env (possibly wrapped) for one benchmark variant."""
    if variant == "horizon + context":
        env = envs.RogueHighwayEnv(config=_config(False))
        params = horizon_network(horizon_weights, env.sim_dt)
        env.online_predictor = OnlinePredictor(params, 1.0 / env.config["policy_frequency"])
        return env
    if variant == "off":
        return envs.RogueHighwayEnv(config=_config(False))
    if variant == "own rate":
        return envs.RogueHighwayEnv(config=_config({"weights": weights}))
    env = envs.RogueHighwayEnv(config=_config(False))
    params = load_prediction_weights(weights).replace(dt=env.sim_dt)
    backend = "numpy" if variant == "20 Hz, numpy roll-out" else "numba"
    env.online_predictor = OnlinePredictor(params, 1.0 / env.config["policy_frequency"], backend=backend)
    if variant == "20 Hz + wrapper":
        return RoguePredictionObservation(env, num_vehicles=5, num_points=10, interval=0.5)
    return env


def ms_per_step(make: Callable[[], object], steps: int, warmup: int, seed: int) -> float:
    """CPU milliseconds per env.step() over `steps` steps after `warmup` untimed ones."""
    env = make()
    env.reset(seed=seed)
    for _ in range(warmup):
        env.step(1)
    start = time.process_time()
    for _ in range(steps):
        env.step(1)
    elapsed = time.process_time() - start
    env.close()
    return 1e3 * elapsed / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument(
        "--warmup", type=int, default=80, help="untimed steps first (>= 60: every rogue ready)"
    )
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    # The paper network: its one-step roll-out can be re-declared at 20 Hz (the horizon networks
    # predict fixed points 0.1 s apart, so declared at 20 Hz they would reach only 2.5 s).
    parser.add_argument(
        "--weights", default="ngsim-paper", help="paper-network weights (default: ngsim-paper)"
    )
    parser.add_argument("--horizon-weights", default=None, help="horizon weights file to time (20 Hz)")
    parser.add_argument("--first-step", action="store_true", help="time the first prediction instead")
    args = parser.parse_args()
    if args.first_step:
        first_step()
        return

    params = load_prediction_weights(args.weights)
    variants = ["off", "own rate", "20 Hz", "20 Hz + wrapper", "20 Hz, numpy roll-out", "horizon + context"]
    best = {v: float("inf") for v in variants}
    for _ in range(args.repeats):
        for v in variants:
            best[v] = min(
                best[v],
                ms_per_step(
                    lambda v=v: _make(v, args.weights, args.horizon_weights),
                    args.steps,
                    args.warmup,
                    args.seed,
                ),
            )
    base = best["off"]
    print(
        f"rogue-highway-v0 (array engine), 80 normal + 20 rogue vehicles + ego, 20 Hz, seed {args.seed}; "
        f"weights {args.weights!r} (dt {params.dt:g} s); best of {args.repeats} x {args.steps} steps"
    )
    print(f"{'variant':<38} {'ms/step':>8} {'vs off':>8} {'added':>8}")
    labels = {
        "off": "no prediction",
        "own rate": f"prediction, weights at {1 / params.dt:g} Hz",
        "20 Hz": "prediction, 20 Hz (100-step roll-out)",
        "20 Hz + wrapper": "  + observation wrapper",
        "20 Hz, numpy roll-out": "  with the NumPy roll-out",
        "horizon + context": "horizon network + live context",
    }
    for v in variants:
        print(f"{labels[v]:<38} {best[v]:8.3f} {best[v] / base:7.2f}x {100 * (best[v] / base - 1):+7.1f}%")
    added = best["horizon + context"] - base
    share = 100 * added / best["horizon + context"]
    print(
        f"horizon network + context: {added:.3f} ms added per step = {share:.1f} % of the step "
        f"(targets: <= 1 ms, <= 25 %)"
    )


_FIRST_STEP = """
import time
t0 = time.perf_counter()
from roguesim import envs
env = envs.RogueHighwayEnv(config={"ego_autopilot": True, "rogue_vehicles_count": 20,
                                   "prediction": {"weights": "ngsim", "history": 0.2}})
env.reset(seed=0)
t1 = time.perf_counter()
for _ in range(4):  # history 0.2 s: every rogue is ready, so these steps predict
    env.step(1)
t2 = time.perf_counter()
print(f"{t1 - t0:.3f} {t2 - t1:.3f}")
"""


def first_step() -> None:
    """First-prediction time in fresh processes: empty kernel cache, then the cache it left."""
    import os
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "ROGUESIM_CACHE_DIR": cache}
        env.pop("NUMBA_CACHE_DIR", None)
        rows = []
        for label in ("empty cache (compiles, as before)", "cache from the run before", "again"):
            out = subprocess.run(
                [sys.executable, "-c", _FIRST_STEP], env=env, capture_output=True, text=True, check=True
            )
            setup, steps = (float(v) for v in out.stdout.split())
            rows.append((label, setup, steps))
    print(f"{'fresh process':<36} {'import+reset s':>14} {'first 4 steps s':>16}")
    for label, setup, steps in rows:
        print(f"{label:<36} {setup:14.3f} {steps:16.3f}")


if __name__ == "__main__":
    main()
