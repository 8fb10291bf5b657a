"""Reset cost against the number of vehicles: is it linear?

    python benchmarks/reset_bench.py [--counts 1000 10000 50000] [--repeat 2]

CPU seconds of `env.reset()` (placement, drivers, start speeds) with normal vehicles only, 32 lanes
above 1,000 vehicles, the traffic stretch sized for a constant density; and the per-10k-vehicle
figure, which is flat when reset is linear. Prediction off (its reset is per rogue, not measured).
"""

from __future__ import annotations

import argparse
import time

from roguesim import envs


def reset_seconds(n: int, repeat: int) -> float:
    """The best CPU seconds of `repeat` resets of a scenario with `n` normal vehicles."""
    lanes = 8 if n <= 1000 else 32
    config = {
        "ego_autopilot": True,
        "prediction": False,
        "normal_vehicles_count": n,
        "rogue_vehicles_count": 0,
        "lanes_count": lanes,
        "traffic_length": n * 18.0 / lanes * 1.3,  # 18 m slots, 30 % spare
    }
    env = envs.RogueHighwayEnv(config=config)
    best = float("inf")
    for seed in range(repeat):
        start = time.process_time()
        env.reset(seed=seed)
        best = min(best, time.process_time() - start)
    env.close()
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--counts", type=int, nargs="+", default=[1000, 10000, 50000])
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args()
    reset_seconds(100, 1)  # compile the kernels outside the measurement
    print(f"{'vehicles':>9} {'reset CPU s':>12} {'s per 10k':>10}")
    for n in args.counts:
        s = reset_seconds(n, args.repeat)
        print(f"{n:>9} {s:>12.2f} {s / n * 1e4:>10.2f}")


if __name__ == "__main__":
    main()
