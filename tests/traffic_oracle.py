"""A plain-NumPy reference of one traffic tick on `envs.traffic_arrays` tables: decide, move, collide.

The same tick as the compiled kernels of `envs.traffic_kernels` (same signatures, same in-place
effects, same semantics as that module's docstring), written a second, independent way: every step
is computed for all rows at once with NumPy arrays, neighbours from an all-pairs comparison instead
of sorted lanes and binary search, collision candidates from an all-pairs circle test instead of the
sweep. It is slow, a test oracle: tests/test_traffic_reference.py holds the kernels equal to it.

Decisions are Jacobi, as in the kernels: every row decides on the start-of-tick state. The only
writes a row's decision reads back are its own (the policy's F.TIMER and I.CUTTING before its
steering reads the running move), so the stages below run one after the other on all rows.
"""

from __future__ import annotations

import numpy as np

from roguesim.envs.drivers import (
    ABORT_DURATION,
    ACC_COOLNESS,
    CUTIN_FOLLOWER_BRAKING,
    EMERGENCY_GAP,
    EMERGENCY_REST_GAP,
    LATERAL_ACC_MAX,
    MIN_JERK_PEAK,
    RATE_RAMP_PEAK,
)
from roguesim.envs.traffic_arrays import K_CUTIN, N_EVENT, E, F, I
from roguesim.envs.traffic_kernels import KP_HEADING, KP_LATERAL, LANE_MARGIN, MAX_STEERING


def _quiet() -> np.errstate:
    """Division by zero, inf - inf and huge powers happen in the lanes of an array that np.where
    then discards (a missing leader, a free road); the kernels never compute those branches."""
    return np.errstate(divide="ignore", invalid="ignore", over="ignore")


# Per lane and row: the leader and follower rows (-1: none), each of shape (lanes, rows).
Neighbours = tuple[np.ndarray, np.ndarray]


# ----- car following -----------------------------------------------------------------------------------


def _iidm(v: np.ndarray, v0: np.ndarray, z: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """envs.drivers.iidm (delta = 4) elementwise."""
    with _quiet():
        r = v / v0
        free = a * (1.0 - r * r * r * r)
        # The power is only taken where the kernel takes it (0 < z < 1, free > 0); elsewhere a dummy 1.
        powered = (free > 0.0) & (z > 0.0) & (z < 1.0)
        power = np.where(powered, z, 1.0) ** np.where(powered, 2.0 * a / np.where(powered, free, 1.0), 1.0)
        slow = np.where(
            z >= 1.0,
            a * (1.0 - z * z),
            np.where((free <= 0.0) | (z <= 0.0), free, free * (1.0 - power)),
        )
        fast_free = -b * (1.0 - (v0 / np.where(v > v0, v, 1.0)) ** (a * 4.0 / b))
        fast = np.where(z >= 1.0, fast_free + a * (1.0 - z * z), fast_free)
    return np.where(v <= v0, slow, fast)


def _gap_ratio(
    f: np.ndarray, p: np.ndarray, v: np.ndarray, v_front: np.ndarray, gap: np.ndarray
) -> np.ndarray:
    """s*/s with the parameters of rows `p` (F.LATE_B > 0: the tailgater's late, kinematic approach)."""
    dv = v - v_front
    late = f[p, F.LATE_B]
    with _quiet():
        tailgating = v * f[p, F.T] + np.where(dv > 0.0, dv * dv / (2.0 * late), 0.0)
        plain = v * f[p, F.T] + v * dv / (2.0 * np.sqrt(f[p, F.A] * f[p, F.B]))
    dynamic = np.where(late > 0.0, tailgating, plain)
    s_star = f[p, F.S0] + np.where(dynamic > 0.0, dynamic, 0.0)
    return s_star / np.where(gap > 0.1, gap, 0.1)


def _idm(f: np.ndarray, p: np.ndarray, r: np.ndarray, lead: np.ndarray) -> np.ndarray:
    """IIDM acceleration of rows `r` behind rows `lead` (-1: free road) with the parameters of rows `p`."""
    v = np.maximum(f[r, F.SPEED], 0.0)
    v0 = np.maximum(f[r, F.V0], 0.0)
    v0 = np.where(v0 > 1e-2, v0, 1e-2)
    a, b = f[p, F.A], f[p, F.B]
    has = lead >= 0
    ld = np.where(has, lead, 0)  # any valid row where there is no leader; its values are discarded
    gap = _gap(f, r, ld)
    v_front = f[ld, F.SPEED]
    acc = _iidm(v, v0, np.where(has, _gap_ratio(f, p, v, v_front, gap), 0.0), a, b)
    a_cah = _cah(v, np.maximum(v_front, 0.0), f[ld, F.ACC], np.where(gap > 0.1, gap, 0.1), a)
    with _quiet():
        tempered = (1.0 - ACC_COOLNESS) * acc + ACC_COOLNESS * (a_cah + b * np.tanh((acc - a_cah) / b))
    acc = np.where(has & (acc < a_cah), tempered, acc)
    # Emergency layer: the constant deceleration that keeps EMERGENCY_GAP behind a leader braking as
    # it does now until it stops, when that is harder than both b and IIDM.
    v_lead = np.maximum(v_front, 0.0)
    dv = v - v_lead
    b_lead = np.where(f[ld, F.ACC] < 0.0, -f[ld, F.ACC], 0.0)
    room = gap - EMERGENCY_GAP
    room = np.where(room > 0.1, room, 0.1)
    need = -_emergency_deceleration(v, v_lead, b_lead, room)
    return np.where(has & (dv > 0.0) & (need < -b) & (need < acc), need, acc)


def _cah(v: np.ndarray, v_lead: np.ndarray, a_lead: np.ndarray, gap: np.ndarray, a: np.ndarray) -> np.ndarray:
    """envs.drivers.cah elementwise: the constant-acceleration heuristic's safe acceleration."""
    al = np.minimum(a_lead, a)
    den = v_lead * v_lead - 2.0 * gap * al
    with _quiet():
        slowing = v * v * al / np.where(den > 1e-9, den, 1.0)
    dv = v - v_lead
    closing = al - np.where(dv > 0.0, dv * dv / (2.0 * gap), 0.0)
    return np.where((v_lead * dv <= -2.0 * gap * al) & (den > 1e-9), slowing, closing)


def _emergency_deceleration(
    v: np.ndarray, v_lead: np.ndarray, b_lead: np.ndarray, room: np.ndarray
) -> np.ndarray:
    """envs.drivers.emergency_deceleration elementwise: the least constant deceleration keeping `room`
    behind a leader braking at b_lead until it stops (the smaller gap of the speed match or the stop;
    EMERGENCY_REST_GAP at rest)."""
    dv = v - v_lead
    # Time to the speed match at deceleration b_lead + dv^2/(2 room) is 2 room / dv; the leader's stop
    # v_lead / b_lead. Compared without dividing: 2 room b_lead < dv v_lead.
    meet_first = (v_lead > 0.0) & ((b_lead <= 0.0) | (2.0 * room * b_lead < dv * v_lead))
    # Coming to rest, the follower keeps EMERGENCY_REST_GAP instead of EMERGENCY_GAP.
    rest = room - (EMERGENCY_REST_GAP - EMERGENCY_GAP)
    rest = np.where(rest > 0.1, rest, 0.1)
    with _quiet():
        lead_stop = np.where(v_lead > 0.0, v_lead * v_lead / (2.0 * np.where(b_lead > 0.0, b_lead, 1.0)), 0.0)
        at_stop = v * v / (2.0 * (rest + lead_stop))
    at_match = b_lead + dv * dv / (2.0 * room)
    return np.where(dv <= 0.0, 0.0, np.where(meet_first, at_match, at_stop))


def _follower_acc(
    f: np.ndarray, i: np.ndarray, asker: np.ndarray, r: np.ndarray, lead: np.ndarray
) -> np.ndarray:
    """IDM of rows `r` behind `lead`: a human row with its own parameters, any other with the asker's."""
    return _idm(f, np.where(i[r, I.HUMAN] != 0, r, asker), r, lead)


def _gap(f: np.ndarray, back: np.ndarray, front: np.ndarray) -> np.ndarray:
    """Bumper-to-bumper distance from rows `back` to rows `front` along x [m]."""
    return f[front, F.X] - f[back, F.X] - (f[back, F.LENGTH] + f[front, F.LENGTH]) / 2


# ----- neighbours ----------------------------------------------------------------------------------------


def neighbour_tables(f: np.ndarray, i: np.ndarray, lanes: int, width: float) -> Neighbours:
    """(front, rear), each (lanes, rows): every row's leader and follower in every lane (-1: none)."""
    # From all pairs at once: the leader is the nearest lane member at or ahead of the row's x (ties:
    # highest row), the follower the nearest member strictly behind (ties: lowest row).
    n = f.shape[0]
    x, y = f[:, F.X], f[:, F.Y]
    centres = np.arange(lanes) * width
    member = (i[:, I.ALIVE] != 0)[None, :] & (
        np.abs(y[None, :] - centres[:, None]) <= width / 2 + LANE_MARGIN
    )
    others = ~np.eye(n, dtype=bool)  # [asker, candidate]
    at_or_ahead = x[None, :] >= x[:, None]
    front = np.full((lanes, n), -1, dtype=np.int64)
    rear = np.full((lanes, n), -1, dtype=np.int64)
    for k in range(lanes):
        candidate = others & member[k][None, :]
        ahead = candidate & at_or_ahead
        # argmin on the reversed columns keeps the last of equal minima: the highest row.
        nearest = n - 1 - np.argmin(np.where(ahead, x[None, :], np.inf)[:, ::-1], axis=1)
        front[k] = np.where(ahead.any(axis=1), nearest, -1)
        behind = candidate & ~at_or_ahead
        # argmax keeps the first of equal maxima: the lowest row.
        nearest = np.argmax(np.where(behind, x[None, :], -np.inf), axis=1)
        rear[k] = np.where(behind.any(axis=1), nearest, -1)
    return front, rear


# ----- lane changes --------------------------------------------------------------------------------------


def _safe_in(
    f: np.ndarray, i: np.ndarray, nb: Neighbours, r: np.ndarray, k: np.ndarray, braking: np.ndarray
) -> np.ndarray:
    """HumanDriver._safe_in for rows `r` into lanes `k` (gaps of s0, no braking beyond `braking`)."""
    front, rear = nb[0][k, r], nb[1][k, r]
    fr, re = np.maximum(front, 0), np.maximum(rear, 0)
    s0 = f[r, F.S0]
    bad_front = (front >= 0) & ((_gap(f, r, fr) < s0) | (_idm(f, r, r, front) < -braking))
    bad_rear = (rear >= 0) & ((_gap(f, re, r) < s0) | (_follower_acc(f, i, r, re, r) < -braking))
    return ~(bad_front | bad_rear)


def _mobil_margin(f: np.ndarray, i: np.ndarray, nb: Neighbours, r: np.ndarray, k: np.ndarray) -> np.ndarray:
    """HumanDriver.mobil_margin for rows `r` into (existing) lanes `k`; NaN where not allowed."""
    lane = i[r, I.LANE]
    new_front, new_rear = nb[0][k, r], nb[1][k, r]
    old_front, old_rear = nb[0][lane, r], nb[1][lane, r]
    nr, orr = np.maximum(new_rear, 0), np.maximum(old_rear, 0)
    p = f[r, F.POLITE]
    gain = _idm(f, r, r, new_front) - _idm(f, r, r, old_front)
    # Added in the kernel's order; adding 0.0 where a follower is missing leaves the sum as it is.
    with _quiet():
        new_term = p * (_follower_acc(f, i, r, nr, r) - _follower_acc(f, i, r, nr, new_front))
        old_term = p * (_follower_acc(f, i, r, orr, old_front) - _follower_acc(f, i, r, orr, r))
    gain = gain + np.where(new_rear >= 0, new_term, 0.0)
    gain = gain + np.where(old_rear >= 0, old_term, 0.0)
    right = k > lane
    nf = np.maximum(new_front, 0)
    speed = f[r, F.SPEED]
    # A move right onto a slower leader reached within F.RIGHT_LOOK seconds would only pull out again.
    veto = (
        right
        & (new_front >= 0)
        & (f[nf, F.SPEED] < speed)
        & (_gap(f, r, nf) < f[r, F.RIGHT_LOOK] * (speed - f[nf, F.SPEED]))
    )
    margin = np.where(right, gain - f[r, F.ATH] + f[r, F.BIAS], gain - f[r, F.ATH] - f[r, F.BIAS])
    refused = ((i[r, I.HEAVY] != 0) & (k == 0)) | ~_safe_in(f, i, nb, r, k, f[r, F.SAFE_B]) | veto
    return np.where(refused, np.nan, margin)


def _merge_conflict(
    f: np.ndarray,
    nb: Neighbours,
    lanes: int,
    targets: np.ndarray,
    r: np.ndarray,
    k: np.ndarray,
    lane: np.ndarray,
    ahead_only: bool,
) -> np.ndarray:
    """A vehicle two lanes over from rows `r` (in `lane`) heading into lane `k` within 30 m or 2 s."""
    # ahead_only: only one ahead of r counts (it goes first); `targets` are the start-of-tick ones.
    far = 2 * k - lane
    exists = (far >= 0) & (far < lanes)
    far = np.clip(far, 0, lanes - 1)
    reach = np.maximum(30.0, 2.0 * f[r, F.SPEED])
    conflict = np.zeros(r.shape, dtype=bool)
    for other in (nb[0][far, r], nb[1][far, r]):
        o = np.maximum(other, 0)
        d = f[o, F.X] - f[r, F.X]
        close = np.abs(d) - (f[r, F.LENGTH] + f[o, F.LENGTH]) / 2 < reach
        conflict |= exists & (other >= 0) & (targets[o] == k) & close & ((d > 0) | (not ahead_only))
    return conflict


def _side_lane_ok(i: np.ndarray, r: np.ndarray, k: np.ndarray, lanes: int) -> np.ndarray:
    """Lane `k` exists and row r may drive in it (heavy vehicles never in lane 0)."""
    return (k >= 0) & (k < lanes) & ~((i[r, I.HEAVY] != 0) & (k == 0))


def _lane_policy(
    f: np.ndarray, i: np.ndarray, nb: Neighbours, lanes: int, targets: np.ndarray, r: np.ndarray
) -> np.ndarray:
    """HumanDriver.change_lane_policy for rows `r`: their targets after this tick (resets F.TIMER)."""
    t = f[r, F.CLOCK]
    lane, target = i[r, I.LANE], targets[r]
    moving = t - f[r, F.MOVE_START] < f[r, F.MOVE_DUR]
    out = target.copy()
    # A lane change still in its first lane is aborted when the target lane stops being safe.
    running = moving & (lane != target)
    rm, tm, lm = r[running], target[running], lane[running]
    still_safe = _safe_in(f, i, nb, rm, tm, f[rm, F.BRAKE_MAX] / 2) & ~_merge_conflict(
        f, nb, lanes, targets, rm, tm, lm, True
    )
    out[running] = np.where(still_safe, tm, lm)
    # A decision every F.LC_DELAY (highway-env's do_every), once no move runs and the lane is reached.
    due = ~moving & (lane == target) & (f[r, F.LC_DELAY] < f[r, F.TIMER])
    f[r[due], F.TIMER] = 0.0
    deciding = due & ~(f[r, F.SPEED] < 1.0)
    rd, ld = r[deciding], lane[deciding]
    best = np.full(rd.shape, -1, dtype=np.int64)
    best_margin = np.zeros(rd.shape)
    for side in (-1, 1):  # the left lane first: the right one must be strictly better to win
        k = ld + side
        ok = _side_lane_ok(i, rd, k, lanes)
        k_in = np.clip(k, 0, lanes - 1)
        ok &= ~_merge_conflict(f, nb, lanes, targets, rd, k_in, ld, False)
        margin = _mobil_margin(f, i, nb, rd, k_in)
        take = ok & (margin > 0.0) & ((best < 0) | (margin > best_margin))
        best = np.where(take, k, best)
        best_margin = np.where(take, margin, best_margin)
    out[deciding] = np.where(best >= 0, best, target[deciding])
    return out


def _cut_in(
    f: np.ndarray, i: np.ndarray, nb: Neighbours, lanes: int, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """CutInBehaviour._cut_in for rows `r`: (the lane cut into or -1, each row's event)."""
    # The adjacent gap MOBIL refuses but the body fits, whose follower would reach r soonest.
    lane, speed = i[r, I.LANE], f[r, F.SPEED]
    best = np.full(r.shape, -1, dtype=np.int64)
    best_urgency = np.full(r.shape, np.inf)
    best_front_gap, best_rear_gap = np.zeros(r.shape), np.zeros(r.shape)
    best_rear = np.full(r.shape, -1, dtype=np.int64)
    for side in (-1, 1):
        k = lane + side
        ok = _side_lane_ok(i, r, k, lanes)
        k_in = np.clip(k, 0, lanes - 1)
        front, rear = nb[0][k_in, r], nb[1][k_in, r]
        fr, re = np.maximum(front, 0), np.maximum(rear, 0)
        gap_front = np.where(front >= 0, _gap(f, r, fr), np.inf)
        gap_rear = np.where(rear >= 0, _gap(f, re, r), np.inf)
        v_rear = np.where(rear >= 0, f[re, F.SPEED], 0.0)
        ok &= ~(gap_front < np.maximum(f[r, F.CUT_CLEAR], f[r, F.CUT_TGAP] * speed))
        ok &= ~(gap_rear < np.maximum(f[r, F.CUT_CLEAR], f[r, F.CUT_TGAP] * v_rear))
        closing = v_rear - speed
        brake = np.where(rear >= 0, f[re, F.BRAKE_MAX], 6.0)
        with _quiet():
            stop = closing * closing / (2 * (gap_rear - 1.0))
            urgency = np.where(closing > 0, gap_rear / closing, gap_rear / np.maximum(v_rear, 1.0) + 10.0)
        # The follower could not stop in time (or is within a metre already).
        ok &= ~((closing > 0) & ((gap_rear - 1.0 <= 0.0) | (stop > 0.7 * brake)))
        # ... or would have to brake harder than firmly.
        ok &= ~((rear >= 0) & (_follower_acc(f, i, r, re, r) < -CUTIN_FOLLOWER_BRAKING))
        ok &= ~(_mobil_margin(f, i, nb, r, k_in) > 0.0)  # an ordinary lane change, not a cut-in
        take = ok & ((best < 0) | (urgency < best_urgency))
        best = np.where(take, k, best)
        best_urgency = np.where(take, urgency, best_urgency)
        best_front_gap = np.where(take, gap_front, best_front_gap)
        best_rear_gap = np.where(take, gap_rear, best_rear_gap)
        best_rear = np.where(take, rear, best_rear)
    events = np.zeros((r.size, N_EVENT))
    events[:, E.ROW], events[:, E.FROM], events[:, E.TO] = r, lane, best
    events[:, E.GAP_FRONT], events[:, E.GAP_REAR], events[:, E.FOLLOWER] = (
        best_front_gap,
        best_rear_gap,
        best_rear,
    )
    rr = np.maximum(best_rear, 0)
    events[:, E.BRAKING] = np.where(best_rear >= 0, _follower_acc(f, i, r, rr, r), 0.0)
    return best, events


# ----- lateral control -----------------------------------------------------------------------------------


def _min_jerk(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """envs.drivers.min_jerk elementwise: the 0-to-1 ramp over u in [0, 1] and its derivative."""
    with _quiet():  # u is inf before a vehicle's first move
        u2 = u * u
        ramp = np.where(u >= 1.0, 1.0, np.where(u <= 0.0, 0.0, u2 * u * (10.0 - 15.0 * u + 6.0 * u2)))
        slope = np.where((u >= 1.0) | (u <= 0.0), 0.0, 30.0 * u2 * (1.0 - 2.0 * u + u2))
    return ramp, slope


def _rate_ramp(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """envs.drivers.rate_ramp elementwise: from unit slope at 0 to rest at 0 over u in [0, 1]."""
    with _quiet():
        inside = (u > 0.0) & (u < 1.0)
        w = np.where(inside, u, 0.5)
        glide = np.where(inside, w - 6.0 * w**3 + 8.0 * w**4 - 3.0 * w**5, 0.0)
        slope = np.where(inside, 1.0 - 18.0 * w**2 + 32.0 * w**3 - 15.0 * w**4, np.where(u == 0.0, 1.0, 0.0))
    return glide, slope


def _move_duration(wanted: np.ndarray, offset: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """envs.drivers.move_duration elementwise: at least the T whose path peaks at LATERAL_ACC_MAX."""
    d, v = np.abs(offset) * MIN_JERK_PEAK, np.abs(rate) * RATE_RAMP_PEAK
    return np.maximum(wanted, (v + np.sqrt(v * v + 4.0 * LATERAL_ACC_MAX * d)) / (2.0 * LATERAL_ACC_MAX))


def _lateral_reference(f: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Offset from the target lane's centre [m] rows `r` steer to, and its rate [m/s]."""
    t = f[r, F.CLOCK]
    a1 = f[r, F.N1_W] * t + f[r, F.N1_PH]
    a2 = f[r, F.N2_W] * t + f[r, F.N2_PH]
    offset = f[r, F.N1_AMP] * np.sin(a1) + f[r, F.N2_AMP] * np.sin(a2)
    rate = f[r, F.N1_AMP] * f[r, F.N1_W] * np.cos(a1) + f[r, F.N2_AMP] * f[r, F.N2_W] * np.cos(a2)
    duration, start = f[r, F.MOVE_DUR], f[r, F.MOVE_START]
    u = (t - start) / duration  # inf with no move yet (start -inf)
    ramp, slope = _min_jerk(u)
    glide, glide_slope = _rate_ramp(u)
    gliding = u < 1.0
    with _quiet():  # duration * glide: inf * 0 where there is no move
        moved = f[r, F.MOVE_FROM] * (1.0 - ramp) + f[r, F.MOVE_RATE] * duration * glide
        moved_rate = -f[r, F.MOVE_FROM] * slope / duration + f[r, F.MOVE_RATE] * glide_slope
    offset = np.where(gliding, offset + moved, offset)
    rate = np.where(gliding, rate + moved_rate, rate)
    return offset, rate


def _steering(f: np.ndarray, i: np.ndarray, width: float, r: np.ndarray, target: np.ndarray) -> np.ndarray:
    """HumanDriver.steering_control of rows `r` towards lanes `target` (a new target starts a move)."""
    # A new move lasts ABORT_DURATION when one still runs (an abort), else the cut-in's or the driver's.
    lateral = f[r, F.Y] - target * width
    new = target != i[r, I.MOVE_LANE]
    rn = r[new]
    aborted = f[rn, F.CLOCK] - f[rn, F.MOVE_START] < f[rn, F.MOVE_DUR]
    duration = np.where(i[rn, I.CUTTING] != 0, f[rn, F.CUT_DUR], f[rn, F.LC_DUR])
    wanted = np.where(aborted, ABORT_DURATION, duration)
    # The new path continues the old one's point and rate (in the new lane's frame, less the wander
    # on top), lasting long enough to stay within LATERAL_ACC_MAX.
    path, path_rate = _lateral_reference(f, rn)
    shift = (i[rn, I.MOVE_LANE] - target[new]) * width
    i[rn, I.MOVE_LANE] = target[new]
    f[rn, F.MOVE_START] = f[rn, F.CLOCK]
    f[rn, F.MOVE_FROM] = 0.0
    f[rn, F.MOVE_RATE] = 0.0
    f[rn, F.MOVE_DUR] = wanted
    wander, wander_rate = _lateral_reference(f, rn)
    f[rn, F.MOVE_FROM] = shift + path - wander
    f[rn, F.MOVE_RATE] = path_rate - wander_rate
    f[rn, F.MOVE_DUR] = _move_duration(wanted, f[rn, F.MOVE_FROM], f[rn, F.MOVE_RATE])
    offset, rate = _lateral_reference(f, r)
    command = -KP_LATERAL * (lateral - offset) + rate
    v = f[r, F.SPEED]
    speed = np.where(np.abs(v) > 1e-2, v, np.where(v >= 0, 1e-2, -1e-2))  # highway-env's not_zero
    heading_command = np.arcsin(np.clip(command / speed, -1.0, 1.0))
    heading_ref = np.clip(heading_command, -np.pi / 4, np.pi / 4)
    error = (heading_ref - f[r, F.HEADING] + np.pi) % (2 * np.pi) - np.pi
    slip = np.arcsin(np.clip(f[r, F.LENGTH] / 2 / speed * (KP_HEADING * error), -1.0, 1.0))
    return np.clip(np.arctan(2 * np.tan(slip)), -MAX_STEERING, MAX_STEERING)


# ----- one tick ------------------------------------------------------------------------------------------


def decide(f: np.ndarray, i: np.ndarray, lanes: int, width: float, events: np.ndarray) -> int:
    """Every kernel-driven row's target lane, steering and acceleration; returns the cut-in events."""
    # Events are written to `events` in row order; a cut-in leaves F.CUT_NEXT at inf for the caller.
    nb = neighbour_tables(f, i, lanes, width)
    targets = i[:, I.TARGET].copy()  # everyone decides on the targets as they were
    rows = np.flatnonzero((i[:, I.ALIVE] != 0) & (i[:, I.EXTERNAL] == 0) & (i[:, I.CRASHED] == 0))
    target = np.full(rows.shape, -1, dtype=np.int64)

    # Cut-in rogues: a cut-in is committed (never aborted) until its move ends; then, at the drawn
    # time, one is attempted, and with no gap the next look is a second later.
    cutin = i[rows, I.KIND] == K_CUTIN
    t = f[rows, F.CLOCK]
    moving = t - f[rows, F.MOVE_START] < f[rows, F.MOVE_DUR]
    cutting = cutin & (i[rows, I.CUTTING] != 0)
    committed = cutting & moving
    target[committed] = targets[rows[committed]]
    i[rows[cutting & ~moving], I.CUTTING] = 0
    attempt = cutin & ~committed & ~moving & (t >= f[rows, F.CUT_NEXT])
    fast_enough = attempt & (f[rows, F.SPEED] >= 1)
    lane_cut, found = _cut_in(f, i, nb, lanes, rows[fast_enough])
    cut = np.full(rows.shape, -1, dtype=np.int64)
    cut[fast_enough] = lane_cut
    success = attempt & (cut >= 0)
    n_events = int(np.count_nonzero(success))
    events[:n_events] = found[lane_cut >= 0]  # rows ascend, so events are numbered in row order
    i[rows[success], I.CUTTING] = 1
    f[rows[success], F.CUT_NEXT] = np.inf
    target[success] = cut[success]
    failed = attempt & ~success
    f[rows[failed], F.CUT_NEXT] = t[failed] + 1.0

    # Everyone else: the human driver's policy (after the cut-in branch, which may have reset I.CUTTING).
    human = target < 0
    target[human] = _lane_policy(f, i, nb, lanes, targets, rows[human])

    steer = _steering(f, i, width, rows, target)  # reads this tick's I.CUTTING and writes the F.MOVE_*
    lane = i[rows, I.LANE]
    acc = _idm(f, rows, rows, nb[0][lane, rows])
    acc = np.where(lane != target, np.minimum(acc, _idm(f, rows, rows, nb[0][target, rows])), acc)
    # ... and behind the leader in a next lane when that one heads into this lane.
    for side in (-1, 1):
        k = lane + side
        inside = (k >= 0) & (k < lanes)
        front = np.where(inside, nb[0][np.clip(k, 0, lanes - 1), rows], -1)
        merging = (front >= 0) & (targets[np.maximum(front, 0)] == lane)
        acc = np.where(merging, np.minimum(acc, _idm(f, rows, rows, np.where(merging, front, -1))), acc)
    acc = np.minimum(np.maximum(acc, -f[rows, F.BRAKE_MAX]), f[rows, F.ACC_MAX])
    i[rows, I.TARGET] = target
    f[rows, F.ACC] = acc
    f[rows, F.STEER] = steer
    return n_events


def move(f: np.ndarray, i: np.ndarray, lanes: int, width: float, dt: float) -> None:
    """Vehicle.step for every kernel-driven row: clip the action, bicycle model, pending impact, lane."""
    r = np.flatnonzero((i[:, I.ALIVE] != 0) & (i[:, I.EXTERNAL] == 0))
    v = f[r, F.SPEED]
    crashed = i[r, I.CRASHED] != 0
    acc = np.where(crashed, -v, f[r, F.ACC])  # a wreck brakes to a stop, straight on
    steer = np.where(crashed, 0.0, f[r, F.STEER])
    vmax = f[r, F.VMAX]
    acc = np.where(v > vmax, np.minimum(acc, vmax - v), np.where(v < 0.0, np.maximum(acc, -v), acc))
    f[r, F.ACC], f[r, F.STEER] = acc, steer
    beta = np.arctan(0.5 * np.tan(steer))
    h = f[r, F.HEADING]
    f[r, F.X] = f[r, F.X] + v * np.cos(h + beta) * dt
    f[r, F.Y] = f[r, F.Y] + v * np.sin(h + beta) * dt
    hit = r[i[r, I.IMPACT] != 0]  # the collision push of the last tick, then the row is a wreck
    f[hit, F.X] = f[hit, F.X] + f[hit, F.IMPACT_X]
    f[hit, F.Y] = f[hit, F.Y] + f[hit, F.IMPACT_Y]
    f[hit, F.IMPACT_X] = 0.0
    f[hit, F.IMPACT_Y] = 0.0
    i[hit, I.IMPACT] = 0
    i[hit, I.CRASHED] = 1
    f[r, F.HEADING] = h + v * np.sin(beta) / (f[r, F.LENGTH] / 2) * dt
    f[r, F.SPEED] = v + acc * dt
    f[r, F.CLOCK] = f[r, F.CLOCK] + dt
    f[r, F.TIMER] = f[r, F.TIMER] + dt
    # Closest lane centre, the first on ties (argmin keeps the first).
    i[r, I.LANE] = np.argmin(np.abs(f[r, F.Y][:, None] - np.arange(lanes)[None, :] * width), axis=1)


def _corners(f: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Body corners (rows, 4, 2) of rows `r`: rear right, rear left, front left, front right."""
    c, s = np.cos(f[r, F.HEADING])[:, None], np.sin(f[r, F.HEADING])[:, None]
    lx = np.array([-1.0, -1.0, 1.0, 1.0])[None, :] * f[r, F.LENGTH][:, None] / 2
    ly = np.array([-1.0, 1.0, 1.0, -1.0])[None, :] * f[r, F.WIDTH][:, None] / 2
    return np.stack((c * lx - s * ly + f[r, F.X][:, None], s * lx + c * ly + f[r, F.Y][:, None]), axis=2)


def _interval_distance(
    min_a: np.ndarray, max_a: np.ndarray, min_b: np.ndarray, max_b: np.ndarray
) -> np.ndarray:
    """highway-env's utils.interval_distance elementwise (> 0: the intervals are apart)."""
    return np.where(min_a < min_b, min_b - max_a, min_a - max_b)


def _polygons(
    f: np.ndarray, p: np.ndarray, q: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """are_polygons_intersecting for pairs (p, q) over dt: (hit, will hit, translation x, translation y)."""
    pa, pb = _corners(f, p), _corners(f, q)
    dax, day = f[p, F.SPEED] * np.cos(f[p, F.HEADING]) * dt, f[p, F.SPEED] * np.sin(f[p, F.HEADING]) * dt
    dbx, dby = f[q, F.SPEED] * np.cos(f[q, F.HEADING]) * dt, f[q, F.SPEED] * np.sin(f[q, F.HEADING]) * dt
    cx, cy = f[p, F.X] - f[q, F.X], f[p, F.Y] - f[q, F.Y]  # centre difference
    intersecting = np.ones(p.shape, dtype=bool)
    will = np.ones(p.shape, dtype=bool)
    min_distance = np.full(p.shape, np.inf)
    tx, ty = np.zeros(p.shape), np.zeros(p.shape)
    # The 8 edge normals; a pair found apart both now and over dt keeps (False, False) whatever the
    # later axes give, and its translation is never used, so every axis runs on every pair.
    for poly in (pa, pb):
        for e in range(4):
            p1, p2 = poly[:, e], poly[:, (e + 1) % 4]
            nx, ny = -p2[:, 1] + p1[:, 1], p2[:, 0] - p1[:, 0]
            norm = np.sqrt(nx * nx + ny * ny)
            nx, ny = nx / norm, ny / norm
            proj_a = pa[:, :, 0] * nx[:, None] + pa[:, :, 1] * ny[:, None]
            proj_b = pb[:, :, 0] * nx[:, None] + pb[:, :, 1] * ny[:, None]
            min_a, max_a = proj_a.min(axis=1), proj_a.max(axis=1)
            min_b, max_b = proj_b.min(axis=1), proj_b.max(axis=1)
            intersecting &= ~(_interval_distance(min_a, max_a, min_b, max_b) > 0)
            projection = nx * (dax - dbx) + ny * (day - dby)
            min_a = np.where(projection < 0, min_a + projection, min_a)
            max_a = np.where(projection < 0, max_a, max_a + projection)
            distance = _interval_distance(min_a, max_a, min_b, max_b)
            will &= ~(distance > 0)
            closer = np.abs(distance) < min_distance
            sign = np.where(cx * nx + cy * ny > 0, 1.0, -1.0)
            min_distance = np.where(closer, np.abs(distance), min_distance)
            tx, ty = np.where(closer, sign * nx, tx), np.where(closer, sign * ny, ty)
    return intersecting, will, np.where(will, min_distance * tx, 0.0), np.where(will, min_distance * ty, 0.0)


def collide(f: np.ndarray, i: np.ndarray, dt: float) -> int:
    """Road.step's collision pass in (lower row, higher row) order; returns how many rows crashed."""
    rows = np.flatnonzero(i[:, I.ALIVE])
    if rows.size < 2:
        return 0
    x, y = f[rows, F.X], f[rows, F.Y]
    dx, dy = x[None, :] - x[:, None], y[None, :] - y[:, None]  # [lower, higher]: higher minus lower
    # Vehicle._is_colliding's circle pre-check, with the lower row's speed (it is `self`).
    radius = (f[rows, F.DIAG][:, None] + f[rows, F.DIAG][None, :]) / 2 + f[rows, F.SPEED][:, None] * dt
    # All pairs: the kernel's sweep along x only skips pairs this circle test would refuse anyway.
    near = np.triu(~(np.sqrt(dx * dx + dy * dy) > radius), 1)
    a, b = np.nonzero(near)  # row-major: lexicographic (lower row, higher row)
    if a.size == 0:
        return 0
    p, q = rows[a], rows[b]
    hit, will, tx, ty = _polygons(f, p, q, dt)
    # Pair by pair in order: a row in two collisions keeps the push of the later pair.
    for k in np.flatnonzero(will):
        f[p[k], F.IMPACT_X], f[p[k], F.IMPACT_Y] = tx[k] / 2, ty[k] / 2
        f[q[k], F.IMPACT_X], f[q[k], F.IMPACT_Y] = -tx[k] / 2, -ty[k] / 2
    i[p[will], I.IMPACT] = 1
    i[q[will], I.IMPACT] = 1
    wrecked = np.unique(np.concatenate((p[hit], q[hit])))
    crashed = int(np.count_nonzero(i[wrecked, I.CRASHED] == 0))
    i[wrecked, I.CRASHED] = 1
    return crashed


__all__ = ["decide", "move", "collide", "neighbour_tables"]
