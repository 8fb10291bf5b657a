"""Heavy vehicles moved right at the start: the linear-time swap equals the direct quadratic rule."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from roguesim.envs.placement import heavy_right_swaps


def _direct(x, lane, heavy, light_kind, first):
    """The rule as first written: each left heavy vehicle, in order, takes the nearest light one."""
    heavy = list(heavy)
    swaps = []
    for m in range(len(x)):
        if lane[m] >= first or not heavy[m]:
            continue
        pool = [j for j in range(len(x)) if lane[j] >= first and light_kind[j] and not heavy[j]]
        if pool:
            j = min(pool, key=lambda k: abs(x[k] - x[m]))
            heavy[m], heavy[j] = heavy[j], heavy[m]
            swaps.append((m, j))
    return swaps


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 30), st.integers(0, 3), st.booleans(), st.booleans()),
        min_size=0,
        max_size=40,
    )
)
def test_swaps_equal_the_direct_rule(rows):
    x = np.array([float(r[0]) for r in rows])  # coarse positions: many ties in distance and in x
    lane = np.array([r[1] for r in rows], dtype=int)
    heavy = np.array([r[2] for r in rows], dtype=bool)
    light_kind = np.array([r[3] for r in rows], dtype=bool)
    first = 2
    right = lane >= first
    got = heavy_right_swaps(x, heavy & ~right, right & light_kind & ~heavy)
    assert got == _direct(x, lane, heavy, light_kind, first)


def test_swaps_at_scale_pick_the_nearest():
    rng = np.random.default_rng(0)
    n = 20_000
    x = rng.uniform(0, 1e5, n)
    lane = rng.integers(0, 4, n)
    heavy = rng.random(n) < 0.15
    swaps = heavy_right_swaps(x, heavy & (lane < 2), (lane >= 2) & ~heavy)
    assert len(swaps) == int((heavy & (lane < 2)).sum())
    chosen = [j for _, j in swaps]
    assert len(set(chosen)) == len(chosen) and all(lane[j] >= 2 and not heavy[j] for j in chosen)
    assert np.median([abs(x[m] - x[j]) for m, j in swaps]) < 50.0
