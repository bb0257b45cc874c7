"""Pictures: the map with trajectories as a PNG (numpy only), and the study's figures.

:func:`write_png` / :func:`read_png` are a minimal PNG codec (zlib + struct) so the
demo needs nothing beyond numpy. :func:`plot_sweep` draws the study's Fig. 1
(precision vs resolution) and Fig. 2 (runtime vs resolution) with matplotlib, the
optional ``plot`` extra.
"""

from __future__ import annotations

import csv
import io
import math
import struct
import zlib
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from lidarslam import bitmap_font
from lidarslam.errors import InputError
from lidarslam.io._files import PathLike, atomic_write, check_readable, write_bytes_atomic
from lidarslam.io.mapfile import probabilities_to_pixels

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_CHANNELS = {0: 1, 2: 3, 4: 2, 6: 4}  # PNG colour type -> samples per pixel


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of an 8-bit (H, W) grey, (H, W, 3) RGB or (H, W, 4) RGBA image."""
    out = io.BytesIO()
    _write_png_to(out, *_png_shape(image), [image])
    return out.getvalue()


def _png_shape(image: np.ndarray) -> tuple[int, int, int]:
    """(H, W, channels) of an image :func:`encode_png` accepts; ValueError otherwise."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError(f"image must be uint8, got {img.dtype}")
    shape = img.shape + (1,) if img.ndim == 2 else img.shape
    if len(shape) != 3 or shape[2] not in (1, 3, 4) or shape[0] == 0 or shape[1] == 0:
        raise ValueError(f"image must be (H, W), (H, W, 3) or (H, W, 4), got {np.shape(image)}")
    return shape


def _write_png_to(f: IO[bytes], h: int, w: int, c: int, blocks: Iterable[np.ndarray]) -> None:
    """Writes a PNG of ``h`` x ``w`` pixels of ``c`` channels whose rows come in ``blocks``
    (uint8, (rows, W[, c]), top to bottom): the bytes of a one-shot encoding (filter 0 on
    every row, one IDAT chunk of zlib level 6), with memory for one block and the
    compressed data."""
    colour = {1: 0, 3: 2, 4: 6}[c]
    z = zlib.compressobj(6)
    parts: list[bytes] = []
    done = 0
    for block in blocks:
        b = np.asarray(block).reshape(-1, w * c)
        rows = np.zeros((len(b), 1 + w * c), dtype=np.uint8)  # filter byte 0 (None) per row
        rows[:, 1:] = b
        parts.append(z.compress(rows.tobytes()))
        done += len(b)
    parts.append(z.flush())
    if done != h:
        raise ValueError(f"PNG rows: {done} given for an image of {h}")
    ihdr = struct.pack(">IIBBBBB", w, h, 8, colour, 0, 0, 0)
    crc = zlib.crc32(b"IDAT")
    for part in parts:
        crc = zlib.crc32(part, crc)
    f.write(PNG_SIGNATURE + _chunk(b"IHDR", ihdr))
    f.write(struct.pack(">I", sum(len(part) for part in parts)) + b"IDAT")
    for part in parts:
        f.write(part)
    f.write(struct.pack(">I", crc) + _chunk(b"IEND", b""))


def write_png(path: PathLike, rgb: np.ndarray) -> None:
    """Write an 8-bit image (see :func:`encode_png`) as a PNG file, atomically."""
    shape = _png_shape(rgb)
    with atomic_write(path, binary=True, gz=False) as f:
        _write_png_to(f, *shape, [rgb])


def _unfilter(raw: bytes, h: int, w: int, c: int) -> np.ndarray:
    stride = w * c
    data = np.frombuffer(raw, dtype=np.uint8)
    if len(data) != h * (stride + 1):
        raise ValueError(f"image data has {len(data)} bytes, expected {h * (stride + 1)}")
    data = data.reshape(h, stride + 1)
    out = np.zeros((h, stride), dtype=np.uint8)
    prev = np.zeros(stride, dtype=np.int64)
    for y in range(h):
        ftype, line = int(data[y, 0]), data[y, 1:].astype(np.int64)
        if ftype == 0:
            cur = line
        elif ftype == 1:  # Sub: a running sum per channel
            cur = (np.cumsum(line.reshape(w, c), axis=0) % 256).reshape(-1)
        elif ftype == 2:  # Up
            cur = (line + prev) % 256
        elif ftype in (3, 4):  # Average, Paeth: sequential in x
            cur = np.zeros(stride, dtype=np.int64)
            for x in range(stride):
                a = cur[x - c] if x >= c else 0
                b = prev[x]
                if ftype == 3:
                    pred = (a + b) // 2
                else:
                    cc = prev[x - c] if x >= c else 0
                    p = a + b - cc
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - cc)
                    pred = a if pa <= pb and pa <= pc else (b if pb <= pc else cc)
                cur[x] = (line[x] + pred) % 256
        else:
            raise ValueError(f"unknown PNG filter type {ftype} in row {y}")
        out[y] = cur
        prev = cur
    return out


def decode_png(data: bytes, path: PathLike | None = None) -> np.ndarray:
    """Decode an 8-bit, non-interlaced grey/RGB/grey+alpha/RGBA PNG (filters 0-4).

    Returns (H, W) for grey, else (H, W, channels), uint8.
    """
    if not data.startswith(PNG_SIGNATURE):
        raise InputError("not a PNG file", path)
    pos, ihdr, idat = len(PNG_SIGNATURE), None, []
    while pos + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[pos : pos + 8])
        body = data[pos + 8 : pos + 8 + length]
        crc = data[pos + 8 + length : pos + 12 + length]
        if len(body) != length or len(crc) != 4:
            raise InputError("truncated PNG", path)
        if struct.unpack(">I", crc)[0] != zlib.crc32(kind + body):
            raise InputError(f"PNG chunk {kind!r}: bad CRC", path)
        if kind == b"IHDR":
            ihdr = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
        pos += 12 + length
    if ihdr is None or not idat:
        raise InputError("PNG without IHDR or IDAT", path)
    w, h, depth, colour, _comp, _filt, interlace = ihdr
    if depth != 8 or colour not in _CHANNELS or interlace != 0:
        raise InputError(
            f"unsupported PNG (bit depth {depth}, colour type {colour}, interlace {interlace})", path
        )
    c = _CHANNELS[colour]
    try:
        pixels = _unfilter(zlib.decompress(b"".join(idat)), h, w, c)
    except (zlib.error, ValueError) as e:
        raise InputError(f"corrupt PNG data: {e}", path) from e
    img = pixels.reshape(h, w, c)
    return img[:, :, 0] if c == 1 else img


def read_png(path: PathLike) -> np.ndarray:
    """Read a PNG file that :func:`decode_png` supports (for tests and round trips)."""
    p = check_readable(path)
    return decode_png(p.read_bytes(), p)


def _clip_segments(
    x0: np.ndarray, y0: np.ndarray, x1: np.ndarray, y1: np.ndarray, w: int, h: int
) -> tuple[np.ndarray, ...]:
    """Liang-Barsky clipping of segments to the box [0, w-1] x [0, h-1]; drops outside ones."""
    dx, dy = x1 - x0, y1 - y0
    t0, t1 = np.zeros_like(x0), np.ones_like(x0)
    keep = np.ones(len(x0), dtype=bool)
    for p, q in ((-dx, x0), (dx, (w - 1) - x0), (-dy, y0), (dy, (h - 1) - y0)):
        par = p == 0
        keep &= ~(par & (q < 0))
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(par, 0.0, q / np.where(par, 1.0, p))
        t0 = np.where(~par & (p < 0), np.maximum(t0, r), t0)
        t1 = np.where(~par & (p > 0), np.minimum(t1, r), t1)
    keep &= t0 <= t1
    return (x0 + t0 * dx)[keep], (y0 + t0 * dy)[keep], (x0 + t1 * dx)[keep], (y0 + t1 * dy)[keep]


def line_pixels(cols: np.ndarray, rows: np.ndarray, w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (rows, cols) of the polyline through the given float pixel coordinates.

    Each segment is clipped to the image, then sampled once per pixel step along
    its major axis and rounded (the digital-differential form of Bresenham's
    algorithm), all segments at once.
    """
    c = np.asarray(cols, dtype=np.float64)
    r = np.asarray(rows, dtype=np.float64)
    ok = np.isfinite(c) & np.isfinite(r)
    c, r = c[ok], r[ok]
    if len(c) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if len(c) == 1:
        c, r = np.repeat(c, 2), np.repeat(r, 2)
    x0, y0, x1, y1 = _clip_segments(c[:-1], r[:-1], c[1:], r[1:], w, h)
    steps = np.ceil(np.maximum(np.abs(x1 - x0), np.abs(y1 - y0))).astype(np.int64) + 1
    seg = np.repeat(np.arange(len(steps)), steps)
    k = np.arange(len(seg)) - np.repeat(np.cumsum(steps) - steps, steps)
    t = k / np.maximum(steps[seg] - 1, 1)
    xs = np.rint(x0[seg] + t * (x1 - x0)[seg]).astype(np.int64)
    ys = np.rint(y0[seg] + t * (y1 - y0)[seg]).astype(np.int64)
    inside = (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)
    return ys[inside], xs[inside]


def map_image(probabilities: np.ndarray, scale: int = 1) -> np.ndarray:
    """The map as an RGB image like the PGM (row 0 = max y), upscaled ``scale`` times."""
    grey = probabilities_to_pixels(probabilities)[::-1]
    if scale > 1:
        grey = np.repeat(np.repeat(grey, scale, axis=0), scale, axis=1)
    return np.repeat(grey[:, :, None], 3, axis=2)


def render_map_png(
    path: PathLike,
    probabilities: np.ndarray,
    resolution: float,
    origin_xy: tuple[float, float],
    trajectories: Sequence[tuple[np.ndarray, tuple[int, int, int], str]] = (),
    *,
    min_size: int = 800,
    line_width: int = 2,
    legend: bool = True,
) -> np.ndarray:
    """Write the map (grey, NaN = unknown) with trajectories drawn on it as a PNG.

    ``trajectories`` holds ``(xy (N, 2) in metres, (r, g, b), label)``; the label is
    drawn in the legend (top left: a square of each colour and its label, in list order).
    Small maps are upscaled (nearest neighbour) to at least ``min_size`` pixels on
    the long side. Returns the RGB image written.
    """
    p = np.asarray(probabilities)  # no float64 copy: a large map is big enough as it is
    if p.ndim != 2 or p.size == 0:
        raise ValueError(f"probabilities must be a non-empty 2-D array, got shape {p.shape}")
    blocks = _map_blocks(probabilities_to_pixels(p), resolution, origin_xy, trajectories, min_size, line_width, legend)
    img = np.concatenate(list(blocks))
    write_png(path, img)
    return img


def render_map_pixels_png(
    path: PathLike,
    pixels: np.ndarray,
    resolution: float,
    origin_xy: tuple[float, float],
    trajectories: Sequence[tuple[np.ndarray, tuple[int, int, int], str]] = (),
    *,
    min_size: int = 800,
    line_width: int = 2,
    legend: bool = True,
) -> None:
    """:func:`render_map_png` for a map already in grey values ((H, W) uint8, row 0 = min
    y, as :func:`lidarslam.io.mapfile.probabilities_to_pixels` gives them): the same file,
    drawn and compressed in blocks of rows, without the full RGB image in memory."""
    pix = np.asarray(pixels)
    if pix.ndim != 2 or pix.size == 0 or pix.dtype != np.uint8:
        raise ValueError(f"pixels must be a non-empty 2-D uint8 array, got {pix.dtype} of shape {pix.shape}")
    scale = _map_scale(pix.shape, min_size)
    blocks = _map_blocks(pix, resolution, origin_xy, trajectories, min_size, line_width, legend)
    with atomic_write(path, binary=True, gz=False) as f:
        _write_png_to(f, pix.shape[0] * scale, pix.shape[1] * scale, 3, blocks)


def _map_scale(shape: tuple[int, ...], min_size: int) -> int:
    return max(1, math.ceil(min_size / max(shape)))


def _map_blocks(
    pixels: np.ndarray,
    resolution: float,
    origin_xy: tuple[float, float],
    trajectories: Sequence[tuple[np.ndarray, tuple[int, int, int], str]],
    min_size: int,
    line_width: int,
    legend: bool,
) -> Iterator[np.ndarray]:
    """The RGB map image of grey ``pixels`` (row 0 = min y) with the trajectories and the
    legend drawn, in blocks of rows from the top (about a megapixel each)."""
    scale = _map_scale(pixels.shape, min_size)
    h, w = pixels.shape[0] * scale, pixels.shape[1] * scale
    marks = _map_marks(h, w, scale, resolution, origin_xy, trajectories, line_width, legend)
    top_down = pixels[::-1]
    step = max(1, (1 << 20) // max(1, w * scale))
    for g0 in range(0, pixels.shape[0], step):
        grey = top_down[g0 : g0 + step]
        if scale > 1:
            grey = np.repeat(np.repeat(grey, scale, axis=0), scale, axis=1)
        block = np.repeat(grey[:, :, None], 3, axis=2)
        r0, r1 = g0 * scale, g0 * scale + len(block)
        for rr, cc, colour in marks:  # in drawing order: later marks cover earlier ones
            inside = (rr >= r0) & (rr < r1)
            block[rr[inside] - r0, cc[inside]] = colour
        yield block


def _map_marks(
    h: int,
    w: int,
    scale: int,
    resolution: float,
    origin_xy: tuple[float, float],
    trajectories: Sequence[tuple[np.ndarray, tuple[int, int, int], str]],
    line_width: int,
    legend: bool,
) -> list[tuple[np.ndarray, np.ndarray, tuple[int, int, int]]]:
    """What is drawn over an ``h`` x ``w`` map image, in order: (rows, cols, colour)."""
    ox, oy = float(origin_xy[0]), float(origin_xy[1])
    px_per_m = scale / float(resolution)
    lw = max(1, int(line_width))
    marks = []
    for entry in trajectories:
        xy, colour = np.asarray(entry[0], dtype=np.float64).reshape(-1, 2), entry[1]
        cols = (xy[:, 0] - ox) * px_per_m - 0.5
        rows = (h - 0.5) - (xy[:, 1] - oy) * px_per_m
        rr, cc = line_pixels(cols, rows, w, h)
        for dr in range(-(lw // 2), lw - lw // 2):
            for dc in range(-(lw // 2), lw - lw // 2):
                r2, c2 = rr + dr, cc + dc
                ok = (r2 >= 0) & (r2 < h) & (c2 >= 0) & (c2 < w)
                marks.append((r2[ok], c2[ok], colour))
    if legend and trajectories:
        marks += _legend_marks(h, w, trajectories)
    return marks


def _legend_marks(
    h: int, w: int, trajectories: Sequence[tuple[np.ndarray, tuple[int, int, int], str]]
) -> list[tuple[np.ndarray, np.ndarray, tuple[int, int, int]]]:
    """The legend in the top left corner: per trajectory, a framed square of its colour
    and its label in black, on a white panel."""
    side = max(7, min(h, w) // 60)
    scale = max(1, side // bitmap_font.HEIGHT)
    texts = [bitmap_font.text_mask(str(entry[2]), scale) for entry in trajectories]
    gap, pitch = side // 2, side + side // 2
    rows = [gap + k * pitch for k in range(len(trajectories)) if gap + k * pitch + side + 1 <= h]
    if not rows or gap + side + 1 > w:
        return []
    width = min(w, 2 * gap + side + max(t.shape[1] for t in texts) + gap)
    rr, cc = np.mgrid[0 : rows[-1] + side + gap, 0:width]
    marks = [(rr.ravel(), cc.ravel(), (255, 255, 255))]
    for r0, entry, text in zip(rows, trajectories, texts):
        for d, colour in ((1, (0, 0, 0)), (0, entry[1])):  # a black frame, then the square
            rr, cc = np.mgrid[r0 - d : r0 + side + d, gap - d : gap + side + d]
            marks.append((rr.ravel(), cc.ravel(), colour))
        tr, tc = np.nonzero(text)
        tr, tc = tr + r0 + (side - text.shape[0]) // 2, tc + 2 * gap + side
        ok = (tr < h) & (tc < width)
        marks.append((tr[ok], tc[ok], (0, 0, 0)))
    return marks


SWEEP_COLUMNS = ("resolution", "algorithm", "delta_e", "ate_rmse", "ms_per_scan", "lost")


def _sweep_rows(source: PathLike | Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    if isinstance(source, (str, Path)):
        p = check_readable(source)
        with open(p, newline="", encoding="utf-8") as f:
            raw = list(csv.DictReader(f))
        where: Any = p
    else:
        raw, where = list(source), None
    rows = []
    for k, row in enumerate(raw):
        missing = [c for c in SWEEP_COLUMNS if c not in row]
        line = k + 2 if where is not None else None
        if missing:
            raise InputError(f"sweep table lacks column(s) {', '.join(missing)}", where, line)
        try:
            lost = str(row["lost"]).strip().lower() in ("1", "true", "yes")
            rows.append(
                {
                    "resolution": float(row["resolution"]),
                    "algorithm": str(row["algorithm"]),
                    "delta_e": float(row["delta_e"]),
                    "ate_rmse": float(row["ate_rmse"]),
                    "ms_per_scan": float(row["ms_per_scan"]),
                    "lost": lost,
                }
            )
        except (TypeError, ValueError):
            raise InputError("sweep table: a number column holds a non-number", where, line) from None
    if not rows:
        raise InputError("the sweep table is empty", where)
    return rows


def _save(fig: Any, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    write_bytes_atomic(path, buf.getvalue())


def _figure(rows: list[dict[str, Any]], key: str, ylabel: str, title: str, force_log: bool) -> Any:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    values = np.array([r[key] for r in rows])
    positive = values[np.isfinite(values) & (values > 0)]
    log = force_log or (len(positive) > 0 and positive.max() > 100.0 * positive.min())
    markers = "osD^v<>p*h"
    for k, name in enumerate(dict.fromkeys(r["algorithm"] for r in rows)):
        mine = sorted((r for r in rows if r["algorithm"] == name), key=lambda r: r["resolution"])
        x = np.array([r["resolution"] for r in mine])
        y = np.array([r[key] for r in mine])
        lost = np.array([r["lost"] for r in mine])
        good = np.isfinite(y) & (y > 0 if log else True)
        (ln,) = ax.plot(x[good], y[good], marker=markers[k % len(markers)], label=name)
        bad = lost & good
        if bad.any():
            ax.plot(x[bad], y[bad], "x", color=ln.get_color(), markersize=11, mew=2,
                    label=f"{name} (lost track)")
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("resolution (cells per metre)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return fig


def require_matplotlib() -> None:
    """Raises the one-line InputError of a missing matplotlib (the `plot` extra): called
    before long work whose end draws figures, so that it fails at once, not after."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise InputError("matplotlib is needed for the figures: pip install 'lidarslam[plot]'") from None


def plot_sweep(source: PathLike | Iterable[dict[str, Any]], out_dir: PathLike) -> list[Path]:
    """Draw the study's figures from a sweep table (a CSV path or rows as dicts).

    Writes ``precision_vs_resolution.png`` (ΔE, log scale if the values span more
    than 100x; lost runs marked x) and ``runtime_vs_resolution.png`` (ms per scan,
    log scale) into ``out_dir``; returns their paths.
    """
    require_matplotlib()
    rows = _sweep_rows(source)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = [
        ("precision_vs_resolution.png", "delta_e", "ΔE (m)",
         "Precision vs resolution (the study's Fig. 1)", False),
        ("runtime_vs_resolution.png", "ms_per_scan", "time per scan (ms)",
         "Runtime vs resolution (the study's Fig. 2)", True),
    ]
    paths = []
    for name, key, ylabel, title, force_log in figs:
        path = out / name
        _save(_figure(rows, key, ylabel, title, force_log), path)
        paths.append(path)
    return paths
