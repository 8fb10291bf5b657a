"""Drawing `FrameState`s headless: road, vehicles (as highway-env draws them), look-ahead and
actual-track overlays (envs.overlay's implementation), heads-up text.

Everything goes to an off-screen pygame surface, so it works with no `DISPLAY` and under
`SDL_VIDEODRIVER=dummy` (where highway-env's own viewer disables itself and returns black frames).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

# pygame prints a banner on import; the library must stay quiet.
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame
from highway_env.road.graphics import LaneGraphics, RoadGraphics, WorldSurface
from highway_env.road.lane import StraightLane
from highway_env.vehicle.graphics import VehicleGraphics

from roguesim.envs.overlay import (
    ACTUAL_FADE,
    ACTUAL_RED,
    CONFLICT_ORANGE,
    LOOKAHEAD_GREEN,
    ROAD_GREY,
    draw_actual,
    draw_conflicts,
    draw_edge_arrows,
    draw_lookaheads,
    fade_colors,
    outside_car,
    world_to_pixels,
)
from roguesim.frames import KIND_EGO, KIND_NORMAL, KIND_ROGUE, FrameState
from roguesim.pixels import frame_is_blank, pixel_format, to_rgb
from roguesim.render_settings import DEFAULT_BEHIND, DEFAULT_SIZE, DEFAULT_ZOOM, RenderSettings

if TYPE_CHECKING:
    from highway_env.road.road import Road

EGO_COLOR = (50, 200, 0)
NORMAL_COLOR = (100, 200, 255)
ROGUE_COLOR = (255, 150, 20)
CRASHED_COLOR = (255, 100, 100)
HUD_TEXT = (255, 255, 255)
_KIND_COLORS = {KIND_NORMAL: NORMAL_COLOR, KIND_ROGUE: ROGUE_COLOR, KIND_EGO: EGO_COLOR}
__all__ = [
    "ACTUAL_RED",
    "DEFAULT_BEHIND",
    "DEFAULT_SIZE",
    "DEFAULT_ZOOM",
    "LOOKAHEAD_GREEN",
    "ROAD_GREY",
    "FrameRenderer",
    "RenderSettings",
    "frame_is_blank",
    "to_rgb",
    "world_to_pixels",
]


class _VehicleSprites:
    """highway-env's vehicle picture (body, headlights, outline), built once per size and colour.

    `VehicleGraphics.display` rebuilds the same small surface for every vehicle in every frame;
    the drawing here is the same (its own `blit_rotate`, same sizes) from a cache.
    """

    TIRE = 1.0  # as in VehicleGraphics.display: the picture is LENGTH + 2 m square
    HEADLIGHT = (0.72, 0.6)

    def __init__(self, surface: WorldSurface) -> None:
        self.surface = surface
        self._cache: dict[tuple[float, float, tuple[int, ...]], pygame.Surface] = {}

    def sprite(self, length: float, width: float, color: tuple[int, ...]) -> pygame.Surface:
        """The unrotated picture of one vehicle."""
        key = (length, width, color)
        img = self._cache.get(key)
        if img is None:
            pix, t = self.surface.pix, self.TIRE
            hl, hw = self.HEADLIGHT
            full = length + 2 * t
            img = pygame.Surface((pix(full), pix(full)), flags=pygame.SRCALPHA)
            rect = (pix(t), pix(full / 2 - width / 2), pix(length), pix(width))
            light = VehicleGraphics.lighten(color)
            pygame.draw.rect(img, color, rect, 0)
            pygame.draw.rect(
                img, light, (pix(t + length - hl), pix(full / 2 - (1.4 * width) / 3), pix(hl), pix(hw)), 0
            )
            pygame.draw.rect(
                img, light, (pix(t + length - hl), pix(full / 2 + (0.6 * width) / 5), pix(hl), pix(hw)), 0
            )
            pygame.draw.rect(img, VehicleGraphics.BLACK, rect, 1)
            self._cache[key] = img
        return img

    def draw(
        self, pix: tuple[int, int], heading: float, length: float, width: float, color: tuple[int, ...]
    ) -> None:
        """Draw one vehicle centred on pixel `pix`, as `VehicleGraphics.display` places it."""
        img = self.sprite(length, width, color)
        if abs(heading) > 2 * np.pi / 180:
            VehicleGraphics.blit_rotate(self.surface, img, pix, np.rad2deg(-heading))
        else:
            # blit_rotate at angle 0 reduces to this (highway-env ignores headings under 2 degrees).
            w, h = img.get_size()
            self.surface.blit(img, (pix[0] - w / 2, pix[1] - h / 2))


class _RoadBackground:
    """Road lanes drawn once into a tile and blitted with an offset (straight x-aligned roads)."""

    def __init__(self, road: Road, surface: WorldSurface) -> None:
        self.road = road
        self.scaling = surface.scaling
        self.tile: pygame.Surface | None = None
        lanes = road.network.lanes_list()
        straight = lanes and all(
            isinstance(ln, StraightLane)
            and ln.start[1] == ln.end[1]
            and ln.end[0] > ln.start[0]
            and ln.start[0] == lanes[0].start[0]
            for ln in lanes
        )
        if not straight:
            return
        self.x0 = float(lanes[0].start[0])
        self.x1 = float(min(ln.end[0] for ln in lanes))
        self.period = LaneGraphics.STRIPE_SPACING
        w, h = surface.get_size()
        self.view_w = w / self.scaling
        # Lines sit at lane centre +- width/2; the tile spans them plus a margin for stripe width.
        ys = [ln.start[1] + s * ln.width / 2 for ln in lanes for s in (-1, 1)]
        # The tile reaches a frame height beyond the outer lines on both sides, so that one blit
        # covers the whole frame whenever the road is in view (no fill needed).
        pad = 2.0 + h / self.scaling
        self.y_top = min(ys) - pad
        self.frame_h = h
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
        dy = round((self.y_top - oy) * self.scaling)
        if dy > 0 or dy + self.tile.get_height() < self.frame_h:
            surface.fill(ROAD_GREY)  # looking far off the road: the tile covers part of the frame
        surface.blit(self.tile, (-round(frac * self.scaling), dy))


def road_lateral_extent(road: Road) -> tuple[float, float] | None:
    """(y_min, y_max) of a road whose lanes are all straight and x-aligned, else None."""
    lanes = road.network.lanes_list()
    if not lanes or not all(isinstance(ln, StraightLane) and ln.start[1] == ln.end[1] for ln in lanes):
        return None
    ys = [ln.start[1] + s * ln.width / 2 for ln in lanes for s in (-1, 1)]
    return min(ys), max(ys)


class FrameRenderer:
    """Draws `FrameState`s: road, vehicles, look-ahead and actual-track overlays, heads-up text."""

    def __init__(
        self,
        road: Road,
        settings: RenderSettings | None = None,
        rogue_color: tuple[int, int, int] = ROGUE_COLOR,
    ) -> None:
        self.settings = settings or RenderSettings()
        self.colors = {**_KIND_COLORS, KIND_ROGUE: tuple(rogue_color)}
        s = self.settings
        pygame.font.init()  # fonts need no display
        frame_size = (s.width, s.height)
        self.surface = WorldSurface(frame_size, 0, pygame.Surface(frame_size))
        self.surface.scaling = s.scaling
        self.surface.centering_position = [min(s.behind * s.scaling / s.width, 0.3), 0.5]
        self.road = road
        self.background = _RoadBackground(road, self.surface)
        self.sprites = _VehicleSprites(self.surface)
        self.pixel_format = pixel_format(self.surface)
        extent = road_lateral_extent(road)
        # A road that fits in the frame is held still vertically, so a zig-zagging followed car
        # does not shake the picture.
        self.fixed_y: float | None = None
        margin = 0
        if extent is not None and (extent[1] - extent[0] + 4) * s.scaling <= s.height:
            self.fixed_y = (extent[0] + extent[1]) / 2
            # Rows above (and below) a road held still: the heads-up line and the legend go there,
            # off the traffic, when a line of text fits.
            margin = int(s.height / 2 - (extent[1] - extent[0]) / 2 * s.scaling) - 3
        size = max(14, min(26, int(margin * 0.8)))
        self.font = pygame.font.Font(None, size)
        self.hud_margin = margin if margin >= self.font.get_height() + 6 else 0
        if not self.hud_margin:
            self.font = pygame.font.Font(None, max(14, min(26, s.height // 15)))
        self._legends: dict[str, pygame.Surface] = {}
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
        actual_start: int = 0,
    ) -> bytes:
        """Draw one frame looking at world point `centre`; returns its bytes in `self.pixel_format`.

        `actual` maps rogue ids to their actual trajectory (k, 2) in world metres (future or past);
        `actual_label` names it in the legend; `actual_start` is the frame number of their first point
        (dots sit on even frame numbers, so they stay put from frame to frame). `draw_rgb` gives an
        RGB array instead.
        """
        s = self.settings
        surf = self.surface
        origin = self.camera_origin(centre)
        self.background.draw(surf)
        in_view = self._draw_vehicles(frame, origin)
        self._draw_overlays(frame, origin, in_view, actual or {}, actual_start)
        if s.labels:
            self._draw_labels(frame, origin, in_view)
        if s.hud:
            self._draw_hud(frame, int(np.count_nonzero(in_view & (frame.kinds == KIND_ROGUE))), actual_label)
        return self.capture()

    @property
    def view_ahead(self) -> float:
        """Metres of road the frame shows ahead of the followed car's centre."""
        return (1.0 - self.surface.centering_position[0]) * self.settings.width / self.settings.scaling

    def lookahead_overrun(self, frame: FrameState, vehicle_id: int) -> float | None:
        """How far (metres) `vehicle_id`'s look-ahead reaches past the edges of the last frame drawn:
        0.0 when it is drawn whole, None when the vehicle has no look-ahead in `frame`."""
        rows = np.flatnonzero(frame.pred_ids == vehicle_id)
        if not rows.size:
            return None
        s = self.settings
        rel = (frame.pred_positions[rows[0]] - self.surface.origin) * s.scaling
        over = np.maximum.reduce(
            [-rel[:, 0], rel[:, 0] - (s.width - 1), -rel[:, 1], rel[:, 1] - (s.height - 1)]
        )
        return max(float(over.max()), 0.0) / s.scaling

    def capture(self) -> bytes:
        """The surface's pixels as bytes in `self.pixel_format` (an ffmpeg pixel format name)."""
        if self.pixel_format == "rgb24":
            return pygame.image.tobytes(self.surface, "RGB")
        # The 32-bit surface's own memory, copied once: 0.1 ms against 1 ms for an RGB repack;
        # ffmpeg converts in its own process.
        return self.surface.get_buffer().raw

    def to_rgb(self, data: bytes) -> np.ndarray:
        """Bytes from `draw` as an (H, W, 3) uint8 RGB array."""
        return to_rgb(data, self.pixel_format, self.settings.width, self.settings.height)

    def draw_rgb(self, *args, **kwargs) -> np.ndarray:  # type: ignore[no-untyped-def]
        """`draw`, returning an (H, W, 3) uint8 RGB array."""
        return self.to_rgb(self.draw(*args, **kwargs))

    def _in_view(self, pix: np.ndarray, margin: int = 50) -> np.ndarray:
        s = self.settings
        return (
            (pix[:, 0] > -margin)
            & (pix[:, 0] < s.width + margin)
            & (pix[:, 1] > -margin)
            & (pix[:, 1] < s.height + margin)
        )

    def _draw_vehicles(self, frame: FrameState, origin: np.ndarray) -> np.ndarray:
        """Vehicles in view, drawn as highway-env draws them; returns the in-view mask."""
        pix = world_to_pixels(frame.positions, origin, self.surface.scaling)
        in_view = self._in_view(pix)
        idx = np.flatnonzero(in_view)
        kinds, crashed = frame.kinds[idx].tolist(), frame.crashed[idx].tolist()
        colors = [CRASHED_COLOR if c else self.colors[k] for k, c in zip(kinds, crashed)]
        for p, h, ln, wd, col in zip(
            pix[idx].tolist(),
            frame.headings[idx].tolist(),
            frame.lengths[idx].tolist(),
            frame.widths[idx].tolist(),
            colors,
        ):
            self.sprites.draw(p, h, ln, wd, col)
        return in_view

    def _colors(
        self, cache: dict[int, np.ndarray], base: tuple[int, int, int], n: int, fade: float
    ) -> np.ndarray:
        if n not in cache:
            cache[n] = fade_colors(base, n, fade)
        return cache[n]

    def _draw_overlays(
        self,
        frame: FrameState,
        origin: np.ndarray,
        in_view: np.ndarray,
        actual: dict[int, np.ndarray],
        actual_start: int,
    ) -> None:
        s = self.settings
        visible = frame.ids[in_view & (frame.kinds == KIND_ROGUE)]
        if not visible.size:
            return
        sc = self.surface.scaling
        rows = {vid: i for i, vid in enumerate(frame.ids.tolist()) if in_view[i]}
        reds, greens = [], []
        if s.actual:
            for vid in visible.tolist():
                pts = actual.get(vid)
                if pts is not None and len(pts):
                    reds.append(outside_car(pts, frame.positions[rows[vid]], frame.lengths[rows[vid]]))
        if s.lookahead and frame.pred_ids.size:
            for j, vid in enumerate(frame.pred_ids.tolist()):
                if vid in rows:
                    row = rows[vid]
                    greens.append(
                        outside_car(frame.pred_positions[j], frame.positions[row], frame.lengths[row])
                    )
        warn = s.lookahead and (len(frame.warned_xy) or len(frame.conflict_points))
        if not reds and not greens and not warn:
            return
        pixels = pygame.surfarray.pixels3d(self.surface)
        try:
            if reds:
                cols = self._colors(self._red, ACTUAL_RED, max(k0 + len(r) for k0, r in reds), ACTUAL_FADE)
                draw_actual(pixels, origin, sc, reds, actual_start, cols)
            if greens:
                cols = self._colors(
                    self._green, LOOKAHEAD_GREEN, max(k0 + len(g) for k0, g in greens), s.fade
                )
                draw_lookaheads(pixels, origin, sc, greens, cols)
                draw_edge_arrows(pixels, origin, sc, greens)
            if warn:
                draw_conflicts(pixels, origin, sc, frame.warned_xy, frame.conflict_points)
        finally:
            del pixels  # unlocks the surface for blits

    def _draw_labels(self, frame: FrameState, origin: np.ndarray, in_view: np.ndarray) -> None:
        rogue = np.flatnonzero(in_view & (frame.kinds == KIND_ROGUE))
        if not rogue.size:
            return
        pix = world_to_pixels(frame.positions[rogue], origin, self.surface.scaling)
        # Up and to the left of the car, just outside a conflict ring (radius as in draw_conflicts),
        # clear of the look-ahead and the actual track ahead of it.
        d = int(0.75 * max(6.0, 0.9 * self.surface.scaling * 2.5))
        for vid, (x, y) in zip(frame.ids[rogue].tolist(), pix.tolist()):
            label = self._labels.get(vid)
            if label is None:
                label = self._labels[vid] = self._shadowed(str(vid))
            top = y - d - label.get_height() + 4
            # In the top lane, below-left instead: the heads-up line is above the road.
            self.surface.blit(
                label, (x - d - label.get_width(), top if top >= self.hud_margin else y + d - 4)
            )

    def _shadowed(self, text: str) -> pygame.Surface:
        """White label text with a dark drop shadow: legible on the road, a lane line or a car."""
        white = self.label_font.render(text, True, (255, 255, 255))
        dark = self.label_font.render(text, True, (20, 20, 20))
        img = pygame.Surface((white.get_width() + 2, white.get_height() + 2), flags=pygame.SRCALPHA)
        img.blit(dark, (2, 2))
        img.blit(dark, (1, 1))
        img.blit(white, (0, 0))
        return img

    def _draw_hud(self, frame: FrameState, rogue_in_view: int, actual_label: str) -> None:
        def fmt(h: float) -> str:
            v = frame.rmse.get(h, float("nan"))
            return "--" if not np.isfinite(v) else f"{v:.2f} m"

        status = (
            f"t {frame.time:5.1f} s   rogue vehicles {frame.rogue_count} ({rogue_in_view} in view)   "
            f"live RMSE 1 s {fmt(1.0)}   5 s {fmt(5.0)}"
        )
        text = self.font.render(status, True, HUD_TEXT)
        legend = self._legend(actual_label)
        h, w, m = self.settings.height, self.settings.width, self.hud_margin
        bh = max(text.get_height(), legend.get_height()) + 4
        if m:  # status above the road, legend below it
            y0 = (m - bh) // 2 + 2
            places = [(text, 6, y0), (legend, 6, h - m + (m - bh) // 2 + 2)]
        elif text.get_width() + legend.get_width() + 40 <= w:  # one line over the top of the road
            places = [(text, 6, 4), (legend, w - legend.get_width() - 10, 4)]
        else:
            places = [(text, 6, 4), (legend, 6, 4 + bh + 2)]
        for img, x, y in places:
            # A see-through dark box: multiplying darkens what is under it, in one fill.
            box = (x - 2, y - 2, img.get_width() + 8, bh)
            self.surface.fill((90, 90, 90), box, special_flags=pygame.BLEND_RGB_MULT)
            self.surface.blit(img, (x + 2, y))

    def _legend(self, actual_label: str) -> pygame.Surface:
        """The legend line, drawn once per label: each colour with a sample of its mark."""
        img = self._legends.get(actual_label)
        if img is not None:
            return img
        font = self.font
        th = font.get_height()
        r = max(4, th // 3)
        items = [("dash", "MNN 5 s look-ahead"), ("dots", actual_label), ("conflict", "predicted conflict")]
        pieces = [(kind, font.render(label, True, HUD_TEXT)) for kind, label in items]
        swatch = 3 * th // 2
        gap = th
        width = sum((swatch if k != "conflict" else 4 * r + 4) + 6 + p.get_width() + gap for k, p in pieces)
        img = pygame.Surface((width, th), flags=pygame.SRCALPHA)
        x, cy = 0, th // 2
        for kind, piece in pieces:
            if kind == "dash":
                for k in range(3):
                    a = x + k * swatch // 3
                    pygame.draw.line(img, LOOKAHEAD_GREEN, (a, cy), (a + swatch // 5, cy), 3)
            elif kind == "dots":
                for k in range(4):
                    pygame.draw.rect(img, ACTUAL_RED, (x + k * swatch // 4, cy - 1, 3, 3))
            else:  # a ring (warned rogue) with a cross beside it (where the conflict would be)
                pygame.draw.circle(img, CONFLICT_ORANGE, (x + r, cy), r, 2)
                c = x + 3 * r + 3
                pygame.draw.line(img, CONFLICT_ORANGE, (c - r, cy - r), (c + r, cy + r), 2)
                pygame.draw.line(img, CONFLICT_ORANGE, (c - r, cy + r), (c + r, cy - r), 2)
            x += (swatch if kind != "conflict" else 4 * r + 4) + 6
            img.blit(piece, (x, 0))
            x += piece.get_width() + gap
        self._legends[actual_label] = img
        return img
