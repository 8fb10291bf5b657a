"""Frame pixels: a drawing surface's memory layout, its bytes as RGB, and blank-frame detection."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import pygame


def frame_is_blank(rgb: np.ndarray) -> bool:
    """True when an (H, W, 3) frame is a single colour (e.g. the black frames of a disabled viewer)."""
    a = np.asarray(rgb).reshape(-1, 3)
    return bool(a.size == 0 or (a == a[0]).all())


def pixel_format(surface: pygame.Surface) -> str:
    """ffmpeg's name for the memory layout of a 32-bit surface (e.g. 'bgr0'), or 'rgb24' to repack."""
    if surface.get_bitsize() != 32 or surface.get_pitch() != surface.get_width() * 4:
        return "rgb24"
    layout = ["0"] * 4
    for name, mask in zip("rgba", surface.get_masks()):
        if mask:
            shift = int(mask).bit_length() - 8
            byte = shift // 8 if sys.byteorder == "little" else 3 - shift // 8
            layout[byte] = name
    fmt = "".join(layout)
    return fmt if fmt in ("bgr0", "rgb0", "0rgb", "0bgr", "bgra", "rgba", "argb", "abgr") else "rgb24"


def to_rgb(data: bytes, pixel_format: str, width: int, height: int) -> np.ndarray:
    """Frame bytes in `pixel_format` ('rgb24' or a 4-byte packed layout like 'bgr0') as (H, W, 3) RGB."""
    a = np.frombuffer(data, np.uint8)
    if pixel_format == "rgb24":
        return a.reshape(height, width, 3)
    a = a.reshape(height, width, 4)
    return a[..., [pixel_format.index(c) for c in "rgb"]]
