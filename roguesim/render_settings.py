"""What a rendered frame looks like: its size, zoom, camera placement and layers."""

from __future__ import annotations

from dataclasses import dataclass

from roguesim.errors import RoguesimError

# The default view: a 1920-pixel-wide strip at 8.5 px/m shows 226 m of road, so a 5 s look-ahead
# at up to 40 m/s (200 m) fits ahead of the followed car, and the 16 m of a 4-lane road fill 136
# of the 200 rows (68 %); the rows above and below the road hold the heads-up line and the legend.
DEFAULT_SIZE = (1920, 200)
DEFAULT_ZOOM = 8.5
DEFAULT_BEHIND = 20.0  # metres of road shown behind the followed car's centre


@dataclass(frozen=True)
class RenderSettings:
    """Frame size, zoom, camera placement and which layers to draw."""

    width: int = DEFAULT_SIZE[0]
    height: int = DEFAULT_SIZE[1]
    scaling: float = DEFAULT_ZOOM  # pixels per metre (zoom); highway-env's default is 5.5
    # The followed car sits this far from the frame's left edge (at most 30 % of the frame width),
    # so the frame looks ahead of it: its look-ahead and those of the cars near it fit.
    behind: float = DEFAULT_BEHIND
    hud: bool = True
    labels: bool = True  # rogue vehicle ids next to their cars
    lookahead: bool = True
    actual: bool = True
    fade: float = 0.8  # how far the look-ahead colour fades toward the road grey at the horizon

    def __post_init__(self) -> None:
        if not (16 <= self.width <= 7680 and 16 <= self.height <= 4320):
            raise RoguesimError(
                f"RenderSettings.width/height = {self.width}x{self.height}: width must be 16..7680, "
                "height 16..4320"
            )
        if not (0.2 <= self.scaling <= 100.0):
            raise RoguesimError(f"RenderSettings.scaling = {self.scaling}: must be 0.2..100 pixels per metre")
        if not (0.0 <= self.behind <= 1e4):
            raise RoguesimError(f"RenderSettings.behind = {self.behind}: must be 0..10000 metres")


def parse_size(text: str) -> tuple[int, int]:
    """--size 'WxH' -> (W, H)."""
    w, sep, h = str(text).lower().partition("x")
    if not (sep and w.isdigit() and h.isdigit() and len(w) < 6 and len(h) < 6):
        raise RoguesimError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 1920x200")
    return int(w), int(h)
