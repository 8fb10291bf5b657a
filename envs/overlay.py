"""Look-ahead overlays on a pygame frame: the MNN look-ahead (green dashes fading with the horizon)
and a vehicle's actual track (red dots), drawn straight into the surface's pixels.

One implementation for every picture of the scenario: `RogueHighwayEnv.render()` (rgb_array) draws
the live look-aheads on highway-env's frame with `render_rgb_array`, and roguesim's video renderer
calls the same functions for its clips.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

ROAD_GREY = (100, 100, 100)
LOOKAHEAD_GREEN = (20, 235, 20)
ACTUAL_RED = (255, 30, 30)
LOOKAHEAD_FADE = 0.8  # how far the look-ahead colour fades toward the road grey at the horizon
ACTUAL_FADE = 0.3
CONFLICT_ORANGE = (255, 140, 0)  # a predicted conflict: a ring on the rogue, a cross where it would be

SQUARE2 = np.array([(0, 0), (1, 0), (0, 1), (1, 1)])
SQUARE3 = np.array([(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)])


def world_to_pixels(points: np.ndarray, origin: np.ndarray, scaling: float) -> np.ndarray:
    """World points (..., 2) to integer pixel coordinates; truncates exactly as `WorldSurface.pos2pix`."""
    return ((np.asarray(points, float) - origin) * scaling).astype(np.int64)


def fade_colors(base: tuple[int, int, int], n: int, fade: float) -> np.ndarray:
    """(n, 3) uint8 colours from `base` at the start to `fade` of the way to road grey at the end."""
    f = (fade * np.arange(n) / max(n - 1, 1))[:, None]
    return np.rint((1 - f) * np.array(base) + f * np.array(ROAD_GREY)).astype(np.uint8)


def plot_pixels(pixels: np.ndarray, xy: np.ndarray, colors: np.ndarray, brush: np.ndarray) -> None:
    """Paint (k, 2) pixel points with (k, 3) colours and a brush of offsets into (W, H, 3) pixels."""
    if not len(xy):
        return
    pts = (xy[:, None, :] + brush[None, :, :]).reshape(-1, 2)
    cols = np.repeat(colors, len(brush), axis=0)
    w, h = pixels.shape[0], pixels.shape[1]
    keep = (pts[:, 0] >= 0) & (pts[:, 0] < w) & (pts[:, 1] >= 0) & (pts[:, 1] < h)
    pixels[pts[keep, 0], pts[keep, 1]] = cols[keep]


def dashed_pixels(
    lines: Sequence[np.ndarray],
    colors: np.ndarray,
    starts: Sequence[int] | None = None,
    on: int = 2,
    off: int = 2,
) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of dashed polylines: segment i (point i to i+1) is drawn when i mod (on + off) < on.

    `lines` are (k_j, 2) float pixel coordinates whose first point is sample `starts[j]` (0 if not
    given) of the horizon; segment i gets colour `colors[i]`, so the dash pattern and the fade stay
    tied to the horizon. Returns ((p, 2) int pixels, (p, 3) colours), dense enough to leave no gaps.
    """
    p0s, p1s, cols = [], [], []
    for j, line in enumerate(lines):
        k = len(line) - 1
        if k < 1:
            continue
        k0 = starts[j] if starts is not None else 0
        seg = np.arange(k)
        seg = seg[((seg + k0) % (on + off)) < on]
        p0s.append(line[seg])
        p1s.append(line[seg + 1])
        cols.append(colors[np.minimum(seg + k0, len(colors) - 1)])
    if not p0s:
        return np.zeros((0, 2), np.int64), np.zeros((0, 3), np.uint8)
    p0, p1, col = np.concatenate(p0s), np.concatenate(p1s), np.concatenate(cols)
    d = p1 - p0
    # One sample per pixel of the longest segment (capped: a segment longer than that is a jump).
    m = int(min(np.abs(d).max(initial=1.0), 96)) + 1
    t = np.linspace(0.0, 1.0, m)
    pts = p0[:, None, :] + t[None, :, None] * d[:, None, :]
    return pts.reshape(-1, 2).astype(np.int64), np.repeat(col, m, axis=0)


def outside_car(points: np.ndarray, centre: np.ndarray, length: float) -> tuple[int, np.ndarray]:
    """(k0, points[k0:]): a polyline from the first point that clears the car's body, so lines
    start at its bumper rather than over it (k0 is that point's sample number)."""
    reach = 0.5 * float(length) + 0.5
    d = np.hypot(*(np.asarray(points) - centre).T)
    outside = np.flatnonzero(d >= reach)
    k0 = int(outside[0]) if outside.size else len(points)
    return k0, points[k0:]


def draw_lookaheads(
    pixels: np.ndarray,
    origin: np.ndarray,
    scaling: float,
    lines: Sequence[tuple[int, np.ndarray]],
    colors: np.ndarray | None = None,
) -> None:
    """Green dashed look-aheads: `lines` are (k0, (k, 2) world points from sample k0 of the horizon)."""
    if not lines:
        return
    n = max(k0 + len(g) for k0, g in lines)
    if colors is None or len(colors) < n:
        colors = fade_colors(LOOKAHEAD_GREEN, n, LOOKAHEAD_FADE)
    pts, pcols = dashed_pixels([(g - origin) * scaling for _, g in lines], colors, [k0 for k0, _ in lines])
    plot_pixels(pixels, pts, pcols, SQUARE2)


def draw_actual(
    pixels: np.ndarray,
    origin: np.ndarray,
    scaling: float,
    tracks: Sequence[tuple[int, np.ndarray]],
    first_frame: int = 0,
    colors: np.ndarray | None = None,
) -> None:
    """Red actual tracks: a dot every other sample; `tracks` are (k0, points from sample k0).

    Sample i of a track is frame `first_frame + i` (forward or backward in time: the parity is the
    same); dots sit on even frames, so they keep their place along the track from one video frame
    to the next instead of shimmering.
    """
    if not tracks:
        return
    n = max(k0 + len(r) for k0, r in tracks)
    if colors is None or len(colors) < n:
        colors = fade_colors(ACTUAL_RED, n, ACTUAL_FADE)
    first = [(first_frame + k0) % 2 for k0, _ in tracks]
    dots = [(r[f::2], np.arange(k0 + f, k0 + len(r), 2)) for f, (k0, r) in zip(first, tracks)]
    pts = world_to_pixels(np.concatenate([d for d, _ in dots]), origin, scaling)
    plot_pixels(pixels, pts, colors[np.concatenate([k for _, k in dots])], SQUARE3)


def conflict_marks(ids: np.ndarray, observed: np.ndarray, conflicts: dict) -> tuple[np.ndarray, np.ndarray]:
    """World points of a step's conflict warnings: (rogue positions (k, 2), conflict points (k, 2)).

    `ids` and `observed` are the look-ahead's vehicle ids and current positions; `conflicts` the
    step's warnings (`info["conflicts"]`). A rogue with several warnings gets one ring.
    """
    rogues = np.asarray(conflicts["rogue_ids"], dtype=np.int64)
    if not rogues.size:
        return np.zeros((0, 2)), np.zeros((0, 2))
    row_of = {int(v): k for k, v in enumerate(np.asarray(ids).tolist())}
    rows = sorted({row_of[int(v)] for v in rogues.tolist() if int(v) in row_of})
    return np.asarray(observed, dtype=np.float64)[rows].reshape(-1, 2), np.asarray(conflicts["where"], float)


def draw_conflicts(
    pixels: np.ndarray, origin: np.ndarray, scaling: float, rogue_xy: np.ndarray, points: np.ndarray
) -> None:
    """A ring around each warned rogue and a cross at each predicted conflict point, in orange.

    Both grow with the zoom (the ring just clears a car's body, the cross is 2.4 m wide, never under
    11 pixels) and are 3 pixels thick from 7 px/m up, so they read at any zoom.
    """
    if not (len(rogue_xy) or len(points)):
        return
    radius = max(6.0, 0.9 * scaling * 2.5)  # around a car's body at any zoom
    # One ring point per pixel of its circumference: a closed line.
    angles = np.linspace(0.0, 2 * np.pi, max(40, int(2 * np.pi * radius)), endpoint=False)
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1) * radius
    arm = np.arange(-max(5, int(1.2 * scaling)), max(5, int(1.2 * scaling)) + 1)
    cross = np.concatenate([np.stack([arm, arm], axis=1), np.stack([arm, -arm], axis=1)])
    rings = (world_to_pixels(rogue_xy, origin, scaling)[:, None, :] + ring.astype(np.int64)[None]).reshape(
        -1, 2
    )
    crosses = (world_to_pixels(points, origin, scaling)[:, None, :] + cross[None]).reshape(-1, 2)
    marks = np.concatenate([rings, crosses])
    brush = SQUARE3 if scaling >= 7.0 else SQUARE2
    plot_pixels(pixels, marks, np.tile(np.array(CONFLICT_ORANGE, np.uint8), (len(marks), 1)), brush)


def draw_edge_arrows(
    pixels: np.ndarray,
    origin: np.ndarray,
    scaling: float,
    lines: Sequence[tuple[int, np.ndarray]],
    color: tuple[int, int, int] = LOOKAHEAD_GREEN,
) -> None:
    """A chevron at the frame's left or right edge where a drawn look-ahead runs out of the frame,
    so a cut line is never taken for a short one."""
    w, h = pixels.shape[0], pixels.shape[1]
    drawn = [line for _, line in lines if len(line)]
    if not drawn:
        return
    # Most lines end inside the frame: test all their last points at once, look closer at the rest.
    ends = (np.array([line[-1] for line in drawn]) - origin) * scaling
    out = (ends[:, 0] < 0) | (ends[:, 0] >= w) | (ends[:, 1] < 0) | (ends[:, 1] >= h)
    size = max(5, int(1.2 * scaling))
    arm = np.arange(size + 1)
    tips = []
    for j in np.flatnonzero(out).tolist():
        px = (np.asarray(drawn[j]) - origin) * scaling
        inside = (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
        if not inside.any():
            continue
        last = np.flatnonzero(inside)[-1]
        y = int(np.clip(px[last, 1], size, h - 1 - size))
        if px[last + 1, 0] >= w:
            tips.append((w - 2, y, -1))
        elif px[last + 1, 0] < 0:
            tips.append((1, y, 1))
    if not tips:
        return
    pts = np.concatenate(
        [np.stack([x + d * np.r_[arm, arm], y + np.r_[arm, -arm]], axis=1) for x, y, d in tips]
    ).astype(np.int64)
    plot_pixels(pixels, pts, np.tile(np.array(color, np.uint8), (len(pts), 1)), SQUARE2)


def live_lookaheads(env: Any) -> list[tuple[int, np.ndarray]]:
    """The online predictor's current look-aheads of `env`, each starting at its car's bumper."""
    base = env.unwrapped
    op = getattr(base, "online_predictor", None)
    if op is None:
        return []
    current = op.current
    ready = np.flatnonzero(np.asarray(current.ready, bool))
    if not ready.size:
        return []
    lengths = {v.vehicle_id: float(v.LENGTH) for v in base.road.vehicles if getattr(v, "is_rogue", False)}
    return [
        outside_car(current.positions[i], current.observed[i], lengths.get(int(current.ids[i]), 5.0))
        for i in ready.tolist()
    ]


def quiet_headless_sdl() -> None:
    """With no display at all, SDL's dummy video driver: an off-screen frame needs none, and SDL
    otherwise probes for one and prints an XDG_RUNTIME_DIR error line. highway-env disables its
    viewers under it; `enable_offscreen` turns an off-screen one back on."""
    import os

    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")


def enable_offscreen(viewer: Any) -> None:
    """highway-env turns its viewer off under SDL_VIDEODRIVER=dummy, but an off-screen surface needs
    no display: drawing it works headless."""
    viewer.enabled = bool(viewer.offscreen) or viewer.enabled


def render_rgb_array(env: Any) -> np.ndarray:
    """highway-env's rgb_array frame of `env` with the live look-aheads drawn on it, (H, W, 3) uint8."""
    base = env.unwrapped
    if base.viewer is None:
        quiet_headless_sdl()
        from highway_env.envs.common.graphics import EnvViewer

        base.viewer = EnvViewer(base)
        enable_offscreen(base.viewer)
    base.enable_auto_render = True
    viewer = base.viewer
    viewer.display()
    surface = viewer.sim_surface
    import pygame

    lines = live_lookaheads(base)
    op = getattr(base, "online_predictor", None)
    conflicts = getattr(base, "conflicts", None)
    if (lines or (conflicts is not None and len(conflicts["rogue_ids"]))) and viewer.enabled:
        pixels = pygame.surfarray.pixels3d(surface)
        origin, scaling = np.asarray(surface.origin, float), float(surface.scaling)
        try:
            if lines:
                draw_lookaheads(pixels, origin, scaling, lines)
            if op is not None and conflicts is not None:
                draw_conflicts(
                    pixels, origin, scaling, *conflict_marks(op.current.ids, op.current.observed, conflicts)
                )
        finally:
            del pixels  # unlocks the surface
    return viewer.get_image()
