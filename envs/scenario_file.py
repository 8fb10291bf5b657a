"""Scenario files: a rogue-highway-v0 config (and its scripted events) in a TOML or JSON file.

`gym.make("rogue-highway-v0", config=load_config("jam.toml"))`. The file holds config keys at its
top level (tables for the nested ones: `[rogue]`, `[prediction]`, `[[events]]`), is validated as a
config passed to the env is, and every error is one line naming the file and the key.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

from roguesim.envs.errors import ConfigError
from roguesim.envs.prediction_settings import load_prediction_model, prediction_settings
from roguesim.envs.rogue_highway import RogueHighwayEnv, merged_config

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

SUFFIXES = (".toml", ".json")
MAX_BYTES = 10_000_000  # a scenario is a few kB; refuse a file that is something else


def read_scenario(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The config table of a scenario file, parsed but not validated; ConfigError naming the file."""
    path = Path(path)
    if path.suffix.lower() not in SUFFIXES:
        raise ConfigError(f"scenario file {path}: expected a .toml or .json file")
    if not path.is_file():
        raise ConfigError(f"scenario file {path}: no such file")
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise ConfigError(f"scenario file {path}: {size} bytes; a scenario file is at most {MAX_BYTES}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"scenario file {path}: cannot be read as UTF-8 text ({exc})") from None
    try:
        data = tomllib.loads(text) if path.suffix.lower() == ".toml" else json.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"scenario file {path}: not valid TOML ({exc})") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"scenario file {path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"scenario file {path}: expected a table of config keys, got {type(data).__name__}")
    return data


def load_config(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A scenario file's config, validated against rogue-highway-v0's; pass it as `config=`."""
    data = read_scenario(path)
    try:
        merged = merged_config(RogueHighwayEnv.default_config(), data)
        # What reset() would refuse later, refused now: prediction settings and their weights file.
        settings = prediction_settings(merged["prediction"])
        if settings is not None and settings["weights"] is not None:
            load_prediction_model(settings["weights"])
    except ConfigError as exc:
        raise ConfigError(f"scenario file {path}: {exc}") from None
    return data
