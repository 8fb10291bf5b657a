"""envs: the rogue-traffic highway-env scenario, online MNN prediction and the gymnasium wrapper.

Importing it registers `rogue-highway-v0` (and `rogue-highway-predictions-v0`, the same env wrapped
in `RoguePredictionObservation`) with gymnasium.
"""

from gymnasium.envs.registration import register, registry

from roguesim.envs.config import BEHAVIOURS, VEHICLE_CLASSES, VehicleClass
from roguesim.envs.errors import ConfigError
from roguesim.envs.online import OnlinePredictor
from roguesim.envs.predictions import Predictions
from roguesim.envs.replay_ngsim import NGSIMSource
from roguesim.envs.replay_source import ArraySource, Recording, ReplaySource
from roguesim.envs.rogue_highway import RogueHighwayEnv
from roguesim.envs.scenario_file import load_config
from roguesim.envs.snapshot import TrafficSnapshot, traffic_snapshot
from roguesim.envs.vehicle_view import VehicleGone, VehicleView
from roguesim.envs.wrappers import PREDICTIONS_ENV_ID, RoguePredictionObservation, to_ego_frame

ENV_ID = "rogue-highway-v0"


def _register() -> None:
    """Register the scenario with gymnasium once (as highway-env does for its own envs)."""
    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point="roguesim.envs.rogue_highway:RogueHighwayEnv")
    if PREDICTIONS_ENV_ID not in registry:
        register(id=PREDICTIONS_ENV_ID, entry_point="roguesim.envs.wrappers:make_predictions_env")


_register()

__all__ = [
    "BEHAVIOURS",
    "ArraySource",
    "NGSIMSource",
    "Recording",
    "ReplaySource",
    "ENV_ID",
    "PREDICTIONS_ENV_ID",
    "ConfigError",
    "OnlinePredictor",
    "Predictions",
    "RogueHighwayEnv",
    "RoguePredictionObservation",
    "TrafficSnapshot",
    "VEHICLE_CLASSES",
    "VehicleClass",
    "VehicleGone",
    "VehicleView",
    "load_config",
    "to_ego_frame",
    "traffic_snapshot",
]
