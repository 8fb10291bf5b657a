"""The Memory Neuron Network: parameters, per-vehicle memory state, the forward step and its uses.

The equations, the learning rule and how each open point of the paper is read are in
docs/mnn.md. Three layers (input i: I neurons, hidden h: H neurons, output L: O linear neurons);
every neuron j of layer l has a memory neuron

    v_j^l(t) = alpha_j^l * n_j^l(t-1) + (1 - alpha_j^l) * v_j^l(t-1)

and the hidden activation is the scaled tanh g(z) = a * tanh(z / a) (unit slope at 0, range +-a).
There are no biases. Parameters (`MNNParams`) are immutable and separate from the memory state
(`MNNState`, one row per vehicle), so one trained network runs any number of vehicles at once.

Two kinds of network share these equations (docs/mnn.md, "Two networks"):
- "paper": the paper's network, n_in = n_out = 2, inputs the vehicle's own (x, y) difference, output the
  next difference, rolled out with outputs fed back as inputs (`mnn_rollout`);
- "horizon": n_in inputs (own difference plus traffic context, `MNNParams.inputs`), n_out = 2 K outputs:
  the displacement at K horizon steps (`MNNParams.horizon`) beyond constant velocity, all at once.

The network works in normalised units: inputs x / norm_scale, outputs y / out_scale (the paper
network feeds outputs back, so there out_scale = norm_scale). There is deliberately no offset: a
bias-free network then keeps zero as the state it settles to on zero input.

This module is the NumPy reference; `predictor.kernels` holds the one compiled roll-out kernel,
tested equal to `mnn_rollout`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from roguesim.predictor.errors import PredictorError

N_IO = 2  # the paper network's inputs and outputs: the (x, y) position difference
OWN_INPUTS = ("dx", "dy")  # every network's first two inputs: the vehicle's own difference [m]
# Parameter arrays in a fixed order: what the learning kernels take, what a weights file holds.
PARAM_NAMES = ("W_i", "F_i", "W_h", "F_h", "alpha_i", "alpha_h", "alpha_L", "beta")
MEMORY_NAMES = ("alpha_i", "alpha_h", "alpha_L", "beta")  # coefficients kept in [0, 1]
# One vehicle's memory-state row: last outputs n and memories v of the input, hidden, output layer.
STATE_PARTS = ("n_i", "v_i", "n_h", "v_h", "n_L", "v_L")
KINDS = ("paper", "horizon")


def param_shapes(inputs: int, hidden: int, outputs: int) -> dict[str, tuple[int, ...]]:
    """Shape of every parameter array for I inputs, H hidden and n_out output neurons."""
    n_in, H, n_out = int(inputs), int(hidden), int(outputs)
    return {
        "W_i": (n_in, H),
        "F_i": (n_in, H),
        "W_h": (H, n_out),
        "F_h": (H, n_out),
        "alpha_i": (n_in,),
        "alpha_h": (H,),
        "alpha_L": (n_out,),
        "beta": (n_out,),
    }


def state_slices(inputs: int, hidden: int, outputs: int) -> dict[str, slice]:
    """Column slices of the state row [n_i, v_i, n_h, v_h, n_L, v_L] (the one definition)."""
    widths = (inputs, inputs, hidden, hidden, outputs, outputs)
    out, start = {}, 0
    for name, width in zip(STATE_PARTS, widths):
        out[name] = slice(start, start + int(width))
        start += int(width)
    return out


def _frozen(value: Any, name: str, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.array(value, dtype=np.float64)
    if arr.shape != shape:
        raise PredictorError(f"parameter {name}: shape {arr.shape}, expected {shape}")
    if not np.all(np.isfinite(arr)):
        raise PredictorError(f"parameter {name}: contains a non-finite value")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class MNNParams:
    """One trained (or initial) network: weights, memory coefficients, activation range, units."""

    W_i: np.ndarray  # (n_in, H) input -> hidden
    F_i: np.ndarray  # (n_in, H) input memory -> hidden
    W_h: np.ndarray  # (H, O) hidden -> output
    F_h: np.ndarray  # (H, O) hidden memory -> output
    alpha_i: np.ndarray  # (n_in,)
    alpha_h: np.ndarray  # (H,)
    alpha_L: np.ndarray  # (O,)
    beta: np.ndarray  # (O,) output memory -> its own output neuron
    a: float  # activation range of the hidden tanh, in normalised units
    norm_scale: np.ndarray = None  # type: ignore[assignment]  # (n_in,) input units; None: ones
    dt: float = 0.05  # seconds per sample of the data the network was trained on
    settings: dict = field(default_factory=dict)  # training settings (see predictor.train)
    provenance: dict = field(default_factory=dict)  # where the training data came from
    inputs: tuple[str, ...] = OWN_INPUTS  # names of the n_in inputs (predictor.context)
    horizon: tuple[int, ...] = ()  # "horizon" kind: the K horizon steps; () = the paper network
    out_scale: np.ndarray = None  # type: ignore[assignment]  # (n_out,) output units; None: norm_scale or ones
    references: dict = field(default_factory=dict)  # reference models fitted alongside (plain JSON)

    def __post_init__(self) -> None:
        inputs = tuple(str(s) for s in self.inputs)
        horizon = tuple(int(k) for k in self.horizon)
        if inputs[:2] != OWN_INPUTS or len(set(inputs)) != len(inputs):
            raise PredictorError(f"parameter inputs: {list(inputs)}, expected 'dx', 'dy' first, no repeats")
        if any(k < 1 for k in horizon) or list(horizon) != sorted(set(horizon)):
            raise PredictorError(f"parameter horizon: {list(horizon)}, expected increasing steps >= 1")
        if not horizon and inputs != OWN_INPUTS:
            raise PredictorError(
                f"parameter inputs: {list(inputs)}; the paper network (no horizon) feeds its outputs "
                f"back and takes only {list(OWN_INPUTS)}"
            )
        object.__setattr__(self, "inputs", inputs)
        object.__setattr__(self, "horizon", horizon)
        n_in = len(inputs)
        n_out = 2 * len(horizon) if horizon else N_IO
        W_i = np.asarray(self.W_i)
        if W_i.ndim != 2 or W_i.shape[0] != n_in or W_i.shape[1] < 1:
            raise PredictorError(f"parameter W_i: shape {W_i.shape}, expected ({n_in}, H) with H >= 1")
        H = W_i.shape[1]
        for name, shape in param_shapes(n_in, H, n_out).items():
            object.__setattr__(self, name, _frozen(getattr(self, name), name, shape))
        norm = np.ones(n_in) if self.norm_scale is None else self.norm_scale
        object.__setattr__(self, "norm_scale", _frozen(norm, "norm_scale", (n_in,)))
        if self.out_scale is None:
            out = self.norm_scale if not horizon else np.ones(n_out)
        else:
            out = self.out_scale
        object.__setattr__(self, "out_scale", _frozen(out, "out_scale", (n_out,)))
        if not horizon and not np.array_equal(self.out_scale, self.norm_scale):
            raise PredictorError(
                "parameter out_scale: the paper network feeds outputs back; must equal norm_scale"
            )
        for name in MEMORY_NAMES:
            arr = getattr(self, name)
            bad = arr[(arr < 0.0) | (arr > 1.0)]
            if bad.size:
                raise PredictorError(
                    f"parameter {name}: value {float(bad[0])!r} outside [0, 1] (stability condition)"
                )
        for name in ("a", "dt"):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value <= 0.0:
                raise PredictorError(f"parameter {name}: {value!r}, expected a positive number")
            object.__setattr__(self, name, value)
        for name in ("norm_scale", "out_scale"):
            if np.any(getattr(self, name) <= 0.0):
                raise PredictorError(f"parameter {name}: {getattr(self, name).tolist()}, expected > 0")
        object.__setattr__(self, "settings", dict(self.settings))
        object.__setattr__(self, "provenance", dict(self.provenance))
        object.__setattr__(self, "references", dict(self.references))

    @property
    def kind(self) -> str:
        """ "paper" (one step, rolled out) or "horizon" (the whole horizon at once)."""
        return "horizon" if self.horizon else "paper"

    @property
    def n_inputs(self) -> int:
        """Number of input neurons I."""
        return int(self.W_i.shape[0])

    @property
    def n_outputs(self) -> int:
        """Number of output neurons O."""
        return int(self.W_h.shape[1])

    @property
    def hidden_size(self) -> int:
        """Number of hidden neurons H."""
        return int(self.W_i.shape[1])

    @property
    def sizes(self) -> tuple[int, int, int]:
        """(I, H, O)."""
        return self.n_inputs, self.hidden_size, self.n_outputs

    @property
    def context_inputs(self) -> tuple[str, ...]:
        """The traffic-context inputs (every input after the own difference)."""
        return self.inputs[2:]

    @property
    def state_size(self) -> int:
        """Width of one vehicle's memory-state row."""
        n_in, H, n_out = self.sizes
        return 2 * (n_in + H + n_out)

    @cached_property
    def slices(self) -> dict[str, slice]:
        """Column slices of this network's state row."""
        return state_slices(*self.sizes)

    @property
    def warmup(self) -> int:
        """How many times the first observed input is presented before the real sequence."""
        return int(self.settings.get("warmup", 0))

    def arrays(self) -> list[np.ndarray]:
        """Writable copies of the parameter arrays in PARAM_NAMES order (what the kernels take)."""
        return [np.array(getattr(self, name)) for name in PARAM_NAMES]

    @classmethod
    def initial(
        cls,
        hidden: int = 6,
        a: float = 4.0,
        *,
        seed: int = 0,
        init_scale: float = 0.1,
        norm_scale: Sequence[float] | np.ndarray | None = None,
        dt: float = 0.05,
        settings: dict | None = None,
        provenance: dict | None = None,
        inputs: Sequence[str] = OWN_INPUTS,
        horizon: Sequence[int] = (),
        out_scale: Sequence[float] | np.ndarray | None = None,
    ) -> MNNParams:
        """A fresh network: small uniform random weights, memory coefficients 0 (the paper's)."""
        if int(hidden) < 1:
            raise PredictorError(f"setting hidden: {hidden!r}, expected >= 1")
        rng = np.random.default_rng(seed)
        n_in, H = len(inputs), int(hidden)
        n_out = 2 * len(horizon) if len(horizon) else N_IO
        shapes = param_shapes(n_in, H, n_out)
        # Drawn in this order so the paper network's initial weights stay what they always were.
        drawn = {name: rng.uniform(-init_scale, init_scale, size=shapes[name]) for name in PARAM_NAMES[:4]}
        zeros = {name: np.zeros(shapes[name]) for name in MEMORY_NAMES}
        arrays: dict[str, Any] = {
            **drawn,
            **zeros,
            "norm_scale": None if norm_scale is None else np.asarray(norm_scale, float),
            "out_scale": None if out_scale is None else np.asarray(out_scale, float),
        }
        return cls(
            **arrays,
            a=a,
            dt=dt,
            settings=dict(settings or {}),
            provenance=dict(provenance or {}),
            inputs=tuple(inputs),
            horizon=tuple(horizon),
        )

    def replace(self, **changes: Any) -> MNNParams:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def normalise(self, u: np.ndarray) -> np.ndarray:
        """Inputs in their units (metres, ...) -> the network's units."""
        return np.asarray(u, dtype=np.float64) / self.norm_scale

    def denormalise(self, y: np.ndarray) -> np.ndarray:
        """The network's output units -> metres."""
        return np.asarray(y) * self.out_scale

    def new_state(self, n: int) -> MNNState:
        """n fresh memory states, settled on zero input as the paper prescribes.

        Without biases (and without a normalisation offset) the all-zero state is exactly where
        the network settles on zero input, so the paper's zero-input warm-up ends there.
        """
        if int(n) < 0:
            raise PredictorError(f"new_state: n = {n!r}, expected >= 0")
        return MNNState(np.zeros((int(n), self.state_size)), self.sizes)


class MNNState:
    """Memory state of n vehicles, in the network's (normalised) units, one row per vehicle.

    Row layout [n_i, v_i, n_h, v_h, n_L, v_L] (`state_slices`): the last outputs of the input,
    hidden and output neurons (n^l(t-1)) and of their memory neurons (v^l(t-1)). n_L is the
    network's last output (the paper network: its prediction of the next difference).
    """

    __slots__ = ("data", "sizes")

    def __init__(self, data: np.ndarray, sizes: tuple[int, ...] | None = None) -> None:
        data = np.asarray(data, dtype=np.float64)
        if sizes is None:  # the paper network: n_in = n_out = 2
            if data.ndim != 2 or data.shape[1] < 4 * N_IO + 2 or (data.shape[1] - 4 * N_IO) % 2:
                raise PredictorError(f"MNNState: data shape {data.shape}, expected (n, 8 + 2H)")
            sizes = (N_IO, (data.shape[1] - 4 * N_IO) // 2, N_IO)
        elif data.ndim != 2 or data.shape[1] != 2 * sum(sizes):
            raise PredictorError(f"MNNState: data shape {data.shape}, expected (n, {2 * sum(sizes)})")
        self.data = data
        self.sizes = tuple(int(s) for s in sizes)

    @property
    def hidden_size(self) -> int:
        """Number of hidden neurons H the state belongs to."""
        return self.sizes[1]

    def _part(self, name: str) -> np.ndarray:
        return self.data[:, state_slices(*self.sizes)[name]]

    n_i = property(lambda self: self._part("n_i"), doc="Last input n^i(t-1), shape (n, n_in).")
    v_i = property(lambda self: self._part("v_i"), doc="Input memories v^i(t-1), shape (n, n_in).")
    n_h = property(lambda self: self._part("n_h"), doc="Last hidden outputs n^h(t-1), (n, H).")
    v_h = property(lambda self: self._part("v_h"), doc="Hidden memories v^h(t-1), (n, H).")
    n_L = property(lambda self: self._part("n_L"), doc="Last outputs n^L(t-1), shape (n, n_out).")
    v_L = property(lambda self: self._part("v_L"), doc="Output memories v^L(t-1), shape (n, n_out).")

    def __len__(self) -> int:
        return int(self.data.shape[0])

    def copy(self) -> MNNState:
        """An independent copy."""
        return MNNState(self.data.copy(), self.sizes)

    def take(self, idx: Any) -> MNNState:
        """A new state holding the given rows (indices or boolean mask), copied."""
        return MNNState(np.array(self.data[np.asarray(idx)], ndmin=2), self.sizes)

    @staticmethod
    def concat(states: Sequence[MNNState]) -> MNNState:
        """One state stacking the rows of several (all of the same sizes)."""
        states = list(states)
        if not states:
            raise PredictorError("MNNState.concat: no states given")
        sizes = {s.sizes for s in states}
        if len(sizes) != 1:
            raise PredictorError(f"MNNState.concat: states of different sizes {sorted(sizes)}")
        return MNNState(np.concatenate([s.data for s in states], axis=0), states[0].sizes)


def _check(params: MNNParams, state: MNNState) -> None:
    if state.data.shape[1] != params.state_size:
        raise PredictorError(f"state has hidden size {state.hidden_size}, network has {params.hidden_size}")


def forward(weights: Sequence[np.ndarray], a: float, state: Sequence[np.ndarray], x: np.ndarray):
    """The forward step (docs/mnn.md, eqs. 1-4), the one NumPy definition every caller uses.

    `weights` in PARAM_NAMES order, `state` the parts (n_i, v_i, n_h, v_h, n_L, v_L) at t-1 (each
    (n, width) or (width,)), x the normalised input at t. Returns (new state parts, tanh(m^h / a)).
    """
    W_i, F_i, W_h, F_h, alpha_i, alpha_h, alpha_L, beta = weights
    n_i, v_i, n_h, v_h, n_L, v_L = state
    new_v_i = alpha_i * n_i + (1.0 - alpha_i) * v_i
    new_v_h = alpha_h * n_h + (1.0 - alpha_h) * v_h
    new_v_L = alpha_L * n_L + (1.0 - alpha_L) * v_L
    th = np.tanh((x @ W_i + new_v_i @ F_i) / a)
    new_n_h = a * th
    new_n_L = new_n_h @ W_h + new_v_h @ F_h + beta * new_v_L
    return (np.array(x, dtype=np.float64), new_v_i, new_n_h, new_v_h, new_n_L, new_v_L), th


def _step_normalised(params: MNNParams, state: MNNState, x: np.ndarray) -> np.ndarray:
    """Advance `state` in place on normalised input x (n, I); return the normalised output."""
    sl = params.slices
    parts = [state.data[:, sl[name]] for name in STATE_PARTS]
    new, _ = forward([getattr(params, n) for n in PARAM_NAMES], params.a, parts, x)
    for name, value in zip(STATE_PARTS, new):
        state.data[:, sl[name]] = value
    return new[4]


def mnn_step(params: MNNParams, state: MNNState, u: np.ndarray) -> np.ndarray:
    """Feed inputs u (n, I) in their units; advance `state`; return the outputs (n, O) in metres."""
    _check(params, state)
    u = np.asarray(u, dtype=np.float64)
    if u.shape != (len(state), params.n_inputs):
        raise PredictorError(f"mnn_step: u has shape {u.shape}, expected ({len(state)}, {params.n_inputs})")
    return params.denormalise(_step_normalised(params, state, params.normalise(u)))


def _require_paper(params: MNNParams, what: str) -> None:
    if params.kind != "paper":
        raise PredictorError(f"{what}: only the paper network is rolled out; this one predicts the horizon")


def mnn_rollout(params: MNNParams, state: MNNState, steps: int) -> np.ndarray:
    """The next `steps` differences (n, steps, 2) in metres, outputs fed back; state untouched.

    Element 0 is the prediction the last `mnn_step` returned (the next difference); each further
    element feeds the previous prediction back as input (the parallel identification model).
    """
    _require_paper(params, "mnn_rollout")
    _check(params, state)
    steps = int(steps)
    n = len(state)
    out = np.empty((n, max(steps, 0), N_IO))
    if steps <= 0 or n == 0:
        return out
    work = state.copy()
    out[:, 0] = work.n_L
    for k in range(1, steps):
        out[:, k] = _step_normalised(params, work, work.n_L.copy())
    out *= params.norm_scale
    return out


def horizon_offsets(params: MNNParams, u_last: np.ndarray, y: np.ndarray, steps: int) -> np.ndarray:
    """A horizon network's outputs y (n, O) in metres -> displacements (n, steps, 2) from now.

    Output block k is the displacement at params.horizon[k] steps beyond constant velocity from
    the last difference u_last (n, 2); between horizon steps (and from 0, where it is 0) that
    excess is interpolated linearly, and the constant-velocity part is added back exactly.
    """
    n = y.shape[0]
    grid = np.array((0, *params.horizon), dtype=np.float64)
    excess = np.concatenate([np.zeros((n, 1, 2)), y.reshape(n, -1, 2)], axis=1)
    k = np.arange(1, int(steps) + 1, dtype=np.float64)
    if k[-1] > grid[-1] + 1e-9:
        raise PredictorError(f"horizon network predicts {grid[-1]:g} steps ahead, {steps} asked")
    hi = np.searchsorted(grid, k)  # grid[hi - 1] < k <= grid[hi]
    lo = hi - 1
    frac = ((k - grid[lo]) / (grid[hi] - grid[lo]))[None, :, None]
    inter = excess[:, lo] * (1.0 - frac) + excess[:, hi] * frac
    return inter + k[None, :, None] * np.asarray(u_last)[:, None, :]


def mnn_prime(params: MNNParams, state: MNNState, u_first: np.ndarray, repeats: int | None = None) -> None:
    """Present each vehicle's first observed input `repeats` times (default params.warmup)."""
    repeats = params.warmup if repeats is None else int(repeats)
    _check(params, state)
    x = params.normalise(np.asarray(u_first, dtype=np.float64).reshape(len(state), params.n_inputs))
    for _ in range(max(repeats, 0)):
        _step_normalised(params, state, x)


def network_inputs(params: MNNParams, history: np.ndarray, context: np.ndarray | None) -> np.ndarray:
    """The input sequence (n, T - 1, I) for positions (n, T, 2) and per-sample context (n, T, C).

    Input t is [p_{t+1} - p_t, context at sample t + 1] (the context of the newer sample); the
    context columns must be those params.context_inputs name, in that order.
    """
    du = np.diff(history, axis=1)
    if not params.context_inputs:
        return du
    C = len(params.context_inputs)
    if context is None or context.shape[:2] != history.shape[:2] or context.shape[2] != C:
        shape = None if context is None else context.shape
        raise PredictorError(
            f"mnn_forecast: these weights read context {list(params.context_inputs)}; "
            f"context shape {shape}, expected {(*history.shape[:2], C)}"
        )
    return np.concatenate([du, context[:, 1:]], axis=2)


def mnn_forecast(
    params: MNNParams, history: np.ndarray, steps: int, context: np.ndarray | None = None
) -> np.ndarray:
    """Predicted positions (n, steps, 2) after known positions `history` (n, T, 2), T >= 2.

    The paper's prediction procedure: fresh memories, warm-up (the first input presented
    params.warmup times), the known inputs fed in order; then the paper network rolls `steps`
    steps out (positions = last known + cumulative sum of the differences) and a horizon network
    reads the whole horizon from its last output. `context` (n, T, C): the context inputs at each
    known sample, for networks that take them.
    """
    history = np.asarray(history, dtype=np.float64)
    if history.ndim != 3 or history.shape[1] < 2 or history.shape[2] != N_IO:
        raise PredictorError(f"mnn_forecast: history shape {history.shape}, expected (n, T>=2, 2)")
    x = params.normalise(network_inputs(params, history, context))
    state = params.new_state(history.shape[0])
    for _ in range(max(params.warmup, 0)):
        _step_normalised(params, state, x[:, 0])
    for t in range(x.shape[1]):
        y = _step_normalised(params, state, x[:, t])
    if params.kind == "horizon":
        u_last = history[:, -1] - history[:, -2]
        return history[:, -1:, :] + horizon_offsets(params, u_last, params.denormalise(y), steps)
    diffs = mnn_rollout(params, state, steps)
    return history[:, -1:, :] + np.cumsum(diffs, axis=1)
