"""The online predictor's settings: `config["prediction"]` checked and completed, its weights loaded,
and the rate plan between the weights' step and the observation step.

Rates. Observations arrive once per env step, every `obs_dt = 1 / policy_frequency` seconds; the
network was trained at `params.dt`. The look-ahead is always reported on the observation grid
(`obs_dt`, `obs_dt * 2`, ..., horizon; 100 points for 5 s at 20 Hz):
- same rate: one state per vehicle, fed every observation, rolled out at that rate;
- weights coarser by an integer factor k (e.g. NGSIM weights, 10 Hz, in the 20 Hz simulator): k
  "phase" states per vehicle. Observation i feeds phase i mod k with the difference over k
  observations, p(i) - p(i - k), so every phase sees a proper sequence at the weights' rate, and
  each observation still yields a fresh look-ahead starting at the newest position. The roll-out
  runs at the weights' rate and is linearly interpolated onto the observation grid (exact for
  straight constant-speed motion).
- weights finer by an integer factor s (e.g. 20 Hz weights with policy_frequency 10): each
  observed difference is split into s equal sub-differences (the path between two observations is
  taken as straight), the roll-out runs s times as many steps, every s-th point is reported.
Any other ratio is refused (ConfigError naming both rates).
"""

from __future__ import annotations

import difflib
import math
import os
from collections.abc import Mapping
from typing import Any

from roguesim.envs.errors import ConfigError
from roguesim.predictor import MNNParams, PredictorError, load_weights
from roguesim.predictor.kernels import BACKENDS
from roguesim.predictor.seqmnn import SeqMNN
from roguesim.predictor.weights_io import load_model

# Observation grids and weight rates are compared with this relative tolerance (0.05 s vs 1/20).
RATE_TOL = 1e-6


def default_prediction_config() -> dict:
    """The scenario's default `config["prediction"]`: enabled, packaged default weights."""
    return {
        "enabled": True,
        "weights": None,  # None: the packaged default (predictor.load_weights(None)); a name or a path
        "horizon": 5.0,  # look-ahead [s]
        "history": 3.0,  # observed history a vehicle needs before it gets a look-ahead [s]
        "accuracy": True,  # keep predictions until their horizon and score them (live RMSE)
        # "numba": compiled step and roll-out (fast); "numpy": the NumPy reference of both
        # (predictor.mnn_rollout), the same numbers (the step to the bit), slower.
        "backend": "numba",
    }


def prediction_settings(value: Any) -> dict | None:
    """`config["prediction"]` -> complete settings (defaults filled in), or None when disabled.

    None or False disable prediction; True means the defaults; a mapping is merged over them.
    """
    if value is None or value is False:
        return None
    defaults = default_prediction_config()
    if value is True:
        return defaults
    if not isinstance(value, Mapping):
        raise ConfigError(f"config key 'prediction' = {value!r}: expected a mapping, true, false or null")
    for key in value:
        if key not in defaults:
            near = difflib.get_close_matches(str(key), list(defaults), n=1, cutoff=0.5)
            hint = f"; did you mean 'prediction.{near[0]}'?" if near else ""
            raise ConfigError(f"unknown config key 'prediction.{key}'{hint}")
    settings = {**defaults, **value}
    if not isinstance(settings["enabled"], bool):
        raise ConfigError(
            f"config key 'prediction.enabled' = {settings['enabled']!r}: expected true or false"
        )
    if not settings["enabled"]:
        return None
    for key in ("horizon", "history"):
        v = settings[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ConfigError(f"config key 'prediction.{key}' = {v!r}: expected a positive number of seconds")
        settings[key] = float(v)
    if not isinstance(settings["accuracy"], bool):
        raise ConfigError(
            f"config key 'prediction.accuracy' = {settings['accuracy']!r}: expected true or false"
        )
    if settings["backend"] not in BACKENDS:
        raise ConfigError(
            f"config key 'prediction.backend' = {settings['backend']!r}: expected one of {BACKENDS}"
        )
    w = settings["weights"]
    if w is not None and not isinstance(w, (str, os.PathLike)):
        raise ConfigError(
            f"config key 'prediction.weights' = {w!r}: expected null, a packaged name or a path"
        )
    return settings


def load_prediction_weights(weights: str | os.PathLike | None) -> MNNParams:
    """predictor.load_weights, its PredictorError turned into a ConfigError naming the config key."""
    try:
        return load_weights(weights)
    except PredictorError as exc:
        raise _weights_error(weights, exc) from None


def load_prediction_model(weights: str | os.PathLike | None) -> MNNParams | SeqMNN:
    """predictor.load_model (any format: paper/horizon MNNParams or the sequence MNN), its
    PredictorError turned into a ConfigError naming the config key."""
    try:
        return load_model(weights)
    except PredictorError as exc:
        raise _weights_error(weights, exc) from None


def _weights_error(weights: str | os.PathLike | None, exc: PredictorError) -> ConfigError:
    """The one-line ConfigError for weights that cannot be loaded."""
    if weights is None:
        return ConfigError(
            f"config key 'prediction.weights' = null (the packaged default): {exc}; "
            f"name other weights, e.g. {{'prediction': {{'weights': 'ngsim'}}}}, or "
            f"disable prediction with {{'prediction': {{'enabled': False}}}}"
        )
    return ConfigError(f"config key 'prediction.weights' = {os.fspath(weights)!r}: {exc}")


def rate_plan(weights_dt: float, obs_dt: float) -> tuple[int, int]:
    """(phases k, sub-steps s): weights k times coarser, or s times finer, than the observations."""
    ratio = weights_dt / obs_dt
    k = round(ratio)
    if k >= 1 and abs(ratio - k) <= RATE_TOL * max(ratio, 1.0):
        return k, 1
    s = round(1.0 / ratio)
    if s >= 2 and abs(1.0 / ratio - s) <= RATE_TOL * s:
        return 1, s
    raise ConfigError(
        f"config key 'prediction.weights': the weights' dt {weights_dt:g} s and the observation step "
        f"{obs_dt:g} s (1 / policy_frequency) are not whole multiples of one another"
    )


def whole_steps(seconds: float, dt: float, key: str) -> int:
    """`seconds` as a whole number of `dt` steps (ConfigError naming `key` otherwise)."""
    n = round(seconds / dt)
    if n < 1 or abs(n * dt - seconds) > RATE_TOL * max(seconds, dt):
        raise ConfigError(
            f"config key {key!r} = {seconds:g}: not a whole number of {dt:g} s observation steps"
        )
    return int(n)
