"""Training the sequence MNN: feature windows, the validation split, size selection, references.

`Recording` pairs a table of every vehicle's rows (`features.FrameTable`) with the tracks to
predict (each track's meta["rows"] = [start, stop) of its rows in the table). `feature_windows`
gives the same windows `windows.make_windows` gives (so every baseline scores the same windows)
plus each window's input sequence. `train_seq` splits the training tracks again by episode or
recording window for early stopping and for choosing the hidden size (and the number of modes)
by validation loss, trains with `seqmnn.fit`, and fits the references stored beside the network:
a ridge regression on the same inputs and the Gaussian spread of constant velocity (and of the
ridge) per horizon step, both on the training windows.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from roguesim.predictor.errors import PredictorError
from roguesim.predictor.features import FeatureConfig, FrameTable, Road, frames_features
from roguesim.predictor.seqmnn import FitResult, FitSettings, SeqMNN, fit
from roguesim.predictor.tracks import Track
from roguesim.predictor.windows import HORIZON_S, Windows, make_windows, recording_windows, steps_for


@dataclass
class Recording:
    """Every vehicle's rows (`table`) and the tracks to predict, with their rows in the table."""

    table: FrameTable
    tracks: list[Track]
    road: Road

    def __post_init__(self) -> None:
        for t in self.tracks:
            rows = t.meta.get("rows")
            if not (isinstance(rows, (list, tuple)) and len(rows) == 2 and rows[1] - rows[0] == len(t)):
                raise PredictorError(f"recording: track {t.key} has no meta['rows'] of its {len(t)} rows")


@dataclass
class SeqWindows:
    """Windows (as make_windows gives them) and each window's input sequence (n, T, F)."""

    windows: Windows
    seq: np.ndarray

    def __len__(self) -> int:
        return len(self.windows)


def feature_windows(
    recording: Recording, tracks: Sequence[Track], config: FeatureConfig, stride: int = 1
) -> SeqWindows:
    """make_windows(tracks, config.history_s, 5 s, stride) and the input sequence of each window."""
    tracks = list(tracks)
    windows = make_windows(tracks, config.history_s, HORIZON_S, stride)
    dt = windows.dt
    h, f = windows.history.shape[1], windows.future.shape[1]
    step = config.stride(dt)
    T = config.seq_steps
    if (T - 1) * step > h - 1:
        raise PredictorError(f"features: {T} samples every {step} frames do not fit in {h} known samples")
    ends, rows_needed = [], []
    for t in tracks:
        if len(t) < h + f:
            continue
        r0 = int(t.meta["rows"][0])
        starts = np.arange(0, len(t) - (h + f) + 1, stride)
        ends.append(r0 + starts + h - 1)
        rows_needed.append(np.arange(r0, r0 + len(t)))
    end = np.concatenate(ends)
    if len(end) != len(windows):  # pragma: no cover - the same loop as make_windows
        raise PredictorError("features: windows and sequences disagree")
    rows = np.unique(np.concatenate(rows_needed))
    feats = frames_features(recording.table, rows, recording.road)
    position = np.full(len(recording.table), -1, np.int64)
    position[rows] = np.arange(len(rows))
    offs = (np.arange(T) - (T - 1)) * step
    return SeqWindows(windows, feats[position[end[:, None] + offs[None, :]]])


def knot_steps(dt: float, knot_s: float = 0.5, horizon_s: float = HORIZON_S) -> tuple[int, ...]:
    """The output knots in data steps: every knot_s up to horizon_s."""
    every = steps_for(knot_s, dt, "knot spacing")
    last = steps_for(horizon_s, dt, "horizon")
    return tuple(range(every, last + 1, every))


def cv_offsets(windows: Windows, steps: Sequence[int]) -> np.ndarray:
    """Truth beyond constant velocity (n, len(steps), 2) at the given future steps."""
    k = np.asarray(steps)
    last = windows.history[:, -1]
    u = last - windows.history[:, -2]
    return windows.future[:, k - 1] - last[:, None] - k[None, :, None] * u[:, None]


def group_of(tracks: Sequence[Track]) -> np.ndarray:
    """Per track its split group: the dataset episode, else the recording window."""
    if all("episode" in t.meta for t in tracks):
        return np.array([int(t.meta["episode"]) for t in tracks])
    return np.asarray(recording_windows(tracks))


def validation_split(
    tracks: Sequence[Track], fraction: float, seed: int
) -> tuple[list[Track], list[Track], str]:
    """(fit, validation, how): whole groups (episodes / recording windows) held out for validation.

    With a single group (one episode) the vehicles are split instead, and `how` says so.
    """
    tracks = list(tracks)
    groups = group_of(tracks)
    unique = np.unique(groups)
    rng = np.random.default_rng(seed)
    if len(unique) >= 2:
        # Whole groups in a seeded order until they hold `fraction` of the samples (groups differ
        # in size: NGSIM's recording windows hold from a dozen to hundreds of windows).
        size = {g: sum(len(t) for t, gg in zip(tracks, groups) if gg == g) for g in unique.tolist()}
        total = sum(size.values())
        val_groups: set = set()
        for g in rng.permutation(unique).tolist():
            if len(val_groups) == len(unique) - 1 or sum(size[v] for v in val_groups) >= fraction * total:
                break
            val_groups.add(g)
        fit_t = [t for t, g in zip(tracks, groups) if g not in val_groups]
        val_t = [t for t, g in zip(tracks, groups) if g in val_groups]
        return fit_t, val_t, f"{len(val_groups)} of {len(unique)} episodes / recording windows"
    vehicles = sorted({t.vehicle for t in tracks})
    n_val = min(max(int(round(fraction * len(vehicles))), 1), len(vehicles) - 1)
    chosen = {vehicles[i] for i in rng.permutation(len(vehicles))[:n_val]}
    return (
        [t for t in tracks if t.vehicle not in chosen],
        [t for t in tracks if t.vehicle in chosen],
        f"{n_val} of {len(vehicles)} vehicles (one episode / recording window only)",
    )


@dataclass(frozen=True)
class SeqSettings:
    """Everything that defines a sequence-MNN training run."""

    hidden: tuple[int, ...] = (64, 128)  # candidates, chosen by validation loss
    modes: tuple[int, ...] = (6,)
    knot_s: float = 0.5
    seq_dt: float = 0.2
    train_stride_s: float = 0.2  # seconds between two training windows of a track
    val_fraction: float = 0.2
    fit: FitSettings = FitSettings()

    def to_json(self) -> dict:
        """Plain JSON (recorded in the weights file)."""
        out = dataclasses.asdict(self)
        out["hidden"], out["modes"] = list(self.hidden), list(self.modes)
        return out


def standardise(seq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-feature mean and standard deviation over every window and sample (std floored at 1e-3)."""
    flat = seq.reshape(-1, seq.shape[-1])
    return flat.mean(axis=0), np.maximum(flat.std(axis=0), 1e-3)


def train_seq(
    recording: Recording,
    tracks: Sequence[Track],
    settings: SeqSettings = SeqSettings(),
    *,
    provenance: dict | None = None,
    echo: Callable[[str], None] | None = None,
) -> SeqMNN:
    """Train on `tracks` (the training side): validation split, size selection, references."""
    echo = echo or (lambda s: None)
    tracks = [t for t in tracks if len(t) >= 3]
    if not tracks:
        raise PredictorError("training data: no track")
    dt = tracks[0].dt
    config = FeatureConfig(seq_dt=settings.seq_dt, road=recording.road)
    data = _seq_data(recording, tracks, settings, config)
    fw, vw = data.fit, data.val
    echo(f"training windows {len(fw)}, validation windows {len(vw)} (held out: {data.how})")
    res, fs, trials = _select_size(data, settings, echo)
    refs = _seq_references(data, dt)
    recorded = settings.to_json()
    recorded.update(
        chosen={"hidden": fs.hidden, "modes": fs.modes},
        trials=trials,
        trace=res.trace,
        validation=data.how,
        seconds=round(sum(t["s"] for t in trials), 1),
        windows={"fit": len(fw), "validation": len(vw)},
    )
    prov = dict(provenance or {})
    prov.setdefault("train_vehicles", sorted({t.vehicle for t in tracks}))
    prov.setdefault("dt", dt)
    model = SeqMNN(
        params=res.params,
        x_mean=data.x_mean,
        x_scale=data.x_scale,
        y_scale=data.y_scale,
        knots=data.knots,
        modes=fs.modes,
        dt=dt,
        features=config,
        settings=recorded,
        provenance=prov,
        references=refs,
    )
    scale = calibrate_spread(model, vw.seq, data.y_val)
    model.settings["sigma_scale"] = scale.tolist()
    return dataclasses.replace(model, sigma_scale=scale)


def train_seq_split(
    recording: Recording,
    sources: list,
    settings: SeqSettings,
    split: str,
    test_fraction: float,
    seed: int,
    echo: Callable[[str], None] | None = None,
) -> SeqMNN:
    """What `roguesim train --model mnn` does: hold out `test_fraction` of the vehicles (or
    recording windows), train on the rest, record the split in the provenance."""
    from roguesim.predictor.protocol import split_with_provenance

    train, _, provenance = split_with_provenance(recording.tracks, split, test_fraction, seed, sources)
    return train_seq(recording, train, settings, provenance=provenance, echo=echo)


@dataclass(frozen=True)
class _SeqData:
    """train_seq's fit and validation windows, their targets and the scales both are given in."""

    fit: SeqWindows
    val: SeqWindows
    how: str  # what the validation split held out
    knots: tuple[int, ...]
    y_fit: np.ndarray
    y_val: np.ndarray
    x_mean: np.ndarray
    x_scale: np.ndarray
    y_scale: np.ndarray


def _seq_data(
    recording: Recording, tracks: list[Track], settings: SeqSettings, config: FeatureConfig
) -> _SeqData:
    """Split the tracks for validation and build both sides' windows, targets and scales."""
    dt = tracks[0].dt
    stride = max(1, int(round(settings.train_stride_s / dt)))
    fit_t, val_t, how = validation_split(tracks, settings.val_fraction, settings.fit.seed)
    fw = feature_windows(recording, fit_t, config, stride)
    vw = feature_windows(recording, val_t, config, stride)
    knots = knot_steps(dt, settings.knot_s)
    y_fit, y_val = cv_offsets(fw.windows, knots), cv_offsets(vw.windows, knots)
    x_mean, x_scale = standardise(fw.seq)
    y_scale = np.maximum(np.sqrt(np.mean(y_fit**2, axis=0)), 1e-3)  # (knots, 2)
    return _SeqData(fw, vw, how, knots, y_fit, y_val, x_mean, x_scale, y_scale)


def _select_size(
    data: _SeqData, settings: SeqSettings, echo: Callable[[str], None]
) -> tuple[FitResult, FitSettings, list[dict]]:
    """Fit every (hidden, modes) of the settings; the lowest validation loss's result, and each trial."""
    xs = (data.fit.seq - data.x_mean) / data.x_scale
    xv = (data.val.seq - data.x_mean) / data.x_scale
    ys, yv = data.y_fit / data.y_scale, data.y_val / data.y_scale
    best = None
    trials = []
    for H in settings.hidden:
        for K in settings.modes:
            fs = dataclasses.replace(settings.fit, hidden=int(H), modes=int(K))
            res = fit(
                xs,
                ys,
                xv,
                yv,
                fs,
                progress=lambda r: echo(
                    f"    epoch {r['epoch']}: training loss {r['train_loss']:.4f}, "
                    f"validation {r['val_loss']:.4f}"
                ),
            )
            trials.append(
                {
                    "hidden": H,
                    "modes": K,
                    "val_loss": res.val_loss,
                    "epochs": res.best_epoch,
                    "s": round(res.seconds, 1),
                }
            )
            echo(
                f"  hidden {H}, modes {K}: validation loss {res.val_loss:.4f} "
                f"(best epoch {res.best_epoch}, {res.seconds:.0f} s)"
            )
            if best is None or res.val_loss < best[0].val_loss:
                best = (res, fs)
    assert best is not None
    return best[0], best[1], trials


def _seq_references(data: _SeqData, dt: float) -> dict:
    """The ridge and Gaussian references, fitted on every training window (fit and validation)."""
    fw, vw = data.fit, data.val
    all_w = SeqWindows(
        dataclasses.replace(fw.windows), np.concatenate([fw.seq, vw.seq])
    )  # references see every training window
    y_all = np.concatenate([data.y_fit, data.y_val])
    penalty = choose_ridge_penalty(fw.seq, data.y_fit, vw.seq, data.y_val, data.x_mean, data.x_scale)
    return fit_references(all_w.seq, y_all, data.x_mean, data.x_scale, data.knots, dt, penalty)


SPREAD_GRID = np.exp(np.linspace(-1.0, 1.5, 26))  # factors e^-1 .. e^1.5 tried on the spread


def calibrate_spread(model: SeqMNN, seq_val: np.ndarray, y_val: np.ndarray) -> np.ndarray:
    """Per knot and axis the factor on the predicted spread with the lowest validation NLL (2-D).

    The network is fitted on the training windows, so its spreads are too narrow on new ones;
    the factors are chosen on the validation windows (two rounds of one axis at a time over
    SPREAD_GRID). y_val (n, knots, 2): the validation truth beyond constant velocity, metres.
    """
    from roguesim.predictor.metrics import log_density

    mu, sigma, probs = dataclasses.replace(model, sigma_scale=None).outputs(seq_val)
    scale = np.ones((len(model.knots), 2))
    for j in range(len(model.knots)):
        for _ in range(2):
            for axis in range(2):
                best, best_nll = scale[j, axis], np.inf
                for f in SPREAD_GRID:
                    trial = scale[j].copy()
                    trial[axis] = f
                    nll = -np.mean(log_density(y_val[:, j], mu[:, :, j], sigma[:, :, j] * trial, probs))
                    if nll < best_nll:
                        best, best_nll = f, nll
                scale[j, axis] = best
    return scale


RIDGE_PENALTIES = (1e-3, 1e-2, 1e-1, 1.0, 10.0)  # relative to the mean squared standardised feature


def _ridge_design(seq: np.ndarray, x_mean: np.ndarray, x_scale: np.ndarray) -> np.ndarray:
    """The ridge's design matrix: standardised, flattened sequences and an intercept column."""
    X = ((seq - x_mean) / x_scale).reshape(len(seq), -1)
    return np.concatenate([X, np.ones((len(X), 1))], axis=1)


def choose_ridge_penalty(seq, y, seq_val, y_val, x_mean, x_scale) -> float:
    """The RIDGE_PENALTIES entry with the lowest validation error (metres squared, every knot)."""
    X, Xv = _ridge_design(seq, x_mean, x_scale), _ridge_design(seq_val, x_mean, x_scale)
    Y, Yv = y.reshape(len(y), -1), y_val.reshape(len(y_val), -1)
    G, B = X.T @ X, X.T @ Y
    errors = [
        float(np.mean((Xv @ np.linalg.solve(G + lam * len(X) * np.eye(len(G)), B) - Yv) ** 2))
        for lam in RIDGE_PENALTIES
    ]
    return float(RIDGE_PENALTIES[int(np.argmin(errors))])


def fit_references(
    seq: np.ndarray,
    y: np.ndarray,
    x_mean: np.ndarray,
    x_scale: np.ndarray,
    knots: Sequence[int],
    dt: float,
    penalty: float = 1e-2,
) -> dict:
    """The ridge on the same inputs (flattened sequence, with an intercept) and Gaussian spreads.

    cv_sigma / ridge_sigma (knots, 2): RMS of constant velocity's / the ridge's error per knot and
    axis on the training windows (a zero-mean Gaussian spread for their NLL and coverage).
    """
    X = _ridge_design(seq, x_mean, x_scale)
    Y = y.reshape(len(y), -1)
    G = X.T @ X + penalty * len(X) * np.eye(X.shape[1])
    coef = np.linalg.solve(G, X.T @ Y)
    resid = (Y - X @ coef).reshape(y.shape)
    return {
        "seq_ridge": {"coef": coef.tolist(), "penalty": penalty},
        "cv_sigma": np.sqrt(np.mean(y**2, axis=0)).tolist(),
        "ridge_sigma": np.sqrt(np.mean(resid**2, axis=0)).tolist(),
        "knots": list(knots),
        "dt": dt,
    }


def interpolate_knots(values: np.ndarray, knots: Sequence[int], steps: int) -> np.ndarray:
    """(..., knots, 2) values at the knots -> (..., steps, 2) on steps 1..steps (0 at step 0)."""
    grid = np.array((0, *knots), dtype=np.float64)
    k = np.arange(1, int(steps) + 1, dtype=np.float64)
    if k[-1] > grid[-1] + 1e-9:
        raise PredictorError(f"knots reach {grid[-1]:g} steps, {steps} asked")
    hi = np.searchsorted(grid, k)
    lo = hi - 1
    frac = ((k - grid[lo]) / (grid[hi] - grid[lo]))[:, None]
    v = np.concatenate([np.zeros((*values.shape[:-2], 1, 2)), values], axis=-2)
    return v[..., lo, :] * (1.0 - frac) + v[..., hi, :] * frac


def ridge_predict(model: SeqMNN, sw: SeqWindows, steps: int) -> np.ndarray:
    """The stored ridge's positions (n, steps, 2) on these windows."""
    coef = np.asarray(model.references["seq_ridge"]["coef"])
    X = _ridge_design(sw.seq, model.x_mean, model.x_scale)
    off = (X @ coef).reshape(len(X), len(model.knots), 2)
    w = sw.windows
    last = w.history[:, -1]
    u = last - w.history[:, -2]
    k = np.arange(1, steps + 1, dtype=np.float64)[None, :, None]
    return last[:, None] + k * u[:, None] + interpolate_knots(off, model.knots, steps)
