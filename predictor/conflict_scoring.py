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

from collections.abc import Callable

import numpy as np

from roguesim.predictor.conflict_criterion import GAP_MIN, TTC_MAX, gap_and_ttc, in_conflict
from roguesim.predictor.errors import PredictorError

__all__ = [
    "at_budgets",
    "count_events",
    "following_conflicts",
    "gap_and_ttc",
    "reliability",
    "score_curve",
    "score_warnings",
]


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


def count_events(real_time: np.ndarray, real_a: np.ndarray, real_b: np.ndarray, cooldown: float = 2.0) -> int:
    """Number of events (onsets of a pair's real conflict) among rows (time, id, id) in real conflict."""
    keys, _, _ = _runs(_pairs(real_a, real_b), np.asarray(real_time, dtype=np.float64), cooldown)
    return int(keys.size)


def _event_leads(
    ev_key: np.ndarray, ev_time: np.ndarray, warn_key: np.ndarray, warn_time: np.ndarray, horizon: float
) -> np.ndarray:
    """(e,) each event's time minus its pair's first warning in the horizon before it (NaN: none)."""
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
    return lead


def _followed(
    real_key: np.ndarray, real_time: np.ndarray, key: np.ndarray, start: np.ndarray, end: np.ndarray
) -> np.ndarray:
    """(r,) whether pair `key[i]` is in real conflict at some time in [start[i], end[i]]."""
    order = np.lexsort((real_time, real_key))
    rk, rt = real_key[order], real_time[order]
    # The pair's rows are one run of the sorted keys; within it, the first time >= start.
    lo = np.searchsorted(rk, key, side="left")
    hi = np.searchsorted(rk, key, side="right")
    out = np.zeros(key.size, dtype=bool)
    for i in np.flatnonzero(hi > lo):  # pairs with any real conflict: few
        ts = rt[lo[i] : hi[i]]
        j = np.searchsorted(ts, start[i] - 1e-9, side="left")
        out[i] = j < ts.size and ts[j] <= end[i] + 1e-9
    return out


def recall_interval(
    lead: np.ndarray, lead_s: float, reps: int = 1000, level: float = 0.95, seed: int = 0
) -> list[float] | None:
    """Percentile bootstrap interval of recall at `lead_s` over the events (resampled with
    replacement); None without events."""
    caught = ~np.isnan(lead) & (np.nan_to_num(lead, nan=-np.inf) >= lead_s - 1e-9)
    if caught.size == 0:
        return None
    rng = np.random.default_rng(seed)
    shares = caught[rng.integers(0, caught.size, size=(reps, caught.size))].mean(axis=1)
    tail = (1 - level) / 2
    return [float(np.quantile(shares, tail)), float(np.quantile(shares, 1 - tail))]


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
    bootstrap: int = 0,
) -> dict:
    """Events, recall at each lead, false alarms per minute and median lead of one warning system.

    `real_*` are every (step time, vehicle id, vehicle id) in real conflict; `warn_*` every warning
    raised; `minutes` the simulated time scored. Returns `{"events", "recall": {"1s": r, ...},
    "false_alarms_per_min", "median_lead_s", "alarms"}`; recall and lead are None without events.
    With `bootstrap` > 0 resamples, also `"recall_interval": {"1s": [low, high], ...}` (95 %).
    """
    if not (np.isfinite(minutes) and minutes > 0):
        raise PredictorError(f"score_warnings: minutes = {minutes!r}, expected a positive number")
    real_key = _pairs(real_a, real_b)
    real_time = np.asarray(real_time, dtype=np.float64)
    warn_key = _pairs(warn_a, warn_b)
    warn_time = np.asarray(warn_time, dtype=np.float64)
    ev_key, ev_time, _ = _runs(real_key, real_time, cooldown)
    al_key, al_start, al_end = _runs(warn_key, warn_time, cooldown)

    lead = _event_leads(ev_key, ev_time, warn_key, warn_time, horizon)
    false = int(np.count_nonzero(~_followed(real_key, real_time, al_key, al_start, al_end + horizon)))

    caught = ~np.isnan(lead)
    n = int(ev_key.size)
    out = {
        "events": n,
        "recall": {
            f"{lead_s:g}s": (float(np.mean(caught & (lead >= lead_s - 1e-9))) if n else None)
            for lead_s in leads
        },
        "false_alarms_per_min": false / minutes,
        "median_lead_s": float(np.median(lead[caught])) if caught.any() else None,
        "alarms": int(al_key.size),
    }
    if bootstrap > 0:
        out["recall_interval"] = {f"{s:g}s": recall_interval(lead, s, reps=bootstrap) for s in leads}
    return out


def score_curve(
    real_time: np.ndarray,
    real_a: np.ndarray,
    real_b: np.ndarray,
    warn_time: np.ndarray,
    warn_a: np.ndarray,
    warn_b: np.ndarray,
    raised: Callable[[float], np.ndarray],
    thresholds: np.ndarray,
    minutes: float,
) -> list[dict]:
    """`score_warnings` at each threshold: `raised(t)` selects the warning rows raised at threshold t.

    `raised` is a function of one threshold returning a boolean mask over the warning rows. Returns
    `[{"threshold", "recall": {"1s", "2s"}, "false_alarms_per_min"}, ...]` in threshold order.
    """
    out = []
    for t in thresholds:
        keep = raised(float(t))
        r = score_warnings(real_time, real_a, real_b, warn_time[keep], warn_a[keep], warn_b[keep], minutes)
        out.append(
            {"threshold": float(t), "recall": r["recall"], "false_alarms_per_min": r["false_alarms_per_min"]}
        )
    return out


def at_budgets(curve: list[dict], budgets: tuple[float, ...], lead: str = "2s") -> list[dict]:
    """The best recall at `lead` among the curve's points with at most each budget of false alarms
    per minute (None where no point is within it): `[{"false_alarms_per_min": b, "recall", "threshold"}]`."""
    out = []
    for b in budgets:
        within = [p for p in curve if p["false_alarms_per_min"] <= b + 1e-9 and p["recall"][lead] is not None]
        best = max(within, key=lambda p: (p["recall"][lead], -p["false_alarms_per_min"]), default=None)
        out.append(
            {
                "false_alarms_per_min": b,
                "recall": None if best is None else best["recall"][lead],
                "threshold": None if best is None else best["threshold"],
            }
        )
    return out


def reliability(
    real_time: np.ndarray,
    real_a: np.ndarray,
    real_b: np.ndarray,
    warn_time: np.ndarray,
    warn_a: np.ndarray,
    warn_b: np.ndarray,
    risk: np.ndarray,
    horizon: float = 5.0,
    width: float = 0.1,
) -> list[dict]:
    """Calibration of risks: per bin [p, p + width) (the last one closed), the warnings in it, their
    mean risk and the share whose pair is in real conflict within `horizon` seconds.

    Rows are every (step time, id, id, risk) with a risk above 0. Returns `[{"bin": [p, p + width],
    "warnings", "mean_risk", "followed"}]`, mean and share None for an empty bin.
    """
    risk = np.asarray(risk, dtype=np.float64)
    warn_time = np.asarray(warn_time, dtype=np.float64)
    key = _pairs(warn_a, warn_b)
    followed = _followed(
        _pairs(real_a, real_b), np.asarray(real_time, dtype=np.float64), key, warn_time, warn_time + horizon
    )
    edges = np.round(np.arange(0.0, 1.0 + width / 2, width), 10)
    which = np.minimum(np.floor(risk / width + 1e-9).astype(np.int64), len(edges) - 2)
    out = []
    for b in range(len(edges) - 1):
        sel = which == b
        n = int(np.count_nonzero(sel))
        out.append(
            {
                "bin": [float(edges[b]), float(edges[b + 1])],
                "warnings": n,
                "mean_risk": float(risk[sel].mean()) if n else None,
                "followed": float(followed[sel].mean()) if n else None,
            }
        )
    return out
