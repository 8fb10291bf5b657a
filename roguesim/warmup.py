"""Compile every numba kernel a run needs ahead of time (for images, CI and a first run without the wait)."""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Warmup:
    """Where the kernels are cached and how long compiling (or loading) them took [s of wall time]."""

    cache_dir: str
    seconds: float


def warm_kernels() -> Warmup:
    """Run the traffic, dataset logging, look-aheads, warnings and the Kinematics observation once.

    Every kernel they use is compiled into the kernel cache (or loaded from it, when already there),
    so later runs of this install start at once.
    """
    from roguesim import envs
    from roguesim.generate import GenerateSettings, generate_dataset
    from roguesim.predictor.kernel_cache import numba_cache_dir

    start = time.perf_counter()
    cache = numba_cache_dir()
    with tempfile.TemporaryDirectory(prefix="roguesim-warmup-") as tmp:
        settings = GenerateSettings(episodes=1, duration=2.0, rogues=4, normals=12, seed=0)
        generate_dataset(Path(tmp) / "data", settings, progress=False)
    env = envs.RogueHighwayEnv(
        config={"ego_autopilot": True, "normal_vehicles_count": 12, "rogue_vehicles_count": 4, "duration": 10}
    )
    try:
        env.reset(seed=0)
        for _ in range(80):  # past the predictor's 3 s of history, so look-aheads and warnings run
            env.step(1)
    finally:
        env.close()
    return Warmup(cache_dir=cache, seconds=time.perf_counter() - start)
