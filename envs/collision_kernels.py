"""The collide stage of a traffic tick (numba): highway-env's polygon test on every pair of rows a
sweep along x finds, in row order (a vehicle in two collisions keeps the push of the later pair, as
in `Road.step`); the pushes are applied by the next `move`."""

from __future__ import annotations

import math

import numpy as np

from roguesim.predictor.kernel_cache import numba_cache_dir

numba_cache_dir()  # before the first @njit(cache=True): compiled kernels go to the user cache directory

from numba import njit  # noqa: E402

from roguesim.envs.traffic_arrays import F, I  # noqa: E402

COLLISION_MARGIN = 1e-6  # [m] slack of the broad phase


@njit(cache=True)
def _corners(x, y, h, length, width):
    """The body's corners in highway-env's polygon order (rear right, rear left, front left, front right)."""
    c, s = math.cos(h), math.sin(h)
    out = np.empty((4, 2))
    signs = ((-1.0, -1.0), (-1.0, 1.0), (1.0, 1.0), (1.0, -1.0))
    for k in range(4):
        lx, ly = signs[k][0] * length / 2, signs[k][1] * width / 2
        out[k, 0] = c * lx - s * ly + x
        out[k, 1] = s * lx + c * ly + y
    return out


@njit(cache=True)
def polygons_intersecting(pa, pb, dax, day, dbx, dby, ca, cb):
    """highway-env's are_polygons_intersecting on two 4-corner bodies with displacements over dt:
    (intersecting, will intersect, translation x, translation y); ca, cb are the body centres."""
    intersecting = will = True
    min_distance = np.inf
    tx = ty = 0.0
    for poly in (pa, pb):
        for e in range(4):
            p1, p2 = poly[e], poly[(e + 1) % 4]
            nx, ny = -p2[1] + p1[1], p2[0] - p1[0]
            norm = math.sqrt(nx * nx + ny * ny)
            nx, ny = nx / norm, ny / norm
            min_a = max_a = pa[0, 0] * nx + pa[0, 1] * ny
            min_b = max_b = pb[0, 0] * nx + pb[0, 1] * ny
            for q in range(1, 4):
                va = pa[q, 0] * nx + pa[q, 1] * ny
                vb = pb[q, 0] * nx + pb[q, 1] * ny
                min_a, max_a = min(min_a, va), max(max_a, va)
                min_b, max_b = min(min_b, vb), max(max_b, vb)
            if (min_b - max_a if min_a < min_b else min_a - max_b) > 0:
                intersecting = False
            projection = nx * (dax - dbx) + ny * (day - dby)
            if projection < 0:
                min_a += projection
            else:
                max_a += projection
            distance = min_b - max_a if min_a < min_b else min_a - max_b
            if distance > 0:
                will = False
            if not intersecting and not will:
                return False, False, 0.0, 0.0
            if abs(distance) < min_distance:
                min_distance = abs(distance)
                sign = 1.0 if (ca[0] - cb[0]) * nx + (ca[1] - cb[1]) * ny > 0 else -1.0
                tx, ty = sign * nx, sign * ny
    if will:
        return intersecting, will, min_distance * tx, min_distance * ty
    return intersecting, will, 0.0, 0.0


@njit(cache=True)
def collide(f, i, dt):
    """Road.step's collision pass over every pair that can touch; returns how many rows crashed."""
    rows = np.flatnonzero(i[:, I.ALIVE])
    n = rows.size
    if n < 2:
        return 0
    xs = f[rows, F.X]
    order = rows[np.argsort(xs, kind="mergesort")]
    reach = COLLISION_MARGIN
    diag_max = speed_max = 0.0
    for r in rows:
        diag_max = max(diag_max, f[r, F.DIAG])
        speed_max = max(speed_max, abs(f[r, F.SPEED]))
    reach += diag_max + speed_max * dt
    pairs = np.empty((4 * n, 2), np.int64)
    found = 0
    for a in range(n):
        ra = order[a]
        for b in range(a + 1, n):
            rb = order[b]
            if f[rb, F.X] - f[ra, F.X] > reach:
                break
            p, q = min(ra, rb), max(ra, rb)
            dx, dy = f[q, F.X] - f[p, F.X], f[q, F.Y] - f[p, F.Y]
            if abs(dy) > reach:
                continue
            if math.sqrt(dx * dx + dy * dy) > (f[p, F.DIAG] + f[q, F.DIAG]) / 2 + f[p, F.SPEED] * dt:
                continue
            if found == pairs.shape[0]:
                pairs = np.concatenate((pairs, np.empty_like(pairs)))
            pairs[found, 0], pairs[found, 1] = p, q
            found += 1
    if found == 0:
        return 0
    pairs = pairs[:found]
    keys = pairs[:, 0] * f.shape[0] + pairs[:, 1]
    crashed = 0
    for k in np.argsort(keys):
        p, q = pairs[k, 0], pairs[k, 1]
        pa = _corners(f[p, F.X], f[p, F.Y], f[p, F.HEADING], f[p, F.LENGTH], f[p, F.WIDTH])
        pb = _corners(f[q, F.X], f[q, F.Y], f[q, F.HEADING], f[q, F.LENGTH], f[q, F.WIDTH])
        vp, hp, vq, hq = f[p, F.SPEED], f[p, F.HEADING], f[q, F.SPEED], f[q, F.HEADING]
        hit, will, tx, ty = polygons_intersecting(
            pa,
            pb,
            vp * math.cos(hp) * dt,
            vp * math.sin(hp) * dt,
            vq * math.cos(hq) * dt,
            vq * math.sin(hq) * dt,
            (f[p, F.X], f[p, F.Y]),
            (f[q, F.X], f[q, F.Y]),
        )
        if will:
            f[p, F.IMPACT_X], f[p, F.IMPACT_Y] = tx / 2, ty / 2
            f[q, F.IMPACT_X], f[q, F.IMPACT_Y] = -tx / 2, -ty / 2
            i[p, I.IMPACT] = i[q, I.IMPACT] = 1
        if hit:
            crashed += (1 - i[p, I.CRASHED]) + (1 - i[q, I.CRASHED])
            i[p, I.CRASHED] = i[q, I.CRASHED] = 1
    return crashed
