"""Occupancy maps in the ROS map_server format: an 8-bit PGM image plus a YAML file.

The probability array handed in has row 0 = the lowest y (the grid's natural
order); the image has row 0 at the top = the highest y, so rows are flipped on
write and read. Pixel = round(255 * (1 - p)) for known cells (occupied is dark),
205 for unknown (NaN) cells; a known cell that would round to 205 is written as 204
(map_server reads both as "unknown" in trinary mode, and the file stays
unambiguous). ``origin`` is the world position of the lower-left corner of the
lower-left pixel, as map_server expects.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np

from lidarslam.errors import InputError
from lidarslam.io._files import PathLike, atomic_write, check_readable

UNKNOWN = 205
OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.196


def probabilities_to_pixels(probabilities: np.ndarray) -> np.ndarray:
    """Map probabilities (H, W), NaN = unknown, to map_server grey values (not flipped).

    Works through blocks of rows, so that a large map (the hospital's has 52 million
    cells) needs no full-size floating-point temporaries."""
    p = np.asarray(probabilities)
    if p.ndim != 2:
        raise ValueError(f"probabilities must be a 2-D array, got shape {p.shape}")
    if not np.issubdtype(p.dtype, np.floating):
        p = p.astype(np.float64)
    pix = np.empty(p.shape, dtype=np.uint8)
    step = max(1, (1 << 20) // max(1, p.shape[1]))
    for r0 in range(0, p.shape[0], step):
        block = p[r0 : r0 + step].astype(np.float64)
        known = ~np.isnan(block)
        if np.any(known & ((block < 0.0) | (block > 1.0) | ~np.isfinite(block))):
            raise ValueError("probabilities must lie in [0, 1] (NaN = unknown)")
        v = np.rint(255.0 * (1.0 - np.where(known, block, 0.0))).astype(np.uint8)
        v[v == UNKNOWN] = UNKNOWN - 1
        v[~known] = UNKNOWN
        pix[r0 : r0 + step] = v
    return pix


def encode_pgm(pixels: np.ndarray, comment: str | None = None) -> bytes:
    """A binary (P5) 8-bit PGM of ``pixels`` (H, W) uint8, row 0 at the top."""
    pix = np.ascontiguousarray(pixels, dtype=np.uint8)
    h, w = pix.shape
    return pgm_header(w, h, comment) + pix.tobytes()


def pgm_header(width: int, height: int, comment: str | None = None) -> bytes:
    """The header of a binary 8-bit PGM of ``width`` x ``height`` pixels; the pixels follow."""
    head = "P5\n"
    if comment:
        head += "".join(f"# {c}\n" for c in comment.splitlines())
    head += f"{width} {height}\n255\n"
    return head.encode("ascii")


def decode_pgm(data: bytes, path: PathLike | None = None) -> np.ndarray:
    """Decode a binary 8-bit PGM (P5, maxval <= 255) into an (H, W) uint8 array."""
    pos = 0
    tokens: list[bytes] = []
    while len(tokens) < 4:
        while pos < len(data) and data[pos : pos + 1].isspace():
            pos += 1
        if pos < len(data) and data[pos : pos + 1] == b"#":
            while pos < len(data) and data[pos : pos + 1] not in (b"\n", b"\r"):
                pos += 1
            continue
        start = pos
        while pos < len(data) and not data[pos : pos + 1].isspace() and data[pos : pos + 1] != b"#":
            pos += 1
        if start == pos:
            raise InputError("truncated PGM header", path)
        tokens.append(data[start:pos])
    if tokens[0] != b"P5":
        raise InputError(f"not a binary PGM (magic {tokens[0][:8]!r}, expected P5)", path)
    try:
        w, h, maxval = (int(t) for t in tokens[1:])
    except ValueError:
        raise InputError("bad PGM header", path) from None
    if w <= 0 or h <= 0 or not 0 < maxval <= 255:
        raise InputError(f"unsupported PGM: {w}x{h}, maxval {maxval} (need 8-bit)", path)
    pos += 1  # the single whitespace byte after maxval
    body = data[pos : pos + w * h]
    if len(body) != w * h:
        raise InputError(f"PGM data truncated: {len(body)} of {w * h} bytes", path)
    pix = np.frombuffer(body, dtype=np.uint8).reshape(h, w).copy()
    if maxval != 255:
        pix = np.rint(pix.astype(np.float64) * (255.0 / maxval)).astype(np.uint8)
    return pix


def write_pgm_yaml(
    pgm_path: PathLike,
    yaml_path: PathLike,
    probabilities: np.ndarray,
    resolution_m_per_cell: float,
    origin_xy: tuple[float, float],
) -> None:
    """Write ``probabilities`` (H, W; row 0 = min y; NaN = unknown) as map_server PGM + YAML.

    ``resolution_m_per_cell`` is metres per cell; ``origin_xy`` the world (x, y) of the
    lower-left corner of the map. Both files are written atomically.
    """
    _check_placement(resolution_m_per_cell, origin_xy)
    write_map_pixels(pgm_path, yaml_path, probabilities_to_pixels(probabilities), resolution_m_per_cell, origin_xy)


def _check_placement(resolution_m_per_cell: float, origin_xy: tuple[float, float]) -> tuple[float, float, float]:
    res = float(resolution_m_per_cell)
    ox, oy = (float(v) for v in origin_xy)
    if not (math.isfinite(res) and res > 0.0):
        raise ValueError(f"resolution must be a positive number of metres per cell, got {res}")
    if not (math.isfinite(ox) and math.isfinite(oy)):
        raise ValueError(f"origin must be finite, got {origin_xy}")
    return res, ox, oy


def write_map_pixels(
    pgm_path: PathLike,
    yaml_path: PathLike,
    pixels: np.ndarray,
    resolution_m_per_cell: float,
    origin_xy: tuple[float, float],
) -> None:
    """:func:`write_pgm_yaml` for a map already in grey values (H, W) uint8 (row 0 = min
    y, as :func:`probabilities_to_pixels` gives them): the same files, written in blocks
    of rows (no full-size copy of the image)."""
    res, ox, oy = _check_placement(resolution_m_per_cell, origin_xy)
    pix = np.asarray(pixels)
    if pix.ndim != 2 or pix.dtype != np.uint8:
        raise ValueError(f"pixels must be a 2-D uint8 array, got {pix.dtype} of shape {pix.shape}")
    pgm, yml = Path(pgm_path), Path(yaml_path)
    try:
        image = os.path.relpath(pgm.resolve(), yml.resolve().parent)
    except ValueError:  # different drives (Windows)
        image = str(pgm.resolve())
    with atomic_write(pgm, binary=True, gz=False) as f:
        f.write(pgm_header(pix.shape[1], pix.shape[0], f"lidarslam map, {res!r} m/cell"))
        top_down = pix[::-1]
        step = max(1, (1 << 20) // max(1, pix.shape[1]))
        for r0 in range(0, pix.shape[0], step):
            f.write(np.ascontiguousarray(top_down[r0 : r0 + step]).tobytes())
    with atomic_write(yml, gz=False) as f:
        f.write(
            f"image: {image}\n"
            "mode: trinary\n"
            f"resolution: {res!r}\n"
            f"origin: [{ox!r}, {oy!r}, 0.0]\n"
            "negate: 0\n"
            f"occupied_thresh: {OCCUPIED_THRESH}\n"
            f"free_thresh: {FREE_THRESH}\n"
        )


def _parse_yaml(path: Path) -> dict[str, str]:
    """The flat ``key: value`` pairs of a map YAML (all that map_server uses)."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read: {e}", path) from e
    out: dict[str, str] = {}
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = re.sub(r"\s+#.*$", "", line).strip()
        if not s or s.startswith("#"):
            continue
        key, sep, val = s.partition(":")
        if not sep:
            raise InputError(f"expected 'key: value', got {line.strip()!r}", path, lineno)
        out[key.strip()] = val.strip().strip("'\"")
    return out


def read_pgm_yaml(yaml_path: PathLike) -> tuple[np.ndarray, float, tuple[float, float]]:
    """Read a map_server map: ``(probabilities (H, W; row 0 = min y; NaN = unknown),
    resolution in m/cell, origin (x, y))``.

    Pixel 205 reads back as unknown, any other pixel as p = (255 - v) / 255
    (v / 255 with ``negate: 1``).
    """
    yml = check_readable(yaml_path)
    meta = _parse_yaml(yml)
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise InputError(f"map YAML lacks '{key}'", yml)
    try:
        res = float(meta["resolution"])
        origin = [float(v) for v in meta["origin"].strip("[]").split(",")]
        negate = int(meta.get("negate", "0"))
    except ValueError:
        raise InputError("map YAML: resolution, origin or negate is not a number", yml) from None
    if len(origin) < 2:
        raise InputError("map YAML: origin needs [x, y, yaw]", yml)
    pgm = check_readable(yml.parent / meta["image"])
    pix = decode_pgm(pgm.read_bytes(), pgm)[::-1]
    v = pix.astype(np.float64)
    p = v / 255.0 if negate else (255.0 - v) / 255.0
    p[pix == UNKNOWN] = np.nan
    return p, res, (origin[0], origin[1])
