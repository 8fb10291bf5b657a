"""Scoring conflict warnings against what really happened: events, recall at a lead, false alarms.

Real conflicts are read off each step's traffic: a follower and its leader in the same lane in
conflict by `predictor.conflict_criterion` (bumper gap below `gap_min` or time to collision below
`ttc_max`), and crashes. An *event* is the onset of a real conflict of a pair: its
first step, or its first after the pair has been out of conflict for `cooldown` seconds.

A warning is a pair flagged at a step (with its predicted time to conflict). For each event the
lead is the time from the pair's first warning in the `horizon` before the event to the event;
recall at lead L is the share of events with a lead of at least L. Consecutive warnings of a pair
(gaps up to `cooldown`) form one alarm; an alarm is false when the pair is in no real conflict from
its first warning to `horizon` after its last. Pairs are unordered: (3, 7) and (7, 3) are the same.
"""

from __future__ import annotations

import numpy as np

from roguesim.predictor.conflict_criterion import GAP_MIN, TTC_MAX, gap_and_ttc, in_conflict
from roguesim.predictor.errors import PredictorError

__all__ = ["following_conflicts", "gap_and_ttc", "score_warnings"]


def following_conflicts(
    x: np.ndarray,
    speed: np.ndarray,
    length: np.ndarray,
    leader: np.ndarray,
    gap_min: float = GAP_MIN,
    ttc_max: float = TTC_MAX,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Followers in conflict with their leaders at one step: (follower rows, leader rows, TTC [s]).

    `leader` (n,) is the row of each vehicle's same-lane leader, -1 for none; `x` along the road
    [m], `speed` [m/s], `length` [m].
    """
    leader = np.asarray(leader, dtype=np.int64)
    f = np.nonzero(leader >= 0)[0]
    lead = leader[f]
    gap, ttc = gap_and_ttc(x[f], length[f], speed[f], x[lead], length[lead], speed[lead])
    hit = in_conflict(gap, ttc, gap_min, ttc_max)
    return f[hit], lead[hit], ttc[hit]


def _pairs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unordered pairs as one int64 key each (ids must be in [0, 2**31))."""
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    if a.size and (min(a.min(), b.min()) < 0 or max(a.max(), b.max()) >= 2**31):
        raise PredictorError("conflict scoring: vehicle ids must be in [0, 2**31)")
    return np.minimum(a, b) << 31 | np.maximum(a, b)


def _runs(keys: np.ndarray, times: np.ndarray, cooldown: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Group (key, time) rows into runs with gaps up to `cooldown`: (key, start, end) per run."""
    if keys.size == 0:
        return keys, times, times
    order = np.lexsort((times, keys))
    k, t = keys[order], times[order]
    new = np.ones(k.size, dtype=bool)
    new[1:] = (k[1:] != k[:-1]) | (t[1:] - t[:-1] > cooldown + 1e-9)
    starts = np.nonzero(new)[0]
    ends = np.append(starts[1:], k.size) - 1
    return k[starts], t[starts], t[ends]


def score_warnings(
    real_time: np.ndarray,
    real_a: np.ndarray,
    real_b: np.ndarray,
    warn_time: np.ndarray,
    warn_a: np.ndarray,
    warn_b: np.ndarray,
    minutes: float,
    horizon: float = 5.0,
    leads: tuple[float, ...] = (1.0, 2.0),
    cooldown: float = 2.0,
) -> dict:
    """Events, recall at each lead, false alarms per minute and median lead of one warning system.

    `real_*` are every (step time, vehicle id, vehicle id) in real conflict; `warn_*` every warning
    raised; `minutes` the simulated time scored. Returns `{"events", "recall": {"1s": r, ...},
    "false_alarms_per_min", "median_lead_s", "alarms"}`; recall and lead are None without events.
    """
    if not (np.isfinite(minutes) and minutes > 0):
        raise PredictorError(f"score_warnings: minutes = {minutes!r}, expected a positive number")
    real_key = _pairs(real_a, real_b)
    real_time = np.asarray(real_time, dtype=np.float64)
    warn_key = _pairs(warn_a, warn_b)
    warn_time = np.asarray(warn_time, dtype=np.float64)
    ev_key, ev_time, _ = _runs(real_key, real_time, cooldown)
    al_key, al_start, al_end = _runs(warn_key, warn_time, cooldown)

    # Each pair's warnings sorted by time, to find the first in the horizon before each event.
    w_order = np.lexsort((warn_time, warn_key))
    wk, wt = warn_key[w_order], warn_time[w_order]
    lo = np.searchsorted(wk, ev_key, side="left")
    hi = np.searchsorted(wk, ev_key, side="right")
    lead = np.full(ev_key.size, np.nan)
    for e in range(ev_key.size):  # events number in the tens to hundreds per study
        ts = wt[lo[e] : hi[e]]
        ts = ts[(ts >= ev_time[e] - horizon - 1e-9) & (ts <= ev_time[e] + 1e-9)]
        if ts.size:
            lead[e] = ev_time[e] - ts[0]

    r_order = np.lexsort((real_time, real_key))
    rk, rt = real_key[r_order], real_time[r_order]
    false = 0
    for key, start, end in zip(al_key, al_start, al_end):
        ts = rt[np.searchsorted(rk, key, side="left") : np.searchsorted(rk, key, side="right")]
        if not np.any((ts >= start - 1e-9) & (ts <= end + horizon + 1e-9)):
            false += 1

    caught = ~np.isnan(lead)
    n = int(ev_key.size)
    return {
        "events": n,
        "recall": {
            f"{lead_s:g}s": (float(np.mean(caught & (lead >= lead_s - 1e-9))) if n else None)
            for lead_s in leads
        },
        "false_alarms_per_min": false / minutes,
        "median_lead_s": float(np.median(lead[caught])) if caught.any() else None,
        "alarms": int(al_key.size),
    }
