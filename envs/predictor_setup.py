"""The online predictor an env's `config["prediction"]` asks for, built (or kept) at each reset."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from roguesim.envs.online import OnlinePredictor
from roguesim.envs.prediction_settings import load_prediction_weights, prediction_settings


def predictor_from_settings(settings: Mapping, obs_dt: float) -> OnlinePredictor:
    """An OnlinePredictor from complete settings (see prediction_settings); loads the weights."""
    params = load_prediction_weights(settings["weights"])
    return OnlinePredictor(
        params,
        obs_dt,
        horizon=settings["horizon"],
        history=settings["history"],
        accuracy=settings["accuracy"],
        backend=settings["backend"],
        settings=settings,
    )


def configured_predictor(env: Any) -> OnlinePredictor | None:
    """The predictor `env` should run after a reset: a hand-set one is kept; otherwise built from
    config["prediction"] (reused while those settings and the observation step are unchanged)."""
    current = getattr(env, "online_predictor", None)
    if current is not None and getattr(current, "settings", None) is None:
        return current
    settings = prediction_settings(env.config.get("prediction"))
    if settings is None:
        return None
    obs_dt = 1.0 / env.config["policy_frequency"]
    if current is not None and current.settings == settings and current.obs_dt == obs_dt:
        return current
    return predictor_from_settings(settings, obs_dt)
