"""What a generated dataset is made of: its settings, the episode seed rule, and the versions and
source digest recorded beside the data (so `resume` refuses to mix data from different code)."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import platform
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np

from roguesim import dataset
from roguesim.errors import RoguesimError

PRESETS: dict[str, dict[str, Any]] = {
    # The paper's synthetic set: 20 rogue vehicles, one minute, 20 Hz.
    "paper": {"rogues": 20, "duration": 60.0, "frequency": 20},
}
# Bounds on the work one run may ask for, checked before anything starts.
MAX_EPISODES = 100_000
MAX_DURATION = 3600.0  # [s] simulated per episode
MAX_VEHICLES = 1000  # rogue, and normal, vehicles per episode
MAX_FREQUENCY = 1000  # [Hz]
MAX_WORKERS = 512
_VERSIONED_PACKAGES = ("numpy", "gymnasium", "highway-env", "pyarrow", "roguesim")


@dataclass(frozen=True)
class GenerateSettings:
    """What a dataset is made of; equal settings give byte-identical datasets."""

    episodes: int = 1
    duration: float = 60.0  # [s] simulated per episode
    rogues: int = 20
    normals: int = 80
    seed: int = 0
    fmt: str = "parquet"
    frequency: int = 20  # [Hz] simulation and sampling frequency
    env_config: Mapping[str, Any] = field(default_factory=dict)  # further rogue-highway-v0 keys

    def __post_init__(self) -> None:
        # 60 and 60.0 must give the same bytes (JSON writes them differently).
        if isinstance(self.duration, (int, np.integer)) and not isinstance(self.duration, bool):
            object.__setattr__(self, "duration", float(self.duration))

    def validate(self) -> None:
        """Raise RoguesimError naming the first bad setting (`GenerateSettings.NAME = value: why`)."""

        def need(ok: bool, name: str, value: Any, why: str) -> None:
            if not ok:
                raise RoguesimError(f"GenerateSettings.{name} = {value!r}: {why}")

        for name in ("episodes", "rogues", "normals", "seed", "frequency"):
            value = getattr(self, name)
            need(
                isinstance(value, (int, np.integer)) and not isinstance(value, bool),
                name,
                value,
                "expected an integer",
            )
        need(1 <= self.episodes <= MAX_EPISODES, "episodes", self.episodes, f"must be 1..{MAX_EPISODES}")
        need(0 <= self.rogues <= MAX_VEHICLES, "rogues", self.rogues, f"must be 0..{MAX_VEHICLES}")
        need(0 <= self.normals <= MAX_VEHICLES, "normals", self.normals, f"must be 0..{MAX_VEHICLES}")
        need(
            self.rogues + self.normals >= 1,
            "rogues",
            self.rogues,
            "an episode needs at least one rogue or normal vehicle",
        )
        need(0 <= self.seed < 2**63, "seed", self.seed, "must be in [0, 2**63)")
        need(
            1 <= self.frequency <= MAX_FREQUENCY,
            "frequency",
            self.frequency,
            f"must be 1..{MAX_FREQUENCY} Hz",
        )
        need(
            isinstance(self.duration, (int, float))
            and not isinstance(self.duration, bool)
            and math.isfinite(self.duration)
            and 0 < self.duration <= MAX_DURATION,
            "duration",
            self.duration,
            f"must be a positive number of seconds, at most {MAX_DURATION:g}",
        )
        steps = self.duration * self.frequency
        need(
            abs(steps - round(steps)) < 1e-9,
            "duration",
            self.duration,
            f"must be a whole number of {1 / self.frequency:g} s frames at {self.frequency} Hz",
        )
        need(self.fmt in dataset.FORMATS, "fmt", self.fmt, f"choose one of {', '.join(dataset.FORMATS)}")
        reserved = sorted(set(self.env_config) & set(self._base_config()))
        need(
            not reserved,
            f"env_config[{reserved[0]!r}]" if reserved else "env_config",
            self.env_config,
            "is set by the generator's own settings",
        )

    @property
    def steps(self) -> int:
        """Simulation steps per episode (frames = steps + 1, counting the state after reset)."""
        return int(round(self.duration * self.frequency))

    @property
    def dt(self) -> float:
        """Seconds between frames."""
        return 1.0 / self.frequency

    def _base_config(self) -> dict[str, Any]:
        return {
            "duration": self.duration,
            "rogue_vehicles_count": self.rogues,
            "normal_vehicles_count": self.normals,
            "simulation_frequency": self.frequency,
            "policy_frequency": self.frequency,
            # A pure traffic simulator: the ego drives like the others and a crash ends nothing.
            "ego_autopilot": True,
            "terminate_on_ego_crash": False,
            # The data is the traffic itself; live MNN look-aheads would only cost time.
            "prediction": False,
        }

    def env_overrides(self) -> dict[str, Any]:
        """The config handed to gym.make: the generator's keys plus `env_config`."""
        config = json_plain(dict(self.env_config))
        config.update(self._base_config())
        return config

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form, as stored in dataset.json."""
        d = dataclasses.asdict(self)
        d["env_config"] = json_plain(dict(self.env_config))
        return json_plain(d)


# Scenario-file keys the generator's own settings carry (file key -> GenerateSettings field).
SCENARIO_SETTINGS = {
    "duration": "duration",
    "rogue_vehicles_count": "rogues",
    "normal_vehicles_count": "normals",
    "simulation_frequency": "frequency",
    "policy_frequency": "frequency",
}
# Keys a dataset run fixes itself (the ego on autopilot, no crash ends it, no live predictions).
GENERATOR_FIXED = ("ego_autopilot", "terminate_on_ego_crash", "prediction")


def scenario_options(path: str, scenario: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """A scenario file's config split into (GenerateSettings fields, further env_config keys)."""
    fixed = [k for k in GENERATOR_FIXED if k in scenario]
    if fixed:
        raise RoguesimError(f"scenario file {path}: {fixed[0]!r} is set by the generator itself; remove it")
    rates = {scenario[k] for k in ("simulation_frequency", "policy_frequency") if k in scenario}
    if len(rates) > 1:
        raise RoguesimError(
            f"scenario file {path}: simulation_frequency and policy_frequency differ; a dataset samples "
            f"every simulation step, so they must be equal"
        )
    settings = {name: scenario[key] for key, name in SCENARIO_SETTINGS.items() if key in scenario}
    rest = {k: v for k, v in scenario.items() if k not in SCENARIO_SETTINGS}
    return settings, rest


def settings_from_options(
    episodes: int | None = None,
    duration: float | None = None,
    rogues: int | None = None,
    normals: int | None = None,
    seed: int | None = None,
    fmt: str | None = None,
    preset: str | None = None,
    frequency: int | None = None,
    scenario: str | None = None,
) -> GenerateSettings:
    """Settings from command-line style options: a preset, then a scenario file (TOML/JSON, see
    roguesim.envs.scenario_file), fill what is not given explicitly."""
    values: dict[str, Any] = {}
    if preset is not None:
        if preset not in PRESETS:
            raise RoguesimError(
                f"settings_from_options.preset = {preset!r}: unknown; choose one of {', '.join(PRESETS)}"
            )
        values.update(PRESETS[preset])
    if scenario is not None:
        from roguesim.envs.scenario_file import load_config

        from_file, values["env_config"] = scenario_options(scenario, load_config(scenario))
        values.update(from_file)
    given = {
        "episodes": episodes,
        "duration": duration,
        "rogues": rogues,
        "normals": normals,
        "seed": seed,
        "fmt": fmt,
        "frequency": frequency,
    }
    values.update({k: v for k, v in given.items() if v is not None})
    settings = GenerateSettings(**values)
    settings.validate()
    return settings


def episode_seed(base_seed: int, index: int) -> int:
    """The seed of episode `index`: a function of the base seed and the index only."""
    # SeedSequence mixes both numbers, so neighbouring base seeds do not share episodes.
    state = np.random.SeedSequence([int(base_seed), int(index)]).generate_state(2, np.uint32)
    return ((int(state[1]) << 32) | int(state[0])) >> 1


def json_plain(value: Any) -> Any:
    """A JSON-safe copy: containers become dicts/lists, NumPy scalars Python numbers, classes names."""
    if isinstance(value, Mapping):
        return {str(k): json_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_plain(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else repr(v)
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, type):
        return f"{value.__module__}.{value.__qualname__}"
    # Never repr(): it may contain a memory address, which would make the metadata differ per run.
    return f"<{type(value).__module__}.{type(value).__qualname__}>"


def package_versions() -> dict[str, str]:
    """Versions of Python and the packages that shape the data, and a hash of the scenario's source."""
    return dict(_versions())


@functools.lru_cache(maxsize=1)
def _versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in _VERSIONED_PACKAGES:
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = "not installed"
    versions["envs-source-sha256"] = _source_digest()
    return versions


def _source_digest() -> str:
    """SHA-256 over the source files that shape the data: the envs package, and the generator's and
    dataset writer's modules (roguesim/generate*.py, roguesim/dataset*.py, roguesim/episode.py).

    A version number does not change while the scenario is being edited; this does, so --resume
    refuses to mix episodes simulated by different code."""
    from roguesim import envs

    here = Path(__file__).parent
    app = sorted(here.glob("generate*.py")) + sorted(here.glob("dataset*.py")) + [here / "episode.py"]
    files = sorted(Path(envs.__file__).parent.glob("*.py")) + app
    digest = hashlib.sha256()
    for path in files:
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()
