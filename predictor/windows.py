"""Evaluation windows (3 s history + 5 s horizon at the data's rate) and the vehicle split."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from roguesim.predictor.errors import PredictorError
from roguesim.predictor.tracks import Track

HISTORY_S = 3.0
HORIZON_S = 5.0


def steps_for(seconds: float, dt: float, what: str) -> int:
    """Number of samples spanning `seconds` at `dt`; it must be a whole number."""
    steps = seconds / dt
    if seconds <= 0 or abs(steps - round(steps)) > 1e-6:
        raise PredictorError(f"{what} {seconds:g} s is not a positive whole number of {dt:g} s steps")
    return int(round(steps))


@dataclass
class Windows:
    """Aligned windows: `history` (n, h, 2) known positions, `future` (n, f, 2) the truth."""

    history: np.ndarray
    future: np.ndarray
    track_index: np.ndarray  # (n,) index into `tracks`
    tracks: list[Track]
    dt: float
    skipped: int = 0  # tracks shorter than one window (history + horizon), left out
    context: np.ndarray | None = None  # (n, h, C) traffic context over the history, if every track has it
    context_names: tuple[str, ...] = ()

    def __len__(self) -> int:
        return int(self.history.shape[0])

    @property
    def vehicles(self) -> list[str]:
        """Distinct vehicles the windows come from."""
        return sorted({self.tracks[i].vehicle for i in np.unique(self.track_index)})

    def context_for(self, names) -> np.ndarray | None:
        """The history's context columns `names` (n, h, len(names)); None if the windows lack one."""
        if self.context is None or not set(names) <= set(self.context_names):
            return None
        return self.context[:, :, [self.context_names.index(n) for n in names]]


def make_windows(
    tracks: Sequence[Track], history_s: float = HISTORY_S, horizon_s: float = HORIZON_S, stride: int = 1
) -> Windows:
    """Every window (stride `stride` samples) of h known and f future positions of every track.

    h = history_s / dt known positions (3 s at 10 Hz = 30 samples, 29 differences), f =
    horizon_s / dt positions after the last known one (the convention of docs/mnn.md, which reproduces the
    dataset README's CV figures), so a track needs h + f samples ("8 s") to give a window.
    """
    tracks = list(tracks)
    if not tracks:
        raise PredictorError("windows: no tracks given")
    dts = sorted({round(t.dt, 9) for t in tracks})
    if len(dts) != 1:
        raise PredictorError(f"windows: tracks have different dt {dts}")
    dt = float(tracks[0].dt)
    h = steps_for(history_s, dt, "history")
    f = steps_for(horizon_s, dt, "horizon")
    if int(stride) < 1:
        raise PredictorError(f"windows: stride {stride!r}, expected >= 1")
    span = h + f
    names = tracks[0].context_names
    with_context = bool(names) and all(t.context is not None and t.context_names == names for t in tracks)
    hist, fut, index, ctx = [], [], [], []
    skipped = 0
    for i, track in enumerate(tracks):
        if len(track) < span:
            skipped += 1
            continue
        w = np.lib.stride_tricks.sliding_window_view(track.positions, span, axis=0)[::stride]
        w = np.moveaxis(w, -1, 1)  # (n, span, 2)
        hist.append(w[:, :h])
        fut.append(w[:, h:])
        index.append(np.full(w.shape[0], i, dtype=np.int64))
        if with_context:
            assert track.context is not None  # with_context: every track has one
            c = np.lib.stride_tricks.sliding_window_view(track.context, span, axis=0)[::stride]
            ctx.append(np.moveaxis(c, -1, 1)[:, :h])
    if not hist:
        raise PredictorError(
            f"windows: no track spans {history_s:g} s + {horizon_s:g} s "
            f"({span} samples at {dt:g} s; all {skipped} tracks are shorter)"
        )
    return Windows(
        history=np.concatenate(hist),
        future=np.concatenate(fut),
        track_index=np.concatenate(index),
        tracks=tracks,
        dt=dt,
        skipped=skipped,
        context=np.concatenate(ctx) if with_context else None,
        context_names=names if with_context else (),
    )


def split_by_vehicle(
    tracks: Sequence[Track], test_fraction: float, seed: int
) -> tuple[list[Track], list[Track]]:
    """Deterministic seeded split: every track of a vehicle lands on the same side (train, test)."""
    if not 0.0 <= float(test_fraction) <= 1.0:
        raise PredictorError(f"test fraction {test_fraction!r}, expected between 0 and 1")
    vehicles = sorted({t.vehicle for t in tracks})
    n_test = int(round(float(test_fraction) * len(vehicles)))
    if 0.0 < test_fraction < 1.0:
        n_test = min(max(n_test, 1), len(vehicles) - 1)  # keep both sides non-empty
    order = np.random.default_rng(int(seed)).permutation(len(vehicles))
    test_vehicles = {vehicles[i] for i in order[:n_test]}
    train = [t for t in tracks if t.vehicle not in test_vehicles]
    test = [t for t in tracks if t.vehicle in test_vehicles]
    return train, test


def recording_windows(tracks: Sequence[Track]) -> list[int]:
    """Recording window of each track: tracks whose time spans overlap (transitively) share one.

    A recording of several separate time spans (as the NGSIM sample, several short spans hours
    apart) gives one window per span; a single continuous recording gives one window.
    """
    spans = sorted((float(t.t0), float(t.t0 + (len(t) - 1) * t.dt), i) for i, t in enumerate(tracks))
    out = [0] * len(tracks)
    window, end = -1, -np.inf
    for start, stop, i in spans:
        if start > end:
            window += 1
        end = max(end, stop)
        out[i] = window
    return out


def split_by_window(
    tracks: Sequence[Track], test_fraction: float, seed: int, min_windows: int = 5
) -> tuple[list[Track], list[Track]]:
    """Seeded split by recording window: no training track overlaps a test track's time span.

    With fewer than `min_windows` recording windows the recording is cut into `min_windows`
    equal time spans instead; a track is tested in the span holding its midpoint, and tracks
    that overlap a test span are kept out of training (so training never sees that traffic).
    """
    if not 0.0 < float(test_fraction) < 1.0:
        raise PredictorError(f"test fraction {test_fraction!r}, expected between 0 and 1 (exclusive)")
    tracks = list(tracks)
    groups = recording_windows(tracks)
    n = max(groups) + 1
    starts = np.array([t.t0 for t in tracks])
    stops = np.array([t.t0 + (len(t) - 1) * t.dt for t in tracks])
    if n < min_windows:
        lo, hi = float(starts.min()), float(stops.max())
        edges = np.linspace(lo, hi, min_windows + 1)
        mid = (starts + stops) / 2
        groups = list(np.clip(np.searchsorted(edges, mid, side="right") - 1, 0, min_windows - 1))
        n = min_windows
        span_of = [(edges[g], edges[g + 1]) for g in range(n)]
    else:
        span_of = [
            (starts[np.array(groups) == g].min(), stops[np.array(groups) == g].max()) for g in range(n)
        ]
    # Only spans that hold tracks can be held out (equal time spans over separate recordings can
    # be empty); with every span holding tracks this is the plain permutation of range(n).
    present = np.array(sorted(set(int(g) for g in groups)))
    n_test = min(max(int(round(float(test_fraction) * len(present))), 1), len(present) - 1)
    test_groups = set(np.random.default_rng(int(seed)).permutation(present)[:n_test].tolist())
    test = [t for t, g in zip(tracks, groups) if g in test_groups]
    train = []
    for t, a, b, g in zip(tracks, starts, stops, groups):
        if g in test_groups:
            continue
        if any(a <= span_of[h][1] and b >= span_of[h][0] for h in test_groups):
            continue  # overlaps a test span in time: its traffic is the test's
        train.append(t)
    return train, test
