"""Frame drawing: pixel conversion, the cached road, overlays near rogue cars, actual tracks."""

from __future__ import annotations

import numpy as np
import pygame
import pytest
from highway_env.road.graphics import RoadGraphics, WorldSurface
from highway_env.road.road import Road, RoadNetwork

from roguesim.drawing import FrameRenderer, RenderSettings, _RoadBackground, frame_is_blank, world_to_pixels
from roguesim.envs.overlay import CONFLICT_ORANGE
from roguesim.errors import RoguesimError
from roguesim.frames import KIND_EGO, KIND_NORMAL, KIND_ROGUE, FrameState, TrackStore, actual_tracks


@pytest.fixture(scope="module")
def road() -> Road:
    return Road(RoadNetwork.straight_road_network(4))


def scene(t: float = 3.0) -> FrameState:
    """Ego at x=200 in lane 1, a normal car, and a rogue car 40 m ahead in lane 3 with a look-ahead."""
    positions = np.array([[200.0, 4.0], [215.0, 0.0], [240.0, 12.0]])
    pred = positions[2] + np.stack([np.arange(1, 101) * 1.5, -0.02 * np.arange(1, 101)], axis=1)
    return FrameState(
        time=t,
        ids=np.array([0, 7, 9]),
        positions=positions,
        headings=np.zeros(3),
        lengths=np.full(3, 5.0),
        widths=np.full(3, 2.0),
        kinds=np.array([KIND_EGO, KIND_NORMAL, KIND_ROGUE], np.int8),
        crashed=np.zeros(3, bool),
        pred_ids=np.array([9]),
        pred_positions=pred[None],
        rmse={1.0: 0.4, 5.0: 2.5},
    )


def greenish(img: np.ndarray) -> np.ndarray:
    g = img.astype(int)
    return (g[..., 1] > g[..., 0] + 80) & (g[..., 1] > g[..., 2] + 80)


def reddish(img: np.ndarray) -> np.ndarray:
    g = img.astype(int)
    return (g[..., 0] > g[..., 1] + 80) & (g[..., 0] > g[..., 2] + 80)


def test_world_to_pixels_truncates_like_pos2pix():
    surf = WorldSurface((100, 50), 0, pygame.Surface((100, 50)))
    surf.origin = np.array([12.34, -5.6])
    surf.scaling = 5.5
    pts = np.random.default_rng(1).uniform(-40, 60, size=(500, 2))
    expected = np.array([surf.pos2pix(x, y) for x, y in pts])
    assert np.array_equal(world_to_pixels(pts, surf.origin, surf.scaling), expected)


@pytest.mark.parametrize("ox, oy", [(148.7, -28.7), (5732.7, 2.6), (6565.5, -8.3), (-10.0, -20.0)])
def test_cached_road_matches_highway_env_within_a_pixel(road, ox, oy):
    size = (640, 200)
    ours = WorldSurface(size, 0, pygame.Surface(size))
    stock = WorldSurface(size, 0, pygame.Surface(size))
    background = _RoadBackground(road, ours)
    assert background.tile is not None
    ours.origin = stock.origin = np.array([ox, oy])
    background.draw(ours)
    RoadGraphics.display(road, stock)
    a = pygame.surfarray.array3d(ours).astype(int)
    b = pygame.surfarray.array3d(stock).astype(int)
    # Every pixel equals the stock pixel or one of its neighbours (rounding of the tile offset).
    matched = np.zeros(a.shape[:2], bool)
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            matched |= (a == np.roll(b, (dx, dy), axis=(0, 1))).all(-1)
    assert matched.mean() > 0.999
    assert (a == 255).all(-1).any()  # white lane lines are there


def test_frame_shows_road_vehicles_and_overlays_near_the_rogue_car(road):
    settings = RenderSettings(width=960, height=160, scaling=3.0)  # the whole 150 m look-ahead fits
    renderer = FrameRenderer(road, settings)
    frame = scene()
    tracks = TrackStore(120)
    for k in range(120):  # the rogue car's actual path: straight ahead at 1.4 m per step
        tracks.add(k, np.array([9]), np.array([[240.0 + 1.4 * (k - 10), 12.0]]))
    actual = actual_tracks(tracks, frame, 10, 100, future=True)
    img = renderer.draw_rgb(frame, frame.position_of(0), actual)
    assert img.shape == (160, 960, 3)
    assert not frame_is_blank(img)
    rx, ry = world_to_pixels(frame.positions[2], renderer.surface.origin, settings.scaling)
    # Ahead of the rogue car (not on it, not behind it): green look-ahead and red actual dots.
    ahead = img[ry - 8 : ry + 8, rx + 12 : rx + 200]
    assert greenish(ahead).sum() > 50
    assert reddish(ahead).sum() > 30
    behind = img[ry - 8 : ry + 8, max(rx - 200, 0) : rx - 12]
    assert greenish(behind).sum() == 0 and reddish(behind).sum() == 0
    # The look-ahead fades toward road grey with the horizon: brightest green near the car.
    g = img[..., 1].astype(int) - img[..., 0].astype(int)
    near = g[ry - 4 : ry + 4, rx + 10 : rx + 40].max()
    far = g[ry - 10 : ry + 4, rx + 390 : rx + 440].max()
    assert near > far > 0


def test_overlays_can_be_switched_off(road):
    settings = RenderSettings(width=640, height=160, scaling=5.5, lookahead=False, actual=False, hud=False)
    renderer = FrameRenderer(road, settings)
    frame = scene()
    img = renderer.draw_rgb(frame, frame.position_of(0))
    # Only the ego car is green (stock ego colour); its centre is 20 m (110 px) from the left edge.
    ys, xs = np.nonzero(greenish(img))
    assert xs.size and 110 - 16 < xs.min() < xs.max() < 110 + 16


def test_hud_text_is_drawn(road):
    frame = scene()
    with_hud = FrameRenderer(road, RenderSettings(width=640, height=160))
    without = FrameRenderer(road, RenderSettings(width=640, height=160, hud=False))
    a = with_hud.draw_rgb(frame, frame.position_of(0))
    b = without.draw_rgb(frame, frame.position_of(0))
    top = (a[:20] != b[:20]).any(-1)
    assert top.sum() > 200  # text and its box in the top band
    assert (a[20:] == b[20:]).all(-1).mean() > 0.9


def test_camera_follows_a_chosen_vehicle_and_holds_the_road_still(road):
    settings = RenderSettings(width=640, height=160, scaling=5.5)
    renderer = FrameRenderer(road, settings)
    frame = scene()
    o_ego = renderer.camera_origin(frame.position_of(0)).copy()
    o_rogue = renderer.camera_origin(frame.position_of(9)).copy()
    assert o_rogue[0] - o_ego[0] == pytest.approx(40.0)
    assert o_rogue[1] == o_ego[1]  # the 4-lane road fits, so the camera does not move sideways


def orangeish(img: np.ndarray) -> np.ndarray:
    g = img.astype(int)
    return np.abs(g - CONFLICT_ORANGE).sum(-1) < 40


def road_rows(img: np.ndarray) -> tuple[int, int]:
    """First and last pixel row of the road: its solid white outer lines run the whole width."""
    rows = np.flatnonzero((img > 240).all(-1).mean(axis=1) > 0.95)
    return int(rows.min()), int(rows.max())


def test_default_frame_is_filled_by_the_road_with_the_text_beside_it(road):
    renderer = FrameRenderer(road)  # the default view of `roguesim render` and `roguesim demo`
    frame = scene()
    img = renderer.draw_rgb(frame, frame.position_of(0))
    h, w = img.shape[:2]
    assert (w, h) == (1920, 200)
    top, bottom = road_rows(img)
    assert (bottom - top + 1) / h >= 0.6  # the 4 lanes span most of the frame height
    # The heads-up line sits above the road and the legend below it: the road itself is untouched.
    bare = FrameRenderer(road, RenderSettings(hud=False)).draw_rgb(frame, frame.position_of(0))
    changed = np.flatnonzero((img != bare).any(-1).any(axis=1))
    assert changed.size and not ((changed >= top) & (changed <= bottom)).any()
    assert changed.min() < top and changed.max() > bottom
    # The legend shows each mark in its colour: green dashes, red dots, an orange ring and cross.
    legend = img[bottom + 1 :]
    assert greenish(legend).sum() > 10 and reddish(legend).sum() > 10 and orangeish(legend).sum() > 20


def followed_rogue(length: float) -> FrameState:
    """A rogue car (id 9) at x=240 in lane 3 with a 5 s look-ahead `length` metres long."""
    frame = scene()
    frame.pred_positions = (
        frame.positions[2]
        + np.stack([np.arange(1, 101) * length / 100, -0.02 * np.arange(1, 101)], axis=1)[None]
    )
    return frame


def test_default_view_shows_the_followed_rogue_s_200_m_look_ahead_whole(road):
    renderer = FrameRenderer(road)
    frame = followed_rogue(200.0)  # 5 s at 40 m/s
    img = renderer.draw_rgb(frame, frame.position_of(9))
    assert renderer.view_ahead >= 200.0
    assert renderer.lookahead_overrun(frame, 9) == 0.0
    pix = world_to_pixels(frame.pred_positions[0], renderer.surface.origin, renderer.settings.scaling)
    h, w = img.shape[:2]
    assert ((pix[:, 0] >= 0) & (pix[:, 0] < w) & (pix[:, 1] >= 0) & (pix[:, 1] < h)).all()
    # The green reaches the far end of the look-ahead (4 s and 4.9 s points; dashes 34 px long) ...
    for k in (79, 97):
        x, y = pix[k]
        g = img[y - 3 : y + 4, x - 36 : x + 36].astype(int)
        assert ((g[..., 1] - g[..., 0] > 30) & (g[..., 1] - g[..., 2] > 30)).any()
    # ... and no edge chevron says it is cut.
    assert not greenish(img[:, w - 12 :]).any()


def test_a_look_ahead_longer_than_the_frame_is_measured_and_marked_at_the_edge(road):
    renderer = FrameRenderer(road)
    frame = followed_rogue(260.0)  # 52 m/s: a speeding rogue
    img = renderer.draw_rgb(frame, frame.position_of(9))
    over = renderer.lookahead_overrun(frame, 9)
    assert over == pytest.approx(260.0 - renderer.view_ahead, abs=0.5)
    assert renderer.lookahead_overrun(frame, 7) is None  # a car without a look-ahead
    # A chevron at the right edge, at the line's height, tells the line goes on.
    y = world_to_pixels(frame.positions[2], renderer.surface.origin, renderer.settings.scaling)[1]
    assert greenish(img[y - 12 : y + 12, -12:]).sum() > 10


def test_conflict_warnings_are_drawn_legibly_in_the_default_frame(road):
    renderer = FrameRenderer(road)
    frame = scene()
    frame.warned_xy = frame.positions[2:3]
    frame.conflict_points = np.array([[275.0, 8.0]])
    img = renderer.draw_rgb(frame, frame.position_of(0))
    plain = renderer.draw_rgb(scene(), frame.position_of(0))
    origin, sc = renderer.surface.origin, renderer.settings.scaling
    rx, ry = world_to_pixels(frame.positions[2], origin, sc)
    cx, cy = world_to_pixels(frame.conflict_points[0], origin, sc)
    orange = orangeish(img) & (img != plain).any(-1)  # drawn for the warning
    # A 3-pixel ring that clears the car's body (5 m long: 21 px from its centre to its bumpers) ...
    ring = orange[ry - 30 : ry + 31, rx - 30 : rx + 31]
    assert ring.sum() > 200
    yy, xx = np.nonzero(ring)
    dist = np.hypot(yy - 30, xx - 30)
    assert dist.min() > 16 and dist.max() < 23
    # ... and a cross about 2.4 m wide centred on the predicted conflict point.
    cross = orange[cy - 14 : cy + 15, cx - 14 : cx + 15]
    assert cross[14, 14] and cross.sum() > 60
    ys, xs = np.nonzero(cross)
    assert xs.max() - xs.min() >= 18 and ys.max() - ys.min() >= 18


def test_track_store_future_and_past_stop_where_the_vehicle_is_absent():
    tracks = TrackStore(10)
    for k in range(2, 7):
        tracks.add(k, np.array([5]), np.array([[float(k), 0.0]]))
    assert tracks.future(5, 3, 100)[:, 0].tolist() == [3, 4, 5, 6]
    assert tracks.past(5, 4, 100)[:, 0].tolist() == [4, 3, 2]
    assert tracks.future(5, 8, 5).shape == (0, 2)
    assert tracks.future(99, 0, 5).shape == (0, 2)


def test_track_store_ring_keeps_only_the_window():
    tracks = TrackStore(4)
    for k in range(20):
        ids = np.array([1, 2]) if k < 9 or k > 12 else np.array([1])  # id 2 misses frames 9..12
        tracks.add(k, ids, np.column_stack([np.full(len(ids), float(k)), ids.astype(float)]))
        if k >= 3:
            assert tracks.future(1, k - 3, 3)[:, 0].tolist() == [k - 3, k - 2, k - 1, k]
    assert tracks.past(1, 19, 100)[:, 0].tolist() == [19, 18, 17, 16]  # older frames are gone
    assert tracks.future(1, 10, 3).shape == (0, 2)  # frame 10 left the window
    assert tracks.future(2, 16, 3)[:, 0].tolist() == [16, 17, 18, 19]
    tracks2 = TrackStore(4)
    for k in range(15):
        ids = np.array([1, 2]) if k < 9 or k > 12 else np.array([1])
        tracks2.add(k, ids, np.column_stack([np.full(len(ids), float(k)), ids.astype(float)]))
    assert tracks2.past(2, 14, 3)[:, 0].tolist() == [14, 13]  # stops at the frames it missed
    # A vehicle that misses frames does not show positions the ring held from before.
    gap = TrackStore(4)
    for k in (0, 1, 2, 3, 6):
        gap.add(k, np.array([7]), np.array([[float(k), 0.0]]))
    assert gap.past(7, 6, 3)[:, 0].tolist() == [6]
    with pytest.raises(ValueError):
        gap.add(5, np.array([7]), np.array([[5.0, 0.0]]))


@pytest.mark.parametrize("kwargs", [{"width": 8}, {"height": 99999}, {"scaling": 0.0}, {"behind": -1.0}])
def test_bad_settings_raise_roguesim_error(kwargs):
    with pytest.raises(RoguesimError):
        RenderSettings(**kwargs)


def test_blank_frame_detection():
    assert frame_is_blank(np.zeros((4, 5, 3), np.uint8))
    assert frame_is_blank(np.full((4, 5, 3), 100, np.uint8))
    img = np.zeros((4, 5, 3), np.uint8)
    img[1, 2, 0] = 9
    assert not frame_is_blank(img)


@pytest.mark.parametrize("heading", [0.0, 0.01, 0.2, -0.5])
def test_vehicle_pictures_match_highway_env(heading):
    from highway_env.vehicle.behavior import IDMVehicle
    from highway_env.vehicle.graphics import VehicleGraphics

    from roguesim.drawing import _VehicleSprites

    size = (200, 100)
    ours = WorldSurface(size, 0, pygame.Surface(size))
    stock = WorldSurface(size, 0, pygame.Surface(size))
    for surf in (ours, stock):
        surf.fill((100, 100, 100))
        surf.origin = np.array([-10.0, -5.0])
    road = Road(RoadNetwork.straight_road_network(2))
    v = IDMVehicle(road, np.array([7.3, 3.1]), heading)  # the scenario's cars (no tyres drawn)
    v.LENGTH, v.WIDTH, v.color = 10.0, 2.5, (230, 40, 200)
    VehicleGraphics.display(v, stock, offscreen=True)
    _VehicleSprites(ours).draw(ours.vec2pix(v.position), heading, 10.0, 2.5, (230, 40, 200))
    assert np.array_equal(pygame.surfarray.array3d(ours), pygame.surfarray.array3d(stock))


def _greenish(img: np.ndarray) -> np.ndarray:
    g = img.astype(int)
    return (g[..., 1] - g[..., 0] > 60) & (g[..., 1] - g[..., 2] > 40)


def _env_frames(prediction: bool, steps: int = 70) -> tuple[np.ndarray, dict]:
    import gymnasium as gym

    from roguesim import envs  # noqa: F401

    config = {"prediction": {"enabled": True, "weights": "ngsim"} if prediction else False}
    env = gym.make("rogue-highway-v0", render_mode="rgb_array", config=config)
    env.reset(seed=3)
    for _ in range(steps):
        env.step(1)
    frame = env.render()
    metadata = dict(env.metadata)
    env.close()
    return frame, metadata


def test_env_rgb_array_frames_carry_the_look_aheads_at_the_policy_fps(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # headless: the stock viewer would be black here
    with_pred, metadata = _env_frames(True)
    without, _ = _env_frames(False)
    assert metadata["render_fps"] == 20  # one frame per 20 Hz step: clips play in real time
    assert with_pred.shape == without.shape and not frame_is_blank(without)
    extra = _greenish(with_pred) & ~_greenish(without)
    assert extra.sum() > 200  # green dashes ahead of the rogue cars, only with the predictor on
    # The rest of the picture is the same traffic (the predictor does not steer anything).
    assert (with_pred != without).any(-1).mean() < 0.05


@pytest.mark.slow
def test_record_video_records_the_look_aheads(tmp_path, monkeypatch):
    import gymnasium as gym
    import imageio.v3 as iio
    from gymnasium.wrappers import RecordVideo

    from roguesim import envs  # noqa: F401

    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    config = {"prediction": {"enabled": True, "weights": "ngsim"}, "duration": 4.0}
    env = gym.make("rogue-highway-v0", render_mode="rgb_array", config=config)
    env = RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda e: e == 0, disable_logger=True)
    env.reset(seed=3)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(1)
        done = terminated or truncated
    env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    meta = iio.immeta(video)
    frames = iio.imread(video)
    assert meta["fps"] == 20.0
    assert len(frames) == 81  # reset + 80 steps of 0.05 s: 4 s of video for 4 s of traffic
    assert _greenish(frames[-1]).sum() > _greenish(frames[0]).sum() + 100  # look-aheads after 3 s
