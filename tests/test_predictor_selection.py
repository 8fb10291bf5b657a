"""Choosing context inputs by cross-validation grouped by episode (or recording window)."""

import numpy as np
import pytest

from roguesim.predictor import Track
from roguesim.predictor.selection import fold_groups, select_context
from roguesim.predictor.train import TrainSettings


def tracks_where_lead_dv_matters(n_episodes=4, per_episode=5, length=120, dt=0.1):
    """Each vehicle accelerates at 0.4 x its (constant) lead_dv; ahead_dv is noise."""
    rng = np.random.default_rng(0)
    out = []
    for e in range(n_episodes):
        for i in range(per_episode):
            dv = rng.uniform(-3, 3)
            t = np.arange(length) * dt
            x = 25.0 * t + 0.5 * 0.4 * dv * t**2
            pos = np.column_stack([x, 0.01 * rng.normal(size=length)])
            ctx = np.column_stack([np.full(length, dv), rng.normal(size=length)])
            out.append(
                Track(
                    f"episode={e}:veh={i}",
                    pos,
                    dt,
                    meta={"vehicle": f"episode={e}:veh={i}", "episode": e},
                    context=ctx,
                    context_names=("lead_dv", "ahead_dv"),
                )
            )
    return out


@pytest.mark.slow
def test_folds_are_episodes_and_the_informative_input_is_chosen():
    tracks = tracks_where_lead_dv_matters()
    groups = fold_groups(tracks)
    assert groups == [e for e in range(4) for _ in range(5)]
    settings = TrainSettings.for_model("horizon", epochs=15, eta=3e-4, context=())
    chosen, trace = select_context(tracks, settings, candidates=("lead_dv", "ahead_dv"), folds=4)
    assert chosen[0] == "lead_dv"
    scores = {tuple(t["context"]): t["cv_rmse"] for t in trace}
    assert scores[("lead_dv",)] < 0.8 * scores[()]
    assert scores[("lead_dv",)] < scores[("ahead_dv",)]
