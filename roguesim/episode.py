"""The one "run an episode" path of `generate` and `render`: make the env, step it with the ego on
autopilot, stop at the episode's end.

`generate` records a traffic snapshot after each step; `render` captures a frame (with the
online predictor's look-aheads) after each step. Both step through `run_steps`.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

ENV_ID = "rogue-highway-v0"


def make_env(config: Mapping[str, Any], seed: int | None = None, render_mode: str | None = None) -> Any:
    """gym.make("rogue-highway-v0") with `config`, reset with `seed`."""
    import gymnasium as gym

    from roguesim import envs  # noqa: F401  (registers rogue-highway-v0)

    env = gym.make(ENV_ID, config=dict(config), render_mode=render_mode)
    try:
        env.reset(seed=seed)
    except BaseException:
        env.close()
        raise
    return env


def idle_action(env: Any) -> Any:
    """An action the autopilot ignores, fixed so that nothing random is drawn for it."""
    import gymnasium as gym

    space = env.action_space
    if isinstance(space, gym.spaces.Discrete):
        return int(space.start)
    if isinstance(space, gym.spaces.Box):
        return np.zeros(space.shape, dtype=space.dtype)
    return None


@dataclass(frozen=True)
class Step:
    """One env step: its number (1 = the first step after reset), info and how the episode stands."""

    index: int
    info: dict
    terminated: bool
    truncated: bool


def run_steps(env: Any, steps: int, observe: bool = True) -> Iterator[Step]:
    """Step a reset env up to `steps` times with the idle action; stops after the episode ends.

    `observe=False` advances the simulation without computing observations and rewards (identical
    traffic; for logging the traffic itself)."""
    action = idle_action(env)
    advance = None if observe else env.unwrapped.advance
    for index in range(1, steps + 1):
        if advance is None:
            _, _, terminated, truncated, info = env.step(action)
        else:
            terminated, truncated, info = advance(action)
        yield Step(index, info, bool(terminated), bool(truncated))
        if terminated or truncated:
            return
