"""`config["replay"]`: checked and completed, and the `ReplaySource` it names.

Sources by key: `"ngsim": PATH` (envs.replay_ngsim), `"source": obj` (any `ReplaySource`), and
any other key a package declares in the `roguesim.replay_sources` entry-point group (roguesim
declares `"data"`, a dataset episode: `{"data": DIR, "episode": K}`), so envs never imports the
packages that read other formats; the entry point is a callable taking the settings and
returning a source.
"""

from __future__ import annotations

import difflib
import math
import os
from collections.abc import Mapping
from importlib.metadata import entry_points
from typing import Any

import numpy as np

from roguesim.envs.config import MAX_VEHICLES
from roguesim.envs.errors import ConfigError
from roguesim.envs.replay_ngsim import NGSIMSource
from roguesim.envs.replay_source import ReplaySource

ENTRY_POINTS = "roguesim.replay_sources"
SOURCE_KEYS = ("ngsim", "data", "source")
PREDICT = ("rogues", "all")


def replay_defaults() -> dict:
    """Every replay setting but the source, with its default."""
    return {
        "start": 0.0,  # [s of the source's clock]
        "vehicles": None,  # recorded vehicle ids to replay (None: every one)
        "reactive": False,  # a recorded vehicle about to meet a simulated one switches to IDM/MOBIL
        "safety_distance": 2.0,  # [m] bumper to bumper within the next REACTIVE_HORIZON s
        "predict": "rogues",  # look-aheads for the injected rogues, or for every vehicle ("all")
        "rogues": 0,  # rogue vehicles injected among the recorded traffic
        "episode": 0,  # with "data": the dataset episode
    }


def _fail(key: str, value: Any, why: str) -> None:
    raise ConfigError(f"config key 'replay.{key}' = {value!r}: {why}")


def check_replay(value: Any) -> dict | None:
    """`config["replay"]` -> complete settings (None: no replay); ConfigError naming the key."""
    if value is None:
        return None
    if not isinstance(value, Mapping):
        raise ConfigError(f"config key 'replay' = {value!r}: expected None or a mapping")
    defaults = replay_defaults()
    known = [*SOURCE_KEYS, *defaults]
    for key in value:
        if key not in known:
            near = difflib.get_close_matches(str(key), known, n=1, cutoff=0.5)
            hint = f"; did you mean 'replay.{near[0]}'?" if near else ""
            raise ConfigError(f"unknown config key 'replay.{key}'{hint}")
    sources = [k for k in SOURCE_KEYS if k in value]
    if len(sources) != 1:
        raise ConfigError(
            f"config key 'replay': expected exactly one of {', '.join(SOURCE_KEYS)} (got {sources})"
        )
    out = {**defaults, **value}
    _check_numbers(out)
    out["vehicles"] = _vehicle_filter(out["vehicles"])
    if not isinstance(out["reactive"], bool):
        _fail("reactive", out["reactive"], "expected true or false")
    if out["predict"] not in PREDICT:
        _fail("predict", out["predict"], f"expected one of {', '.join(PREDICT)}")
    if "source" in out and not isinstance(out["source"], ReplaySource):
        _fail("source", out["source"], "expected a ReplaySource (name and load(start, vehicles))")
    for key in ("ngsim", "data"):
        if key in out:
            path = os.fspath(out[key]) if hasattr(out[key], "__fspath__") else out[key]
            if not isinstance(path, str) or not path:
                _fail(key, out[key], "expected a path")
            out[key] = path
    return out


def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)


def _check_numbers(out: dict) -> None:
    """start, safety_distance, rogues and episode."""
    if not _is_number(out["start"]) or out["start"] < 0:
        _fail("start", out["start"], "expected a time >= 0 [s]")
    d = out["safety_distance"]
    if not _is_number(d) or not 0 <= d <= 50:
        _fail("safety_distance", d, "expected a distance in [0, 50] m")
    for key, high in (("rogues", MAX_VEHICLES), ("episode", 10**7)):
        n = out[key]
        if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= high:
            _fail(key, n, f"expected an integer in [0, {high}]")


def _vehicle_filter(vehicles: Any) -> tuple[int, ...] | None:
    """The vehicle filter as a tuple of ids (None: every vehicle)."""
    if vehicles is None:
        return None
    if isinstance(vehicles, (str, bytes)) or not hasattr(vehicles, "__iter__"):
        _fail("vehicles", vehicles, "expected None or a list of vehicle ids")
    ids = list(vehicles)
    if not ids or any(isinstance(v, bool) or not isinstance(v, (int, np.integer)) for v in ids):
        _fail("vehicles", vehicles, "expected a non-empty list of integer vehicle ids")
    return tuple(int(v) for v in ids)


def replay_source(settings: Mapping) -> ReplaySource:
    """The source the settings name: NGSIM, a given source, or one declared as an entry point."""
    if "source" in settings:
        return settings["source"]
    if "ngsim" in settings:
        return NGSIMSource(settings["ngsim"])
    key = next(k for k in SOURCE_KEYS if k in settings)
    found = [ep for ep in entry_points(group=ENTRY_POINTS) if ep.name == key]
    if not found:
        raise ConfigError(
            f"config key 'replay.{key}': no installed package reads it (entry point {ENTRY_POINTS}:{key}); "
            f"install roguesim"
        )
    source = found[0].load()(settings)
    if not isinstance(source, ReplaySource):
        raise ConfigError(
            f"config key 'replay.{key}': entry point {found[0].value} did not return a ReplaySource"
        )
    return source


__all__ = ["check_replay", "replay_defaults", "replay_source"]
