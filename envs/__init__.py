"""envs: the rogue-traffic highway-env scenario, online MNN prediction and the gymnasium wrapper.

Importing it registers `rogue-highway-v0` with gymnasium.
"""

from gymnasium.envs.registration import register, registry

from envs.errors import ConfigError
from envs.rogue_highway import RogueHighwayEnv
from envs.snapshot import TrafficSnapshot, traffic_snapshot

ENV_ID = "rogue-highway-v0"


def _register() -> None:
    """Register the scenario with gymnasium once (as highway-env does for its own envs)."""
    if ENV_ID in registry:
        return
    register(id=ENV_ID, entry_point="envs.rogue_highway:RogueHighwayEnv")


_register()

__all__ = ["ENV_ID", "ConfigError", "RogueHighwayEnv", "TrafficSnapshot", "traffic_snapshot"]
