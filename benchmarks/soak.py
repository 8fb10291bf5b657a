"""Soak run: one simulated hour of rogue-highway-v0 with online MNN prediction; memory must stay flat.

    nice -n 10 python benchmarks/soak.py [--minutes 60] [--episode-minutes M]
        [--every 1] [--seed 0] [--weights NAME_OR_PATH]

`--minutes` simulated minutes (72,000 steps at 20 Hz for the hour) of the default scenario (80
normal + 20 rogue vehicles + the ego on autopilot, crashes do not end the episode), online
prediction with accuracy bookkeeping on, the packaged default weights ("ngsim" when the default
"synthetic" file is absent). By default one single episode lasts the whole run; `--episode-minutes
M` instead resets the same env (next seed) every M minutes, as a long `roguesim generate` does.

Every `--every` simulated minutes it prints one row: resident memory (VmRSS from
/proc/self/status), steps/s over that interval (wall clock and CPU), whether the traffic still
moves (mean speed, vehicles crashed on the road, vehicles created so far) and the sizes of
everything that could grow with time: vehicles and objects on the road, vehicle histories,
collision records, crashed ids, the online predictor's slots and bytes, and Python's live object
count. The last lines compare the end with the first interval (after warm-up: numba compilation,
readiness) and say whether memory grew; exit status 1 if it did.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
from pathlib import Path

import numpy as np

from roguesim import envs
from roguesim.predictor import packaged_weights


def rss_mib() -> float:
    """Resident set size of this process in MiB (VmRSS in /proc/self/status)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS line in /proc/self/status")


def default_weights() -> str | None:
    """None (the packaged default) when it ships, else the packaged NGSIM weights."""
    return None if "synthetic" in packaged_weights() else "ngsim"


def make_env(episode_minutes: float, weights: str | None) -> envs.RogueHighwayEnv:
    """The soak scenario: default traffic, ego on autopilot, crashes end nothing."""
    prediction: dict = {"enabled": True, "accuracy": True}
    if weights is not None:
        prediction["weights"] = weights
    return envs.RogueHighwayEnv(
        config={
            "ego_autopilot": True,
            "terminate_on_ego_crash": False,
            "duration": episode_minutes * 60.0 + 10.0,
            "prediction": prediction,
        }
    )


def sizes(env: envs.RogueHighwayEnv) -> dict[str, float]:
    """Motion figures and counts of every structure that could grow over an episode."""
    road = env.road
    op = env.online_predictor
    return {
        "mean_m/s": round(float(np.mean([v.speed for v in road.vehicles])), 1),
        "crashed": sum(bool(v.crashed) for v in road.vehicles),
        "created": env._next_vehicle_id - 1,
        "vehicles": len(road.vehicles),
        "objects": len(road.objects),
        "history": sum(len(getattr(v, "history", ())) for v in road.vehicles),
        "collisions": len(env.collisions),
        "crashed_ids": len(env._crash_times),
        "pred_slots": op.capacity if op is not None else 0,
        "pred_kib": (op.nbytes() // 1024) if op is not None else 0,
        "py_objects": len(gc.get_objects()),
    }


def main(argv: list[str] | None = None) -> int:
    """Run the soak and print its table; exit status 1 when memory grew."""
    args = _parser().parse_args(argv)
    weights = args.weights if args.weights is not None else default_weights()
    episode_minutes = args.episode_minutes or args.minutes

    start_rss = rss_mib()
    env = make_env(episode_minutes, weights)
    env.reset(seed=args.seed)
    freq = env.config["policy_frequency"]
    total = int(round(args.minutes * 60 * freq))
    every = max(1, int(round(args.every * 60 * freq)))
    per_episode = int(round(episode_minutes * 60 * freq))
    print(
        f"soak: {args.minutes:g} simulated minutes = {total} steps at {freq} Hz in episodes of "
        f"{episode_minutes:g} min, first seed {args.seed}, weights {weights or 'packaged default'}, "
        f"pid {os.getpid()}"
    )
    print(
        f"RSS at start (imports done, before the env): {start_rss:.1f} MiB; after reset: {rss_mib():.1f} MiB"
    )
    cols = ["sim_min", "rss_MiB", "steps/s", "cpu_steps/s", *sizes(env)]
    print("  ".join(f"{c:>11}" for c in cols))
    sys.stdout.flush()
    rows: list[tuple[float, float, float]] = []
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    began = t_wall
    step, episode, in_episode = 0, 0, 0
    while step < total:
        n = min(every, total - step)
        for _ in range(n):
            if in_episode == per_episode:
                episode += 1
                env.reset(seed=args.seed + episode)
                in_episode = 0
            env.step(1)
            in_episode += 1
        step += n
        now_wall, now_cpu = time.perf_counter(), time.process_time()
        rate, cpu_rate = n / (now_wall - t_wall), n / max(now_cpu - t_cpu, 1e-9)
        t_wall, t_cpu = now_wall, now_cpu
        rss = rss_mib()
        rows.append((step / freq / 60.0, rss, rate))
        values = [
            f"{step / freq / 60.0:.1f}",
            f"{rss:.1f}",
            f"{rate:.0f}",
            f"{cpu_rate:.0f}",
            *(str(v) for v in sizes(env).values()),
        ]
        print("  ".join(f"{v:>11}" for v in values))
        sys.stdout.flush()
    elapsed = time.perf_counter() - began
    env.close()

    return 1 if _summary(rows, start_rss, total, elapsed, args.tolerance) else 0


def _parser() -> argparse.ArgumentParser:
    """The soak's options."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="simulated minutes (default 60)")
    ap.add_argument(
        "--episode-minutes",
        type=float,
        default=None,
        help="reset every M simulated minutes (default: one episode for the whole run)",
    )
    ap.add_argument("--every", type=float, default=1.0, help="report every N simulated minutes (default 1)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the first episode (then seed + 1, ...)")
    ap.add_argument("--weights", default=None, help="weights name or path (default: packaged default)")
    ap.add_argument(
        "--tolerance",
        type=float,
        default=10.0,
        help="MiB of RSS growth after the first interval still counted as flat (default 10)",
    )
    return ap


def _summary(
    rows: list[tuple[float, float, float]], start_rss: float, total: int, elapsed: float, tolerance: float
) -> bool:
    """Print the RSS and speed summary lines; whether memory grew beyond `tolerance` MiB."""
    first, last = rows[0], rows[-1]
    peak = max(r[1] for r in rows)
    grew = last[1] - first[1] > tolerance
    print(
        f"RSS: start {start_rss:.1f} MiB, after the first interval {first[1]:.1f} MiB, "
        f"end {last[1]:.1f} MiB, "
        f"peak {peak:.1f} MiB; growth after the first interval {last[1] - first[1]:+.1f} MiB "
        f"({'GREW' if grew else 'flat'}, tolerance {tolerance:g} MiB)"
    )
    print(
        f"steps/s: first interval {first[2]:.0f}, last {last[2]:.0f}, mean {total / elapsed:.0f} "
        f"({elapsed:.0f} s wall for {total} steps)"
    )
    return grew


if __name__ == "__main__":
    sys.exit(main())
