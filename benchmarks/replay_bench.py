"""Replay step against a synthetic step at the same vehicle count (target: replay <= 1.5x synthetic).

Both runs are rogue-highway-v0 with the ego on autopilot, the Kinematics observation every step and
no online prediction (the engine's cost; `--predict` adds the default look-ahead to both). The
replay reads an NGSIM-format file written here (N vehicles on 5 lanes over 1.5 km for the whole
run, so the count holds), or `--ngsim FILE` (its count varies; the synthetic run takes its mean).
CPU time of the process, best of `--repeat` interleaved runs.

    python benchmarks/replay_bench.py [--vehicles 100 1000] [--steps 400] [--ngsim FILE]
    python benchmarks/replay_bench.py --accuracy FILE [--weights W]   # live vs evaluate, every window
"""

from __future__ import annotations

import argparse
import csv
import tempfile
import time
from pathlib import Path

import numpy as np

from roguesim.envs import RogueHighwayEnv
from roguesim.predictor.ngsim import FEET

LANES, LANE_FT, SPACING_M = 5, 12.0, 30.0  # [m] between centres in a lane


def write_file(path: Path, vehicles: int, seconds: float) -> Path:
    """N vehicles, SPACING_M apart in each lane, each at its lane's speed with a small wave, 10 Hz."""
    frames = np.arange(int(seconds * 10) + 1)
    spacing_ft = SPACING_M / FEET
    with open(path, "w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(["Vehicle_ID", "Frame_ID", "Local_X", "Local_Y", "v_Length", "v_Class", "Lane_ID"])
        for v in range(vehicles):
            lane, slot = v % LANES, v // LANES
            speed_ft = 70.0 + 5.0 * lane
            y = slot * spacing_ft + speed_ft * 0.1 * frames + 3.0 * np.sin(0.3 * frames * 0.1 + v)
            x = (lane + 0.5) * LANE_FT + 0.5 * np.sin(0.2 * frames * 0.1 + v)
            for f, xf, yf in zip(frames, x, y):
                out.writerow([v + 1, int(f), f"{xf:.3f}", f"{yf:.3f}", 15.0, 2, lane + 1])
    return path


def cpu_per_step(config: dict, steps: int) -> tuple[float, float]:
    """(CPU seconds per step, mean vehicles on the road) of `steps` steps after a reset."""
    env = RogueHighwayEnv(config=config)
    env.reset(seed=0)
    env.step(None)  # first-step costs (caches) out of the timing
    counts = []
    t0 = time.process_time()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(None)
        counts.append(env.road.traffic.alive_rows().size)
        if terminated or truncated:
            break
    cpu = (time.process_time() - t0) / len(counts)
    env.close()
    return cpu, float(np.mean(counts))


def compare(path: Path, steps: int, repeat: int, predict: bool) -> None:
    common = {"ego_autopilot": True, "terminate_on_ego_crash": False, "prediction": predict or False}
    replay = {**common, "replay": {"ngsim": str(path), "predict": "all" if predict else "rogues"}}
    best_r, best_s, count = np.inf, np.inf, 0.0
    for _ in range(repeat):
        r, count = cpu_per_step(replay, steps)
        others = max(int(round(count)) - 1, 1)
        # The same density; with --predict every vehicle is a rogue, so every one is predicted.
        normals, rogues = (0, others) if predict else (others, 0)
        synthetic: dict = {**common, "lanes_count": LANES, "normal_vehicles_count": normals}
        synthetic.update(rogue_vehicles_count=rogues, traffic_length=SPACING_M * others / LANES)
        s, _ = cpu_per_step(synthetic, steps)
        best_r, best_s = min(best_r, r), min(best_s, s)
    print(
        f"{count:8.0f} {best_r * 1e6:12.1f} {best_s * 1e6:14.1f} {best_r / best_s:8.2f}"
        f"  {'<= 1.5: met' if best_r <= 1.5 * best_s else '> 1.5: missed'}  ({path.name})"
    )


def pooled(parts: list[tuple[list, list]]) -> list[float]:
    """RMSE per horizon over several (rmse, count) reports, weighted by their counts."""
    sse = np.sum([np.square(np.nan_to_num(np.array(r, dtype=float))) * np.array(c) for r, c in parts], axis=0)
    n = np.sum([np.array(c) for _, c in parts], axis=0)
    return (np.sqrt(sse / np.maximum(n, 1))).tolist()


def accuracy(path: Path, weights: str) -> None:
    """Live RMSE on the replay beside evaluate's on the same tracks, every recording window, pooled."""
    from roguesim.envs.replay_accuracy import replay_accuracy
    from roguesim.envs.replay_ngsim import read_rows, recording_windows

    def fmt(values: list) -> str:
        return " / ".join("--" if v is None else f"{v:.2f}" for v in values)

    parts: dict[str, list] = {"live mnn": [], "live cv": [], "offline mnn": [], "offline cv": []}
    print(f"{'window':>9} {'windows':>7}  {'live MNN':<33} {'evaluate MNN':<33} {'live CV':<33} evaluate CV")
    for start, _ in recording_windows(read_rows(path)):
        r = replay_accuracy(path, start, weights)
        live, off = r["live"], r["offline"]
        n = off["windows"]
        cells = (fmt(live["mnn"]), fmt(off["mnn"]), fmt(live["cv"]))
        print(f"{start:9g} {n:7d}  " + " ".join(f"{c:<33}" for c in cells) + f" {fmt(off['cv'])}")
        parts["live mnn"].append((live["mnn"], live["count"]))
        parts["live cv"].append((live["cv"], live["count"]))
        parts["offline mnn"].append((off["mnn"], [n] * 5))
        parts["offline cv"].append((off["cv"], [n] * 5))
    total = sum(c[-1] for _, c in parts["offline cv"])
    cells = (fmt(pooled(parts["live mnn"])), fmt(pooled(parts["offline mnn"])), fmt(pooled(parts["live cv"])))
    print(
        f"{'pooled':>9} {total:7d}  "
        + " ".join(f"{c:<33}" for c in cells)
        + f" {fmt(pooled(parts['offline cv']))}"
    )
    print(
        "(RMSE [m] at 1 / 2 / 3 / 4 / 5 s; live counts every matured prediction, evaluate every 8 s window)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, nargs="+", default=[100, 1000])
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--ngsim", type=Path, help="also replay this NGSIM file")
    parser.add_argument("--predict", action="store_true", help="online look-ahead on every vehicle of both")
    parser.add_argument("--accuracy", type=Path, metavar="FILE", help="live vs evaluate on FILE's windows")
    parser.add_argument("--weights", default="ngsim-paper", help="with --accuracy (default ngsim-paper)")
    args = parser.parse_args()
    if args.accuracy is not None:
        accuracy(args.accuracy, args.weights)
        return
    print("vehicles  replay us/step  synthetic us/step  ratio")
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.vehicles:
            path = write_file(Path(tmp) / f"bench-{n}.csv", n, args.steps / 20 + 2)
            compare(path, args.steps, args.repeat, args.predict)
    if args.ngsim is not None:
        compare(args.ngsim, args.steps, args.repeat, args.predict)


if __name__ == "__main__":
    main()
