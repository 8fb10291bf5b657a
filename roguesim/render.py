"""Headless frames of rogue traffic with MNN look-ahead overlays drawn on top of road and vehicles.

A frame is drawn from a `FrameState` (plain arrays recorded from the env), not from the live env,
so the drawing can run after the simulation has finished and knows each rogue vehicle's actual
future. Drawing needs no display: everything goes to an off-screen pygame surface, so it works with
no `DISPLAY` and under `SDL_VIDEODRIVER=dummy` (where highway-env's own viewer disables itself and
returns black frames).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Sequence

import numpy as np

# pygame prints a banner on import; the library must stay quiet.
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402
from highway_env.road.graphics import LaneGraphics, RoadGraphics, WorldSurface  # noqa: E402
from highway_env.road.lane import StraightLane  # noqa: E402
from highway_env.vehicle.graphics import VehicleGraphics  # noqa: E402

from roguesim.errors import RoguesimError  # noqa: E402

if TYPE_CHECKING:
    from highway_env.road.road import Road

ROAD_GREY = (100, 100, 100)
LOOKAHEAD_GREEN = (20, 235, 20)
ACTUAL_RED = (255, 30, 30)
EGO_COLOR = (50, 200, 0)
NORMAL_COLOR = (100, 200, 255)
ROGUE_COLOR = (255, 150, 20)
CRASHED_COLOR = (255, 100, 100)
HUD_TEXT = (255, 255, 255)

KIND_NORMAL, KIND_ROGUE, KIND_EGO = 0, 1, 2
_KIND_COLORS = {KIND_NORMAL: NORMAL_COLOR, KIND_ROGUE: ROGUE_COLOR, KIND_EGO: EGO_COLOR}


@dataclass(frozen=True)
class RenderSettings:
    """Frame size, zoom and which layers to draw."""

    width: int = 1280
    height: int = 320
    scaling: float = 5.5  # pixels per metre (zoom); highway-env's default
    centering: tuple[float, float] = (0.3, 0.5)  # where the followed vehicle sits in the frame
    hud: bool = True
    labels: bool = True  # rogue vehicle ids next to their cars
    lookahead: bool = True
    actual: bool = True
    fade: float = 0.8  # how far the look-ahead colour fades toward the road grey at the horizon

    def __post_init__(self) -> None:
        if not (16 <= self.width <= 7680 and 16 <= self.height <= 4320):
            raise RoguesimError(f"frame size {self.width}x{self.height}: each side must be 16..7680")
        if not (0.2 <= self.scaling <= 100.0):
            raise RoguesimError(f"scaling {self.scaling}: must be 0.2..100 pixels per metre")


@dataclass
class FrameState:
    """Everything one frame shows, as arrays: vehicles, rogue look-aheads, the live RMSE."""

    time: float
    ids: np.ndarray  # (m,) int64 vehicle ids
    positions: np.ndarray  # (m, 2) world metres
    headings: np.ndarray  # (m,) radians
    lengths: np.ndarray  # (m,) metres
    widths: np.ndarray  # (m,) metres
    kinds: np.ndarray  # (m,) int8: KIND_NORMAL, KIND_ROGUE, KIND_EGO
    crashed: np.ndarray  # (m,) bool
    pred_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (n,) rogue ids
    pred_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 2)))  # (n, K, 2)
    rmse: dict[float, float] = field(default_factory=dict)  # horizon seconds -> live RMSE metres

    @property
    def rogue_count(self) -> int:
        """Number of rogue vehicles on the road."""
        return int(np.count_nonzero(self.kinds == KIND_ROGUE))

    def position_of(self, vehicle_id: int) -> np.ndarray | None:
        """World position of one vehicle, or None when it is not on the road in this frame."""
        rows = np.flatnonzero(self.ids == vehicle_id)
        return self.positions[rows[0]] if rows.size else None


class TrackStore:
    """Every rogue vehicle's position in every frame (NaN where absent): the actual past and future."""

    def __init__(self, n_frames: int) -> None:
        self.n_frames = n_frames
        self._tracks: dict[int, np.ndarray] = {}

    def add(self, index: int, ids: np.ndarray, positions: np.ndarray) -> None:
        """Record the positions of vehicles `ids` at frame `index`."""
        for vid, pos in zip(ids.tolist(), positions):
            track = self._tracks.get(vid)
            if track is None:
                track = self._tracks[vid] = np.full((self.n_frames, 2), np.nan)
            track[index] = pos

    def add_frame(self, index: int, frame: FrameState) -> None:
        """Record the rogue vehicles of one frame."""
        rogue = frame.kinds == KIND_ROGUE
        self.add(index, frame.ids[rogue], frame.positions[rogue])

    def ids(self) -> list[int]:
        """Ids of every vehicle recorded."""
        return list(self._tracks)

    def future(self, vehicle_id: int, index: int, steps: int) -> np.ndarray:
        """Positions at frames index..index+steps while the vehicle stays on the road, (k, 2)."""
        return self._run(vehicle_id, index, min(index + steps + 1, self.n_frames), forward=True)

    def past(self, vehicle_id: int, index: int, steps: int) -> np.ndarray:
        """Positions at frames index, index-1, ..., index-steps (newest first), (k, 2)."""
        return self._run(vehicle_id, max(index - steps, 0), index + 1, forward=False)

    def _run(self, vehicle_id: int, start: int, stop: int, forward: bool) -> np.ndarray:
        track = self._tracks.get(vehicle_id)
        if track is None or stop <= start:
            return np.zeros((0, 2))
        pts = track[start:stop] if forward else track[start:stop][::-1]
        # The run ends at the first frame the vehicle is absent (it left the road; a recycled
        # vehicle comes back with a new id).
        gaps = np.flatnonzero(np.isnan(pts[:, 0]))
        return pts[: gaps[0]] if gaps.size else pts


def world_to_pixels(points: np.ndarray, origin: np.ndarray, scaling: float) -> np.ndarray:
    """World points (..., 2) to integer pixel coordinates; truncates exactly as `WorldSurface.pos2pix`."""
    return ((np.asarray(points, float) - origin) * scaling).astype(np.int64)


def _fade_colors(base: tuple[int, int, int], n: int, fade: float) -> np.ndarray:
    """(n, 3) uint8 colours from `base` at the start to `fade` of the way to road grey at the end."""
    f = (fade * np.arange(n) / max(n - 1, 1))[:, None]
    return np.rint((1 - f) * np.array(base) + f * np.array(ROAD_GREY)).astype(np.uint8)


_SQUARE2 = np.array([(0, 0), (1, 0), (0, 1), (1, 1)])
_SQUARE3 = np.array([(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)])


def _plot(pixels: np.ndarray, xy: np.ndarray, colors: np.ndarray, brush: np.ndarray) -> None:
    """Paint (k, 2) pixel points with (k, 3) colours and a brush of offsets, clipped to the frame."""
    if not len(xy):
        return
    pts = (xy[:, None, :] + brush[None, :, :]).reshape(-1, 2)
    cols = np.repeat(colors, len(brush), axis=0)
    w, h = pixels.shape[0], pixels.shape[1]
    keep = (pts[:, 0] >= 0) & (pts[:, 0] < w) & (pts[:, 1] >= 0) & (pts[:, 1] < h)
    pixels[pts[keep, 0], pts[keep, 1]] = cols[keep]


def dashed_pixels(
    lines: Sequence[np.ndarray], colors: np.ndarray, on: int = 2, off: int = 2
) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of dashed polylines: segment i is drawn when (i // on) is even-numbered in on+off steps.

    `lines` are (k_j, 2) float pixel coordinates; segment i of every line gets colour `colors[i]`.
    Returns ((p, 2) int pixels, (p, 3) colours), sampled densely enough to leave no gaps.
    """
    p0s, p1s, cols = [], [], []
    for line in lines:
        k = len(line) - 1
        if k < 1:
            continue
        seg = np.arange(k)
        seg = seg[(seg % (on + off)) < on]
        p0s.append(line[seg])
        p1s.append(line[seg + 1])
        cols.append(colors[np.minimum(seg, len(colors) - 1)])
    if not p0s:
        return np.zeros((0, 2), np.int64), np.zeros((0, 3), np.uint8)
    p0, p1, col = np.concatenate(p0s), np.concatenate(p1s), np.concatenate(cols)
    d = p1 - p0
    # One sample per pixel of the longest segment (capped: a segment longer than that is a jump).
    m = int(min(np.abs(d).max(initial=1.0), 96)) + 1
    t = np.linspace(0.0, 1.0, m)
    pts = p0[:, None, :] + t[None, :, None] * d[:, None, :]
    return pts.reshape(-1, 2).astype(np.int64), np.repeat(col, m, axis=0)


class _DrawnVehicle:
    """The few attributes highway-env's `VehicleGraphics.display` reads, from recorded arrays."""

    __slots__ = ("position", "heading", "LENGTH", "WIDTH", "color", "crashed")

    def __init__(self, position, heading, length, width, color, crashed) -> None:  # type: ignore[no-untyped-def]
        self.position = position
        self.heading = heading
        self.LENGTH = length
        self.WIDTH = width
        self.color = color
        self.crashed = crashed


class _RoadBackground:
    """Road lanes drawn once into a tile and blitted with an offset (straight x-aligned roads)."""

    def __init__(self, road: Road, surface: WorldSurface) -> None:
        self.road = road
        self.scaling = surface.scaling
        self.tile: pygame.Surface | None = None
        lanes = road.network.lanes_list()
        straight = lanes and all(
            isinstance(l, StraightLane)
            and l.start[1] == l.end[1]
            and l.end[0] > l.start[0]
            and l.start[0] == lanes[0].start[0]
            for l in lanes
        )
        if not straight:
            return
        self.x0 = float(lanes[0].start[0])
        self.x1 = float(min(l.end[0] for l in lanes))
        self.period = LaneGraphics.STRIPE_SPACING
        w, h = surface.get_size()
        self.view_w = w / self.scaling
        # Lines sit at lane centre +- width/2; the tile spans them plus a margin for stripe width.
        ys = [l.start[1] + s * l.width / 2 for l in lanes for s in (-1, 1)]
        pad = 2.0
        self.y_top = min(ys) - pad
        tile_w = w + int(np.ceil(self.period * self.scaling)) + 2
        tile_h = int(np.ceil((max(ys) - min(ys) + 2 * pad) * self.scaling)) + 2
        # The tile is drawn by highway-env's own lane drawing, far enough from the road's start
        # that no stripe is clipped; lines repeat every STRIPE_SPACING metres along the road.
        k = int(np.ceil(2 * (tile_w + tile_h) / self.scaling / self.period)) + 1
        tile_x = self.x0 + k * self.period
        if tile_x + 2 * (tile_w + tile_h) / self.scaling > self.x1:
            return  # road too short to be worth a tile
        tile = WorldSurface((tile_w, tile_h), 0, pygame.Surface((tile_w, tile_h)))
        tile.scaling = self.scaling
        tile.origin = np.array([tile_x, self.y_top])
        RoadGraphics.display(road, tile)
        self.tile = tile

    def draw(self, surface: WorldSurface) -> None:
        """Fill `surface` with the road as seen from `surface.origin`."""
        ox, oy = float(surface.origin[0]), float(surface.origin[1])
        if self.tile is None or ox < self.x0 or ox + self.view_w > self.x1:
            RoadGraphics.display(self.road, surface)  # near a road end: stripes are clipped there
            return
        frac = (ox - self.x0) % self.period
        surface.fill(ROAD_GREY)
        surface.blit(self.tile, (-round(frac * self.scaling), round((self.y_top - oy) * self.scaling)))


def road_lateral_extent(road: Road) -> tuple[float, float] | None:
    """(y_min, y_max) of a road whose lanes are all straight and x-aligned, else None."""
    lanes = road.network.lanes_list()
    if not lanes or not all(isinstance(l, StraightLane) and l.start[1] == l.end[1] for l in lanes):
        return None
    ys = [l.start[1] + s * l.width / 2 for l in lanes for s in (-1, 1)]
    return min(ys), max(ys)


class FrameRenderer:
    """Draws `FrameState`s: road, vehicles, look-ahead and actual-track overlays, heads-up text."""

    def __init__(self, road: Road, settings: RenderSettings | None = None) -> None:
        self.settings = settings or RenderSettings()
        s = self.settings
        pygame.font.init()  # fonts need no display
        size = (s.width, s.height)
        self.surface = WorldSurface(size, 0, pygame.Surface(size))
        self.surface.scaling = s.scaling
        self.surface.centering_position = list(s.centering)
        self.road = road
        self.background = _RoadBackground(road, self.surface)
        extent = road_lateral_extent(road)
        # A road that fits in the frame is held still vertically, so a zig-zagging followed car
        # does not shake the picture.
        fits = extent is not None and (extent[1] - extent[0] + 4) * s.scaling <= s.height
        self.fixed_y = (extent[0] + extent[1]) / 2 if fits else None
        self.font = pygame.font.Font(None, max(14, s.height // 15))
        self.label_font = pygame.font.Font(None, max(14, int(s.scaling * 3)))
        self._labels: dict[int, pygame.Surface] = {}
        self._green: dict[int, np.ndarray] = {}
        self._red: dict[int, np.ndarray] = {}

    def camera_origin(self, centre: np.ndarray) -> np.ndarray:
        """World position of the frame's top-left corner when looking at `centre`."""
        c = np.array(centre, float)
        if self.fixed_y is not None:
            c[1] = self.fixed_y
        self.surface.move_display_window_to(c)
        return self.surface.origin

    def draw(
        self,
        frame: FrameState,
        centre: np.ndarray,
        actual: dict[int, np.ndarray] | None = None,
        actual_label: str = "actual",
    ) -> bytes:
        """Draw one frame looking at world point `centre` and return it as RGB bytes (H*W*3).

        `actual` maps rogue ids to their actual trajectory (k, 2) in world metres (future or past).
        """
        s = self.settings
        surf = self.surface
        origin = self.camera_origin(centre)
        self.background.draw(surf)
        in_view = self._draw_vehicles(frame, origin)
        self._draw_overlays(frame, origin, in_view, actual or {})
        if s.labels:
            self._draw_labels(frame, origin, in_view)
        if s.hud:
            self._draw_hud(frame, int(np.count_nonzero(in_view & (frame.kinds == KIND_ROGUE))), actual_label)
        return pygame.image.tobytes(surf, "RGB")

    def _in_view(self, pix: np.ndarray, margin: int = 50) -> np.ndarray:
        s = self.settings
        return (
            (pix[:, 0] > -margin)
            & (pix[:, 0] < s.width + margin)
            & (pix[:, 1] > -margin)
            & (pix[:, 1] < s.height + margin)
        )

    def _draw_vehicles(self, frame: FrameState, origin: np.ndarray) -> np.ndarray:
        """Vehicles in view with highway-env's own vehicle drawing; returns the in-view mask."""
        pix = world_to_pixels(frame.positions, origin, self.surface.scaling)
        in_view = self._in_view(pix)
        for i in np.flatnonzero(in_view):
            color = CRASHED_COLOR if frame.crashed[i] else _KIND_COLORS[int(frame.kinds[i])]
            v = _DrawnVehicle(
                frame.positions[i], float(frame.headings[i]), float(frame.lengths[i]),
                float(frame.widths[i]), color, bool(frame.crashed[i]),
            )
            VehicleGraphics.display(v, self.surface, offscreen=True)
        return in_view

    def _colors(self, cache: dict[int, np.ndarray], base: tuple[int, int, int], n: int, fade: float) -> np.ndarray:
        if n not in cache:
            cache[n] = _fade_colors(base, n, fade)
        return cache[n]

    def _draw_overlays(
        self, frame: FrameState, origin: np.ndarray, in_view: np.ndarray, actual: dict[int, np.ndarray]
    ) -> None:
        s = self.settings
        visible = frame.ids[in_view & (frame.kinds == KIND_ROGUE)]
        if not visible.size:
            return
        sc = self.surface.scaling
        reds, greens = [], []
        if s.actual:
            for vid in visible.tolist():
                pts = actual.get(vid)
                if pts is not None and len(pts):
                    reds.append(pts)
        if s.lookahead and frame.pred_ids.size:
            vis = set(visible.tolist())
            for j, vid in enumerate(frame.pred_ids.tolist()):
                if vid in vis:
                    greens.append(frame.pred_positions[j])
        if not reds and not greens:
            return
        pixels = pygame.surfarray.pixels3d(self.surface)
        try:
            if reds:
                # Red actual track: a dot every other sample (0.1 s at 20 Hz), dotted at speed.
                n = max(len(r) for r in reds)
                cols = self._colors(self._red, ACTUAL_RED, n, 0.3)
                # Sample 0 is the car itself: the dots start 0.1 s away from it.
                pts = world_to_pixels(np.concatenate([r[2::2] for r in reds]), origin, sc)
                _plot(pixels, pts, np.concatenate([cols[2 : len(r) : 2] for r in reds]), _SQUARE3)
            if greens:
                n = max(len(g) for g in greens)
                cols = self._colors(self._green, LOOKAHEAD_GREEN, n, s.fade)
                lines = [(g - origin) * sc for g in greens]
                pts, pcols = dashed_pixels(lines, cols)
                _plot(pixels, pts, pcols, _SQUARE2)
        finally:
            del pixels  # unlocks the surface for blits

    def _draw_labels(self, frame: FrameState, origin: np.ndarray, in_view: np.ndarray) -> None:
        rogue = np.flatnonzero(in_view & (frame.kinds == KIND_ROGUE))
        if not rogue.size:
            return
        pix = world_to_pixels(frame.positions[rogue], origin, self.surface.scaling)
        dy = int(self.surface.scaling * 1.4) + 1
        for vid, (x, y) in zip(frame.ids[rogue].tolist(), pix.tolist()):
            label = self._labels.get(vid)
            if label is None:
                label = self._labels[vid] = self.label_font.render(str(vid), True, (255, 255, 255))
            self.surface.blit(label, (x - label.get_width() // 2, y - dy - label.get_height()))

    def _draw_hud(self, frame: FrameState, rogue_in_view: int, actual_label: str) -> None:
        def fmt(h: float) -> str:
            v = frame.rmse.get(h, float("nan"))
            return "--" if not np.isfinite(v) else f"{v:.2f} m"

        left = (
            f"t {frame.time:5.1f} s   rogue vehicles {frame.rogue_count} ({rogue_in_view} in view)   "
            f"live RMSE 1 s {fmt(1.0)}   5 s {fmt(5.0)}"
        )
        right = f"green: MNN 5 s look-ahead   red: {actual_label}"
        y = 4
        for text, x in ((left, 6), (right, None)):
            img = self.font.render(text, True, HUD_TEXT)
            box = pygame.Surface((img.get_width() + 8, img.get_height() + 4), pygame.SRCALPHA)
            box.fill((0, 0, 0, 150))
            xx = x if x is not None else self.settings.width - box.get_width() - 4
            if x is None and xx < 6 + 8 + self.font.size(left)[0]:
                y += box.get_height() + 2  # narrow frame: legend on its own line
                xx = 4
            box.blit(img, (4, 2))
            self.surface.blit(box, (xx - 2, y - 2))


def frame_is_blank(rgb: bytes | np.ndarray) -> bool:
    """True when a frame is a single colour (e.g. the all-black frames of a disabled viewer)."""
    a = np.frombuffer(rgb, np.uint8) if isinstance(rgb, (bytes, bytearray)) else np.asarray(rgb)
    return bool(a.size == 0 or a.min() == a.max())


def as_image(rgb: bytes, settings: RenderSettings) -> np.ndarray:
    """RGB bytes from `FrameRenderer.draw` as an (H, W, 3) uint8 array (no copy)."""
    return np.frombuffer(rgb, np.uint8).reshape(settings.height, settings.width, 3)


def actual_tracks(
    tracks: TrackStore, frame: FrameState, index: int, steps: int, future: bool
) -> dict[int, np.ndarray]:
    """Each rogue vehicle's actual future (frames index..index+steps) or past, keyed by id."""
    out: dict[int, np.ndarray] = {}
    for vid in frame.ids[frame.kinds == KIND_ROGUE].tolist():
        pts = tracks.future(vid, index, steps) if future else tracks.past(vid, index, steps)
        if len(pts) > 1:
            out[vid] = pts
    return out
