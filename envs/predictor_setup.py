"""The online predictor an env's `config["prediction"]` asks for, built (or kept) at each reset."""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

from roguesim.envs.online import OnlinePredictor
from roguesim.envs.online_seq import SeqOnlinePredictor
from roguesim.envs.prediction_settings import load_prediction_model, prediction_settings
from roguesim.predictor.seqmnn import SeqMNN

LivePredictor = OnlinePredictor | SeqOnlinePredictor
# The predictors that report look-ahead arrays (`current`), e.g. for the conflict warnings.
ONLINE_PREDICTORS = (OnlinePredictor, SeqOnlinePredictor)


def predictor_from_settings(settings: Mapping, obs_dt: float) -> LivePredictor:
    """The online predictor of complete settings (see prediction_settings); loads the weights:
    paper/horizon weights run in an OnlinePredictor, sequence MNN weights in a SeqOnlinePredictor."""
    model = load_prediction_model(settings["weights"])
    if isinstance(model, SeqMNN):
        w = settings["weights"]
        return SeqOnlinePredictor(
            model,
            obs_dt,
            horizon=settings["horizon"],
            history=settings["history"],
            accuracy=settings["accuracy"],
            settings=settings,
            name="null" if w is None else os.fspath(w),
        )
    return OnlinePredictor(
        model,
        obs_dt,
        horizon=settings["horizon"],
        history=settings["history"],
        accuracy=settings["accuracy"],
        backend=settings["backend"],
        settings=settings,
    )


def configured_predictor(env: Any) -> LivePredictor | None:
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
