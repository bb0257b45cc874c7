"""The laser's mounting offset: its pose in the robot's base frame from ``/tf_static``.

:func:`_static_transforms` reads the static transform tree (``child -> (parent,
transform)``, leading ``/`` dropped from frame names); :func:`_laser_offset`
composes the chain from the scan's ``header.frame_id`` up to a base frame (the
odometry's ``child_frame_id``, else one of :data:`BASE_FRAMES`, else the root of
the laser's tree) and gives its planar part ``(x, y, yaw)``.
"""

from __future__ import annotations

import math

from lidarslam.io.rosbag.backends import _Backend
from lidarslam.io.rosbag.messages import Pose2, _yaw

TF_TYPE = "tf2_msgs/msg/TFMessage"
TF_STATIC_TOPIC = "/tf_static"
BASE_FRAMES = ("base_link", "base_footprint")

_Transform = tuple[tuple[float, float, float], tuple[float, float, float, float]]  # t, q (xyzw)
_IDENTITY: _Transform = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


def _qmul(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float, float]:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def _rotate(q: tuple[float, ...], v: tuple[float, ...]) -> tuple[float, float, float]:
    x, y, z, _w = _qmul(_qmul(q, (*v, 0.0)), (-q[0], -q[1], -q[2], q[3]))
    return (x, y, z)


def _compose(a: _Transform, b: _Transform) -> _Transform:
    """``a * b``: ``b`` expressed in the frame that ``a`` maps from."""
    r = _rotate(a[1], b[0])
    return (a[0][0] + r[0], a[0][1] + r[1], a[0][2] + r[2]), _qmul(a[1], b[1])


def _inverse(a: _Transform) -> _Transform:
    qi = (-a[1][0], -a[1][1], -a[1][2], a[1][3])
    t = _rotate(qi, a[0])
    return (-t[0], -t[1], -t[2]), qi


def _frame(name: str) -> str:
    return name.lstrip("/")  # tf2 frames have no leading slash; ROS1 tf ones often did


def _static_transforms(b: _Backend) -> dict[str, tuple[str, _Transform]] | None:
    """``child -> (parent, T_parent_child)`` from ``/tf_static``; None without that topic."""
    names = [n for n, t in b.topics.items() if n == TF_STATIC_TOPIC and t.msgtype == TF_TYPE]
    if not names:
        return None
    tree: dict[str, tuple[str, _Transform]] = {}
    for topic, raw in b.messages(set(names)):
        for tf in b.deserialize(topic, raw).transforms:
            t, q = tf.transform.translation, tf.transform.rotation
            norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w) or 1.0
            tree[_frame(tf.child_frame_id)] = (
                _frame(tf.header.frame_id),
                ((t.x, t.y, t.z), (q.x / norm, q.y / norm, q.z / norm, q.w / norm)),
            )
    return tree


def _to_root(tree: dict[str, tuple[str, _Transform]], frame: str) -> tuple[str, _Transform] | None:
    """``(root, T_root_frame)`` following parents up; None on a cycle."""
    T = _IDENTITY
    seen = {frame}
    while frame in tree:
        parent, T_parent_frame = tree[frame]
        T = _compose(T_parent_frame, T)
        if parent in seen:
            return None
        seen.add(parent)
        frame = parent
    return frame, T


def _laser_offset(
    tree: dict[str, tuple[str, _Transform]] | None, laser_frame: str | None, odom_child: str | None
) -> tuple[str | None, Pose2 | None]:
    """``(base frame, laser pose (x, y, yaw) in it)`` from the static transform tree."""
    if tree is None or laser_frame is None:
        return None, None
    laser = _frame(laser_frame)
    frames = set(tree) | {parent for parent, _ in tree.values()}
    laser_chain = _to_root(tree, laser)
    if laser not in frames or laser_chain is None:
        return None, None
    root, T_root_laser = laser_chain

    def planar(T: _Transform) -> Pose2:
        return (T[0][0], T[0][1], _yaw(*T[1]))

    candidates = [_frame(odom_child)] if odom_child else []
    candidates += [f for f in BASE_FRAMES if f not in candidates]
    for base in candidates:
        chain = _to_root(tree, base) if base in frames else None
        if chain is not None and chain[0] == root:
            return base, planar(_compose(_inverse(chain[1]), T_root_laser))
    if root != laser:
        return root, planar(T_root_laser)
    return None, None
