"""Training driver: settings, the two loop orders, normalisation, progress bar, provenance.

Loop orders ("schedule"):
- "paper": Algorithm 1, vehicles outermost: every epoch on track 1, then every epoch on track 2...
- "interleaved": each epoch passes once over every track, in a fresh seeded random order.
An epoch is one pass over a track's differential samples (the paper's definition), so the two
orders perform the same number of updates.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from roguesim.predictor.errors import PredictorError
from roguesim.predictor.learning import kernel, targets_kernel
from roguesim.predictor.mnn import PARAM_NAMES, MNNParams
from roguesim.predictor.tracks import Track
from roguesim.predictor.windows import steps_for

SCHEDULES = ("paper", "interleaved")
NORMALISATIONS = ("off", "common", "axis")
HIDDEN_ERRORS = ("normalised", "metric")

# One kernel call handles about this many updates, so the progress bar refreshes a few times a
# second while the Python overhead stays negligible.
_CHUNK_UPDATES = 2_000_000


MODELS = ("paper", "horizon", "mnn")  # mnn: the sequence MNN (predictor.seqmnn, seqtrain)


# The paper network's compiled learning rule is straight-line code per hidden neuron
# (predictor.learning): its compile time grows with the square of the size.
MAX_UNROLLED_HIDDEN = 32


def _opt(default, help: str, choices: tuple | None = None, **extra):
    """A settings field with the help text (and choices) the `train` CLI is built from."""
    meta = {"help": help, **extra}
    if choices is not None:
        meta["choices"] = choices
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class TrainSettings:
    """Every knob of training; the one definition the `train` command's options are built from.

    Defaults are the measured choices for the paper network (see docs/results.md);
    `TrainSettings.for_model("horizon")` gives the horizon network's.
    """

    model: str = _opt(
        "paper",
        "network: paper (2-6-2, one step, rolled out), horizon, or mnn (the sequence MNN: neighbours, "
        "memory neurons over 3 s, K modes with spread; trained by Adam)",
        MODELS,
    )
    context: tuple[str, ...] = _opt(
        (), "horizon network: traffic-context inputs, comma separated (predictor.context)", sequence=True
    )
    inputs_from: str = _opt(
        "fixed",
        "horizon network: fixed (the --context inputs) or cv (chosen among --context, or among all "
        "when it is empty, by cross-validation on the training data grouped by recording window or "
        "episode)",
        ("fixed", "cv"),
    )
    horizon_s: float = _opt(5.0, "horizon network: how far ahead it predicts [s]")
    horizon_every_s: float = _opt(0.1, "horizon network: spacing of its output points [s]")
    hidden: int = _opt(6, "hidden neurons")
    eta: float = _opt(3e-5, "weight learning rate (paper: 4e-6 on raw metres)")
    eta_mem: float = _opt(0.1, "memory-coefficient learning rate eta' (paper: 4e-6)")
    epochs: int = _opt(1000, "passes over each track (paper: 100,000)")
    eta_schedule: str = _opt(
        "constant",
        "learning rates over training: constant (paper) or linear (decay to 0 by the last update, so "
        "the final weights are not fitted to the last tracks visited)",
        ("constant", "linear"),
    )
    schedule: str = _opt(
        "interleaved",
        "paper: vehicles outermost (Algorithm 1); interleaved: every epoch visits every vehicle",
        SCHEDULES,
    )
    normalise: str = _opt("axis", "input scaling: off (paper), common or per-axis RMS", NORMALISATIONS)
    activation_range: float | None = _opt(
        None, "fixed tanh range a in normalised units (overrides the factor)"
    )
    activation_factor: float = _opt(10.0, "tanh range a = factor x largest |normalised input|")
    hidden_error: str = _opt(
        "metric",
        "error propagated into the hidden layer: normalised (paper) or metric (weighted to metres)",
        HIDDEN_ERRORS,
    )
    warmup: int = _opt(10, "presentations of a track's first input before it")
    init_scale: float = _opt(0.1, "initial weights uniform in +-this")
    seed: int = _opt(0, "seed of the split, init and order")
    backend: str = _opt(
        "numba", "learning-rule implementation (numpy is the slow reference)", ("numba", "numpy")
    )

    def __post_init__(self) -> None:
        from roguesim.predictor.context import check_names

        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            kind = {"int": int, "float": float, "str": str}.get(str(f.type).split(" ")[0])
            if f.name == "activation_range" and value is None:
                continue
            if kind is int and (isinstance(value, bool) or not isinstance(value, (int, np.integer))):
                if not (isinstance(value, float) and value.is_integer()):
                    raise PredictorError(f"setting {f.name}: {value!r}, expected an integer")
            if kind is float and (isinstance(value, bool) or not isinstance(value, (int, float, np.number))):
                raise PredictorError(f"setting {f.name}: {value!r}, expected a number")
        object.__setattr__(self, "context", check_names(self.context, "setting context"))
        checks = [
            ("model", self.model in MODELS, f"one of {', '.join(MODELS)}"),
            ("hidden", 1 <= self.hidden <= 4096 and int(self.hidden) == self.hidden, "1..4096 (an integer)"),
            ("eta", math.isfinite(self.eta) and self.eta > 0, "> 0"),
            ("eta_mem", math.isfinite(self.eta_mem) and self.eta_mem >= 0, ">= 0"),
            ("epochs", self.epochs >= 1 and int(self.epochs) == self.epochs, ">= 1 (an integer)"),
            ("schedule", self.schedule in SCHEDULES, f"one of {', '.join(SCHEDULES)}"),
            ("normalise", self.normalise in NORMALISATIONS, f"one of {', '.join(NORMALISATIONS)}"),
            (
                "activation_range",
                self.activation_range is None
                or (math.isfinite(self.activation_range) and self.activation_range > 0),
                "> 0",
            ),
            (
                "activation_factor",
                math.isfinite(self.activation_factor) and self.activation_factor > 0,
                "> 0",
            ),
            ("hidden_error", self.hidden_error in HIDDEN_ERRORS, f"one of {', '.join(HIDDEN_ERRORS)}"),
            (
                "warmup",
                0 <= self.warmup <= 100_000 and int(self.warmup) == self.warmup,
                "0..100000 (an integer)",
            ),
            ("init_scale", math.isfinite(self.init_scale) and self.init_scale > 0, "> 0"),
            ("backend", self.backend in ("numba", "numpy"), "'numba' or 'numpy'"),
            (
                "hidden",
                not (self.model == "paper" and self.backend == "numba" and self.hidden > MAX_UNROLLED_HIDDEN),
                f"at most {MAX_UNROLLED_HIDDEN} for the paper network's compiled rule (it is unrolled per "
                f"hidden neuron: {self.hidden} would compile for minutes); use backend 'numpy' for more",
            ),
            ("horizon_s", math.isfinite(self.horizon_s) and 0 < self.horizon_s <= 60, "in (0, 60] seconds"),
            (
                "horizon_every_s",
                math.isfinite(self.horizon_every_s) and 0 < self.horizon_every_s <= self.horizon_s,
                "in (0, horizon_s]",
            ),
            ("context", self.model == "horizon" or not self.context, "empty for the paper network"),
            ("inputs_from", self.inputs_from in ("fixed", "cv"), "'fixed' or 'cv'"),
            ("eta_schedule", self.eta_schedule in ("constant", "linear"), "'constant' or 'linear'"),
            (
                "inputs_from",
                self.model == "horizon" or self.inputs_from == "fixed",
                "'fixed' for the paper network",
            ),
        ]
        for name, ok, expected in checks:
            if not ok:
                raise PredictorError(f"setting {name}: {getattr(self, name)!r}, expected {expected}")

    @classmethod
    def paper(cls, **overrides) -> TrainSettings:
        """The paper's protocol: raw metres, eta = eta' = 4e-6, 1e5 epochs, vehicles outermost."""
        base: dict[str, Any] = dict(
            eta=4e-6,
            eta_mem=4e-6,
            epochs=100_000,
            schedule="paper",
            normalise="off",
            hidden_error="normalised",
            warmup=10,
        )
        base.update(overrides)
        return cls(**base)

    @classmethod
    def for_model(cls, model: str = "paper", **overrides) -> TrainSettings:
        """The measured defaults of a network kind, with `overrides` applied."""
        base = dict(HORIZON_DEFAULTS) if model == "horizon" else {}
        base.update(overrides)
        return cls(model=model, **base)


# The horizon network's defaults (measured on NGSIM recording windows never trained on, see
# docs/results.md): the context the issue proposed plus the closing rate; 20 epochs with linearly
# decaying learning rates, because longer or constant-rate training fitted the training windows'
# traffic (and the last tracks visited) and lost on other recording windows.
HORIZON_DEFAULTS: dict = {
    "context": ("lead_dv", "lead_inv_gap", "lead_closing", "ahead_dv"),
    "hidden": 16,
    "eta": 1e-4,
    "eta_mem": 1e-2,
    "eta_schedule": "linear",
    "epochs": 20,
    "activation_factor": 10.0,
}


@dataclass
class TrainingData:
    """Every track's normalised differences back to back, as the kernels take them."""

    x: np.ndarray  # (N, 2) normalised differences
    starts: np.ndarray  # (n_tracks,) int64
    lengths: np.ndarray  # (n_tracks,) int64
    keys: list[str]
    scale: np.ndarray  # (2,) metres per normalised unit
    dt: float


def normalisation_scale(diffs: np.ndarray, mode: str) -> np.ndarray:
    """Per-axis scale (metres per unit) for a normalisation mode, from (N, 2) differences."""
    if mode == "off":
        return np.ones(2)
    rms = np.sqrt(np.mean(diffs * diffs, axis=0))
    if mode == "common":
        # One scale for both axes keeps the squared error proportional to the metric (metres).
        rms = np.full(2, float(np.sqrt(np.mean(diffs * diffs))))
    if not np.all(np.isfinite(rms)) or np.any(rms <= 0.0):
        raise PredictorError(f"training data: cannot normalise, RMS difference {rms.tolist()}")
    return rms


def prepare(tracks: Sequence[Track], normalise: str) -> TrainingData:
    """Stack the tracks' differences (tracks with fewer than 2 differences carry no update)."""
    usable = [t for t in tracks if len(t) >= 3]
    if not usable:
        raise PredictorError("training data: no track has at least 3 samples")
    dts = sorted({round(t.dt, 9) for t in usable})
    if len(dts) != 1:
        raise PredictorError(f"training data: tracks have different dt {dts}; train one rate")
    diffs = [t.differences() for t in usable]
    lengths = np.array([len(d) for d in diffs], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    raw = np.concatenate(diffs, axis=0)
    scale = normalisation_scale(raw, normalise)
    return TrainingData(
        x=np.ascontiguousarray(raw / scale),
        starts=starts,
        lengths=lengths,
        keys=[t.key for t in usable],
        scale=scale,
        dt=float(usable[0].dt),
    )


def visit_chunks(
    n_tracks: int,
    lengths: np.ndarray,
    epochs: int,
    schedule: str,
    seed: int,
    chunk_updates: int = _CHUNK_UPDATES,
) -> Iterator[np.ndarray]:
    """The order of track passes for a schedule, in chunks of about `chunk_updates` updates."""
    per_epoch = int(np.sum(lengths - 1))
    if schedule == "paper":
        for k in range(n_tracks):
            reps_per_chunk = max(1, chunk_updates // max(int(lengths[k]) - 1, 1))
            done = 0
            while done < epochs:
                reps = min(reps_per_chunk, epochs - done)
                yield np.full(reps, k, dtype=np.int64)
                done += reps
        return
    rng = np.random.default_rng(seed)
    epochs_per_chunk = max(1, chunk_updates // max(per_epoch, 1))
    done = 0
    while done < epochs:
        reps = min(epochs_per_chunk, epochs - done)
        yield np.concatenate([rng.permutation(n_tracks) for _ in range(reps)]).astype(np.int64)
        done += reps


def hidden_error_weights(scale: np.ndarray, mode: str) -> np.ndarray:
    """Per-output weights of the error propagated into the hidden layer (1, 1 = the paper)."""
    if mode == "normalised":
        return np.ones(2)
    # "metric": an error of one normalised unit on axis j is scale_j metres; weighting by
    # scale_j^2 (largest = 1) makes the hidden layer descend the squared error in metres.
    return (scale / np.max(scale)) ** 2


def activation_range(data: TrainingData, settings: TrainSettings) -> float:
    """The hidden activation range a (normalised units) for these data and settings."""
    if settings.activation_range is not None:
        return float(settings.activation_range)
    return float(settings.activation_factor * np.max(np.abs(data.x)))


def horizon_steps(settings: TrainSettings, dt: float) -> tuple[int, ...]:
    """The horizon network's output steps at the data's dt: every horizon_every_s up to horizon_s."""
    every = steps_for(settings.horizon_every_s, dt, "setting horizon_every_s")
    last = steps_for(settings.horizon_s, dt, "setting horizon_s")
    return tuple(range(every, last + 1, every))


@dataclass
class HorizonData:
    """Inputs, targets and which samples have a target, back to back per track (normalised)."""

    x: np.ndarray  # (N, I)
    y: np.ndarray  # (N, O)
    has_target: np.ndarray  # (N,) bool: the whole horizon lies inside the track
    starts: np.ndarray
    lengths: np.ndarray
    keys: list[str]
    in_scale: np.ndarray
    out_scale: np.ndarray
    dt: float


def horizon_targets(positions: np.ndarray, steps: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Per input row r (sample r + 1): displacement beyond constant velocity at each step, (T-1, O).

    Block j holds p[r + 1 + k] - p[r + 1] - k (p[r + 1] - p[r]) for k = steps[j]; rows whose horizon
    runs past the track are zero with has_target False.
    """
    P = np.asarray(positions, dtype=np.float64)
    T = len(P)
    u = np.diff(P, axis=0)
    K = int(max(steps))
    n_valid = max(T - 1 - K, 0)
    y = np.zeros((T - 1, 2 * len(steps)))
    for j, k in enumerate(steps):
        r = np.arange(n_valid)
        y[:n_valid, 2 * j : 2 * j + 2] = P[r + 1 + k] - P[r + 1] - k * u[r]
    has = np.zeros(T - 1, dtype=bool)
    has[:n_valid] = True
    return y, has


def _rms(values: np.ndarray, what: str) -> np.ndarray:
    """Per-column RMS as a normalisation scale (1 for an all-zero column)."""
    rms = np.sqrt(np.mean(values * values, axis=0))
    # A context input that is zero throughout (no interaction in these data) keeps scale 1.
    rms = np.where(rms > 0.0, rms, 1.0)
    if not np.all(np.isfinite(rms)):
        raise PredictorError(f"training data: cannot normalise the {what}")
    return rms


def prepare_horizon(tracks: Sequence[Track], settings: TrainSettings) -> HorizonData:
    """Stack inputs [own difference, context] and horizon targets of every usable track."""
    usable = [t for t in tracks if len(t) >= 3]
    if not usable:
        raise PredictorError("training data: no track has at least 3 samples")
    dts = sorted({round(t.dt, 9) for t in usable})
    if len(dts) != 1:
        raise PredictorError(f"training data: tracks have different dt {dts}; train one rate")
    dt = float(usable[0].dt)
    steps = horizon_steps(settings, dt)
    names = settings.context
    xs, ys, hs = [], [], []
    for t in usable:
        u = t.differences()
        if names:
            ctx = t.context_for(names)
            if ctx is None:
                raise PredictorError(
                    f"training data: track {t.key} has no context {list(names)} "
                    f"(it has {list(t.context_names) or 'none'})"
                )
            u = np.concatenate([u, ctx[1:]], axis=1)
        y, has = horizon_targets(t.positions, steps)
        xs.append(u)
        ys.append(y)
        hs.append(has)
    lengths = np.array([len(x) for x in xs], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    x, y, has = np.concatenate(xs), np.concatenate(ys), np.concatenate(hs)
    if not has.any():
        raise PredictorError(f"training data: no track is longer than the horizon {settings.horizon_s:g} s")
    in_scale = _rms(x, "inputs") if settings.normalise != "off" else np.ones(x.shape[1])
    if settings.normalise == "common":
        in_scale[:2] = np.sqrt(np.mean(x[:, :2] ** 2))
    out_scale = _rms(y[has], "targets") if settings.normalise != "off" else np.ones(y.shape[1])
    return HorizonData(
        x=np.ascontiguousarray(x / in_scale),
        y=np.ascontiguousarray(y / out_scale),
        has_target=has,
        starts=starts,
        lengths=lengths,
        keys=[t.key for t in usable],
        in_scale=in_scale,
        out_scale=out_scale,
        dt=dt,
    )


def _train_horizon(
    tracks: Sequence[Track], settings: TrainSettings, provenance: dict | None, progress: bool
) -> MNNParams:
    """Train the horizon network on whole tracks (settings.model "horizon"; docs/mnn.md)."""
    data = prepare_horizon(tracks, settings)
    a = (
        float(settings.activation_range)
        if settings.activation_range is not None
        else float(settings.activation_factor * np.max(np.abs(data.x)))
    )
    params = MNNParams.initial(
        settings.hidden,
        a,
        seed=settings.seed,
        init_scale=settings.init_scale,
        norm_scale=data.in_scale,
        dt=data.dt,
        inputs=("dx", "dy", *settings.context),
        horizon=horizon_steps(settings, data.dt),
        out_scale=data.out_scale,
    )
    arrays = params.arrays()
    fn = targets_kernel(settings.backend)
    hw = (
        np.ones(params.n_outputs)
        if settings.hidden_error == "normalised"
        else ((data.out_scale / np.max(data.out_scale)) ** 2)
    )
    fixed = (data.x, data.y, data.has_target, data.starts, data.lengths)
    fn(*[arr.copy() for arr in arrays], a, *fixed, np.zeros(0, np.int64), 0, 0.0, 0.0, hw, np.zeros(len(hw)))
    per_epoch = int(data.has_target.sum())
    bar = _progress_bar(per_epoch * settings.epochs, progress)
    done, started, last_rmse = 0, time.perf_counter(), float("nan")
    try:
        for order in visit_chunks(
            len(data.keys), data.lengths, settings.epochs, settings.schedule, settings.seed,
            chunk_updates=max(_CHUNK_UPDATES // max(params.n_outputs * settings.hidden // 12, 1), 1000),
        ):  # fmt: skip
            sse = np.zeros(params.n_outputs)
            f = _rate_factor(settings, done, per_epoch * settings.epochs)
            n = fn(
                *arrays,
                a,
                *fixed,
                order,
                int(settings.warmup),
                settings.eta * f,
                settings.eta_mem * f,
                hw,
                sse,
            )
            if not all(np.all(np.isfinite(arr)) for arr in arrays):
                raise PredictorError(
                    f"training diverged after {done + n} updates (non-finite weights); "
                    f"lower eta ({settings.eta}) or eta_mem ({settings.eta_mem})"
                )
            done += n
            # Running loss: RMSE in metres of the last horizon point over this chunk.
            last_rmse = float(np.sqrt(np.sum((sse * data.out_scale**2)[-2:]) / max(n, 1)))
            if bar is not None:
                bar.update(n)
                bar.set_postfix(loss=f"{last_rmse:.3f} m")
    finally:
        if bar is not None:
            bar.close()
    recorded = _recorded(settings)
    recorded.update(
        updates=done,
        seconds=round(time.perf_counter() - started, 3),
        final_horizon_rmse=last_rmse,
        a=a,
        norm_scale=data.in_scale.tolist(),
    )
    prov = _train_provenance(provenance, data.keys, tracks, data.dt)
    return params.replace(**dict(zip(PARAM_NAMES, arrays)), settings=recorded, provenance=prov)


def _rate_factor(settings: TrainSettings, done: int, total: int) -> float:
    """Learning-rate multiplier for the chunk starting after `done` of `total` updates."""
    if settings.eta_schedule == "constant" or total <= 0:
        return 1.0
    return max(1.0 - done / total, 0.0)


def _recorded(settings: TrainSettings) -> dict:
    """The settings as plain JSON, for the weights file."""
    out = dataclasses.asdict(settings)
    out["context"] = list(settings.context)
    return out


def train_mnn(
    tracks: Sequence[Track],
    settings: TrainSettings | None = None,
    *,
    provenance: dict | None = None,
    progress: bool = True,
    initial: MNNParams | None = None,
) -> MNNParams:
    """Train a network on whole tracks with the paper's per-sample rule; returns new parameters.

    settings.model "paper": the paper network, teacher-forced one-step targets; "horizon": the
    horizon network with settings.context inputs, targets the whole horizon (docs/mnn.md).
    """
    settings = settings or TrainSettings()
    if settings.model == "horizon":
        if initial is not None:
            raise PredictorError("train_mnn: initial weights are supported for the paper network only")
        return _train_horizon(tracks, settings, provenance, progress)
    data = prepare(tracks, settings.normalise)
    params = _paper_start(data, settings, initial)
    arrays = params.arrays()
    fn = kernel(settings.backend, settings.hidden)
    hidden_weight = hidden_error_weights(data.scale, settings.hidden_error)
    _compile_paper(fn, arrays, params, data, hidden_weight)
    done, last_rmse, seconds = _paper_epochs(fn, arrays, params, data, settings, hidden_weight, progress)
    recorded = _recorded(settings)
    recorded.update(
        updates=done,
        seconds=round(seconds, 3),
        final_one_step_rmse=last_rmse,
        a=params.a,
        norm_scale=data.scale.tolist(),
    )
    prov = _train_provenance(provenance, data.keys, tracks, data.dt)
    return params.replace(**dict(zip(PARAM_NAMES, arrays)), settings=recorded, provenance=prov)


def _paper_start(data: TrainingData, settings: TrainSettings, initial: MNNParams | None) -> MNNParams:
    """The paper network's starting parameters: fresh ones, or `initial` with the data's scale."""
    if initial is None:
        return MNNParams.initial(
            settings.hidden,
            activation_range(data, settings),
            seed=settings.seed,
            init_scale=settings.init_scale,
            norm_scale=data.scale,
            dt=data.dt,
        )
    if initial.hidden_size != settings.hidden:
        raise PredictorError(
            f"initial weights have hidden size {initial.hidden_size}, settings say {settings.hidden}"
        )
    return initial.replace(norm_scale=data.scale, dt=data.dt)


def _compile_paper(
    fn: Callable, arrays: list[np.ndarray], params: MNNParams, data: TrainingData, hidden_weight: np.ndarray
) -> None:
    """Compile the kernel (numba, first use in this process) on copies, before the clock starts."""
    fn(
        *[arr.copy() for arr in arrays],
        params.a,
        data.x,
        data.starts,
        data.lengths,
        np.zeros(0, dtype=np.int64),
        0,
        0.0,
        0.0,
        hidden_weight,
        np.zeros(2),
    )


def _paper_epochs(
    fn: Callable,
    arrays: list[np.ndarray],
    params: MNNParams,
    data: TrainingData,
    settings: TrainSettings,
    hidden_weight: np.ndarray,
    progress: bool,
) -> tuple[int, float, float]:
    """Run every epoch's chunks in place on `arrays`: updates done, last chunk's RMSE (m), seconds."""
    total = int(np.sum(data.lengths - 1)) * settings.epochs
    bar = _progress_bar(total, progress)
    done, started = 0, time.perf_counter()
    last_rmse = float("nan")
    try:
        for order in visit_chunks(
            len(data.keys), data.lengths, settings.epochs, settings.schedule, settings.seed
        ):
            chunk_sse = np.zeros(2)
            f = _rate_factor(settings, done, total)
            n = fn(
                *arrays,
                params.a,
                data.x,
                data.starts,
                data.lengths,
                order,
                int(settings.warmup),
                float(settings.eta) * f,
                float(settings.eta_mem) * f,
                hidden_weight,
                chunk_sse,
            )
            if not all(np.all(np.isfinite(arr)) for arr in arrays):
                raise PredictorError(
                    f"training diverged after {done + n} updates (non-finite weights); "
                    f"lower eta ({settings.eta}) or eta_mem ({settings.eta_mem})"
                )
            done += n
            # Running loss: one-step RMSE in metres over this chunk.
            last_rmse = float(np.sqrt(np.sum(chunk_sse * data.scale**2) / max(n, 1)))
            if bar is not None:
                bar.update(n)
                bar.set_postfix(loss=f"{last_rmse:.4f} m")
    finally:
        if bar is not None:
            bar.close()
    return done, last_rmse, time.perf_counter() - started


def _train_provenance(
    provenance: dict | None, keys: Sequence[str], tracks: Sequence[Track], dt: float
) -> dict:
    """The caller's provenance with the training keys, vehicles and dt filled in where absent."""
    prov = dict(provenance or {})
    prov.setdefault("train_keys", list(keys))
    prov.setdefault("train_vehicles", sorted({t.vehicle for t in tracks}))
    prov.setdefault("dt", dt)
    return prov


def _progress_bar(total: int, enabled: bool):
    """A tqdm bar over `total` updates, or None when disabled."""
    if not enabled:
        return None
    from tqdm import tqdm

    # On stderr, only on a terminal and only once training has run 2 s.
    return tqdm(
        total=total,
        unit="upd",
        unit_scale=True,
        desc="train",
        smoothing=0.1,
        mininterval=0.5,
        delay=2.0,
        file=sys.stderr,
        disable=not sys.stderr.isatty(),
    )
