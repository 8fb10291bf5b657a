"""Live look-ahead accuracy on a replayed NGSIM window beside `roguesim evaluate` on the same tracks.

The env replays one recording window with every vehicle predicted and observes at the file's
10 Hz (policy_frequency 10), so the online predictor sees exactly the recorded samples. The
offline side is `predictor.protocol.evaluate` (what `roguesim evaluate --ngsim` runs) on the same
window's tracks. Where the inputs are the same the figures are equal: constant velocity at 5 s
(every live prediction that matures at 5 s is one offline window: 3 s of history, 5 s of future).
At shorter horizons live also scores predictions near the end of a track, which have no offline
window; the MNN's live state runs over the whole track, while each offline window starts afresh.
"""

from __future__ import annotations

import os
from typing import Any

from roguesim.envs.replay_ngsim import read_rows, recording_windows
from roguesim.predictor import load_weights
from roguesim.predictor.ngsim import NGSIM_DT, load_ngsim
from roguesim.predictor.protocol import evaluate


def replay_accuracy(
    path: str | os.PathLike, start: float = 0.0, weights: str = "ngsim-paper"
) -> dict[str, Any]:
    """{"live": the online predictor's accuracy over the replayed window (envs.online_accuracy),
    "offline": {"mnn", "cv": RMSE per horizon, "windows"}} of `evaluate` on the window's tracks."""
    from roguesim.envs.rogue_highway import RogueHighwayEnv

    env = RogueHighwayEnv(
        config={
            "replay": {"ngsim": os.fspath(path), "start": float(start), "predict": "all"},
            "policy_frequency": 10,
            "ego_autopilot": True,
            "terminate_on_ego_crash": False,
            "prediction": {"weights": weights},
            "conflict_margin": None,
        }
    )
    try:
        env.reset(seed=0)
        while not env.step(None)[3]:
            pass
        assert env.online_predictor is not None  # prediction is on in this config
        live = env.online_predictor.accuracy()
    finally:
        env.close()
    rows = read_rows(os.fspath(path))
    first = int(rows.cols["frame"].min())
    window = next((a, b) for a, b in recording_windows(rows) if a - 1e-9 <= start <= b + 1e-9)
    lo, hi = first + round(start / NGSIM_DT), first + round(window[1] / NGSIM_DT)
    tracks = [
        t
        for t in load_ngsim(path).tracks
        if lo <= t.meta["first_frame"] and t.meta["first_frame"] + len(t) - 1 <= hi
    ]
    result = evaluate(load_weights(weights), tracks, allow_overlap=True)
    scores = result.scores
    return {
        "live": live,
        "offline": {"mnn": scores["mnn"]["rmse"], "cv": scores["cv"]["rmse"], "windows": len(result.windows)},
    }


__all__ = ["replay_accuracy"]
