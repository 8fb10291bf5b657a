"""envs: the rogue-traffic highway-env scenario, online MNN prediction and the gymnasium wrapper.

Importing it registers `rogue-highway-v0` with gymnasium.
"""

from envs.errors import ConfigError

__all__ = ["ConfigError"]
