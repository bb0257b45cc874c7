"""A robot driving a closed path of waypoints at a set speed, scanning at a set rate."""

from __future__ import annotations

import math

import numpy as np

from lidarslam.se2 import wrap_angle


MAX_POSES = 5_000_000  # poses a drive may make (120 MB of float64 poses and stamps)


def drive(
    waypoints: list[tuple[float, float]],
    *,
    speed: float,
    rate: float,
    heading: str = "fixed",
    turn_rate_deg: float = 90.0,
    laps: int = 1,
    closed: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Poses ``(K, 3)`` and timestamps ``(K,)`` of a robot driving the waypoints.

    The robot moves ``speed / rate`` metres between scans along the polyline.
    ``heading="fixed"`` keeps heading 0 (a holonomic robot: the study's setting, since
    its matchers estimate translation only). ``heading="follow"`` faces the direction of
    travel and, at each corner, turns in place at ``turn_rate_deg`` per second.
    """
    if speed <= 0 or rate <= 0 or laps < 1 or turn_rate_deg <= 0:
        raise ValueError("speed, rate, turn_rate_deg must be > 0 and laps >= 1")
    if heading not in ("fixed", "follow"):
        raise ValueError(f"heading must be 'fixed' or 'follow', got {heading!r}")
    pts = [tuple(map(float, p)) for p in waypoints]
    if len(pts) < 2:
        raise ValueError("a path needs at least two waypoints")
    step = speed / rate
    turn_step = math.radians(turn_rate_deg) / rate
    # The poses this drive makes, counted before any is (a turn in place takes at most
    # a half turn per corner): a size that no memory holds is refused, not attempted.
    lap = sum(math.dist(a, b) for a, b in zip(pts, pts[1:] + ([pts[0]] if closed else [])))
    turns = len(pts) * math.pi / turn_step if heading == "follow" else 0.0
    estimate = laps * (lap / step + turns) + 1
    if not estimate <= MAX_POSES:
        raise ValueError(
            f"the drive would make about {estimate:.3g} poses (at most {MAX_POSES:g}): "
            "lower [sim] laps or rate, or raise speed"
        )
    route = pts * laps + ([pts[0]] if closed else [])
    poses: list[tuple[float, float, float]] = []
    th = math.atan2(route[1][1] - route[0][1], route[1][0] - route[0][0]) if heading == "follow" else 0.0
    carry = 0.0  # distance already travelled into the current segment
    poses.append((route[0][0], route[0][1], th))
    for a, b in zip(route, route[1:]):
        seg = math.hypot(b[0] - a[0], b[1] - a[1])
        if seg == 0.0:
            continue
        if heading == "follow":
            want = math.atan2(b[1] - a[1], b[0] - a[0])
            while abs(wrap_angle(want - th)) > turn_step:
                th = wrap_angle(th + math.copysign(turn_step, wrap_angle(want - th)))
                poses.append((a[0], a[1], th))
            th = want
        s = step - carry
        while s <= seg + 1e-12:
            f = s / seg
            poses.append((a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), th))
            s += step
        carry = seg - (s - step)
    arr = np.array(poses, dtype=np.float64)
    return arr, np.arange(len(arr), dtype=np.float64) / rate
