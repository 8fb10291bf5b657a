"""Vehicle-updates per second of rogue-highway-v0 side by side with stock highway-env and Eclipse SUMO,
scaling to 10,000 vehicles, and `generate` throughput.

    python benchmarks/env_bench.py [--steps 400] [--repeats 3] [--vehicles 100 1000 10000] [--no-sumo]

rogue-highway-v0 runs with and without the look-ahead on the same scenario and seed (ego on autopilot,
20 % rogue vehicles, the Kinematics observation computed every step, 20 Hz); stock highway-env is
`highway-v0` with as many IDMVehicles on four lanes at 20 Hz. Runs are interleaved and repeated; the
best run of each is reported
(the least disturbed by other processes on a shared machine). Rates are CPU time of this process.
A vehicle-update is one vehicle advanced by one 0.05 s tick: (vehicles + ego) x steps / CPU seconds.
Larger runs keep the default density (1500 m of four-lane road per 101 vehicles) on a longer road.

SUMO (`benchmarks/sumo_bench.py`) runs in its own virtual environment, installed from the package
registry on first use (eclipse-sumo, libsumo: never a roguesim dependency); without it the SUMO
column says why and is left out.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from roguesim import envs

# benchmarks/ on sys.path: generate_bench is a sibling script, not a package module.
sys.path.insert(0, str(Path(__file__).resolve().parent))
from generate_bench import cpu_seconds


def scenario(n_vehicles: int, prediction: bool = False) -> dict:
    """The default scenario with `n_vehicles` vehicles at the default density."""
    rogue = round(0.2 * n_vehicles)
    return {
        "ego_autopilot": True,
        "normal_vehicles_count": n_vehicles - rogue,
        "rogue_vehicles_count": rogue,
        "traffic_length": 1500.0 * (n_vehicles + 1) / 101,
        "duration": 100000,
        # True: the scenario's default look-ahead (and its conflict warnings); False: no predictor.
        "prediction": prediction,
    }


STOCK = "stock highway-env (highway-v0)"


def _make(config: dict | str) -> tuple[Any, int]:
    """(env, vehicles + ego): rogue-highway-v0 with `config`, or (STOCK) highway-v0 with 100
    IDMVehicles + ego at 20 Hz."""
    if isinstance(config, dict):
        n = config["normal_vehicles_count"] + config["rogue_vehicles_count"] + 1
        return envs.RogueHighwayEnv(config=config), n
    import gymnasium as gym

    stock = {"vehicles_count": 100, "lanes_count": 4, "simulation_frequency": 20, "policy_frequency": 20}
    return gym.make("highway-v0", config={**stock, "duration": 100000}).unwrapped, 101


def updates_per_second(config: dict | str, steps: int, seed: int = 0, warmup: int = 70) -> float:
    """(vehicles + ego) x steps per CPU second of env.step() after `warmup` untimed steps (70: past the
    3 s of history after which the look-aheads, and their cost, start)."""
    env, n = _make(config)
    env.reset(seed=seed)
    for _ in range(warmup):
        env.step(1)
    start = time.process_time()
    for _ in range(steps):
        env.step(1)
    elapsed = time.process_time() - start
    env.close()
    return n * steps / elapsed


def best(config: dict | str, steps: int, repeats: int, seed: int) -> float:
    return max(updates_per_second(config, steps, seed) for _ in range(repeats))


def sumo(vehicles: list[int], steps: int, repeats: int) -> dict[int, float] | None:
    """SUMO's vehicle-updates/s per vehicle count (None, with a printed reason, when unavailable)."""
    try:
        from sumo_bench import sumo_rates
    except ImportError as exc:
        print(f"SUMO column skipped: benchmarks/sumo_bench.py cannot be imported ({exc})")
        return None
    return sumo_rates(vehicles, steps=steps, repeats=repeats)


def generate_rows_per_second(episodes: int, duration: float) -> float:
    """Rows per CPU second of `generate_dataset` (one worker, default scenario)."""
    from roguesim.generate import GenerateSettings, generate_dataset

    out = Path(tempfile.mkdtemp(prefix="roguesim-bench-"))
    try:
        settings = GenerateSettings(episodes=episodes, duration=duration)
        cpu = cpu_seconds()
        summary = generate_dataset(out, settings, workers=1, progress=False)
        return summary.rows / (cpu_seconds() - cpu)
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--steps", type=int, default=400, help="timed steps per run (stock highway-env: an eighth)"
    )
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--vehicles", type=int, nargs="+", default=[100, 1000, 10000])
    parser.add_argument("--no-sumo", action="store_true", help="leave SUMO out")
    parser.add_argument("--generate-duration", type=float, default=20.0, help="seconds per generated episode")
    args = parser.parse_args(argv)
    steps, repeats, seed = args.steps, args.repeats, args.seed

    sizes = sorted(set([100] + args.vehicles))
    sumo_rates = None if args.no_sumo else sumo(sizes, steps, repeats)

    rows: list[tuple[str, dict | str, int]] = [
        (STOCK, STOCK, max(steps // 8, 20)),
        ("rogue-highway-v0", scenario(100), steps),
        ("rogue-highway-v0 + look-ahead and warnings", scenario(100, prediction=True), steps),
    ]
    for _, config, _n in rows:  # compile and warm every path before timing any
        updates_per_second(config, 5, seed, warmup=5)
    rates = {name: 0.0 for name, _, _ in rows}
    for _ in range(repeats):
        for name, config, n in rows:
            rates[name] = max(rates[name], updates_per_second(config, n, seed))
    ref = sumo_rates.get(100) if sumo_rates else None
    print(
        f"\nrogue-highway-v0, 100 vehicles (80 normal + 20 rogue) + ego, 20 Hz, seed {seed}, Kinematics obs"
    )
    print(f"{'':<44} {'steps/s':>9} {'veh-updates/s':>14} {'x SUMO':>7}")
    for name, _, _ in rows:
        r = rates[name]
        print(f"{name:<44} {r / 101:9.0f} {r:14.3g} {'' if ref is None else f'{r / ref:7.2f}'}")
    if ref is not None:
        print(f"{'SUMO (libsumo, IDM + LC2013)':<44} {ref / 101:9.0f} {ref:14.3g} {1.0:7.2f}")
    print(f"rogue-highway-v0 / stock highway-env: {rates['rogue-highway-v0'] / rates[STOCK]:.1f}x")

    print("\nscaling at the default density (+ look-ahead: the default predictor and warnings)")
    print(
        f"{'vehicles':>8} {'us/vehicle-step':>16} {'veh-updates/s':>14} {'+ look-ahead':>13} "
        f"{'SUMO veh-upd/s':>15} {'x SUMO':>7} {'look-ahead x SUMO':>18}"
    )
    for n in sizes:
        k = steps if n <= 1000 else max(steps // 10, 20)
        r = best(scenario(n), k, repeats, seed)
        p = max(
            updates_per_second(scenario(n, prediction=True), max(k // 4, 10), seed)
            for _ in range(repeats if n <= 1000 else 1)
        )
        s = sumo_rates.get(n) if sumo_rates else None
        sumo_cols = f"{s:15.3g} {r / s:7.2f} {p / s:18.2f}" if s else f"{'-':>15} {'-':>7} {'-':>18}"
        print(f"{n:8d} {1e6 / r:16.2f} {r:14.3g} {p:13.3g} {sumo_cols}")

    print(
        "\n`generate` rows per CPU second, default scenario, 1 worker, "
        f"2 episodes x {args.generate_duration:g} s"
    )
    print(f"{generate_rows_per_second(2, args.generate_duration):10.0f}")


if __name__ == "__main__":
    main()
