"""The numpy-only PNG codec, the map rendering and the sweep figures."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

from lidarslam.bitmap_font import text_mask
from lidarslam.errors import InputError
from lidarslam.io.mapfile import probabilities_to_pixels
from lidarslam.plot import (
    _legend_marks,
    decode_png,
    encode_png,
    line_pixels,
    map_image,
    read_png,
    render_map_pixels_png,
    render_map_png,
    write_png,
)


def _png_with_filters(img: np.ndarray, filters: list[int]) -> bytes:
    """Encode with the given per-row filter types, straight from the PNG spec."""
    h, w, c = img.shape
    raw = b""
    prev = np.zeros(w * c, dtype=np.int64)
    for y in range(h):
        cur = img[y].reshape(-1).astype(np.int64)
        a = np.concatenate((np.zeros(c, dtype=np.int64), cur[:-c]))
        b = prev
        cc = np.concatenate((np.zeros(c, dtype=np.int64), prev[:-c]))
        f = filters[y]
        if f == 0:
            pred = np.zeros_like(cur)
        elif f == 1:
            pred = a
        elif f == 2:
            pred = b
        elif f == 3:
            pred = (a + b) // 2
        else:
            p = a + b - cc
            pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - cc)
            pred = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, cc))
        raw += bytes([f]) + ((cur - pred) % 256).astype(np.uint8).tobytes()
        prev = cur

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def test_png_decoder_handles_all_filters():
    rng = np.random.default_rng(15)
    img = rng.integers(0, 256, (10, 6, 3), dtype=np.uint8)
    data = _png_with_filters(img, [0, 1, 2, 3, 4, 4, 3, 2, 1, 0])
    np.testing.assert_array_equal(decode_png(data), img)
    with pytest.raises(InputError, match="not a PNG"):
        decode_png(b"GIF89a")


def test_render_map_png(tmp_path):
    p = np.full((20, 40), np.nan)
    p[5:15, 5:35] = 0.0
    p[10, 5:35] = 1.0
    n = 10_000
    xy = np.column_stack((np.linspace(0.3, 1.7, n), np.full(n, 0.55)))  # y = 0.55 -> grid row 11
    img = render_map_png(tmp_path / "map.png", p, 0.05, (0.0, 0.0),
                         [(xy, (255, 0, 0), "estimate"), (np.array([[50.0, 50.0]]), (0, 0, 255), "far")])
    assert max(img.shape[:2]) >= 800
    np.testing.assert_array_equal(read_png(tmp_path / "map.png"), img)
    scale = img.shape[1] // 40
    red = np.all(img == (255, 0, 0), axis=2)
    red[:, : 5 * scale] = False  # the legend squares sit in the top-left corner
    rows = np.flatnonzero(red.any(axis=1))
    # grid row 11 is image rows (20 - 12) * scale .. (20 - 11) * scale
    assert rows.min() >= (20 - 12) * scale and rows.max() < (20 - 11) * scale + 2
    cols = np.flatnonzero(red.any(axis=0))
    assert cols.min() <= round(0.3 / 0.05 * scale) + 1 and cols.max() >= round(1.7 / 0.05 * scale) - 2
    assert img[img.shape[0] - 1, img.shape[1] - 1].tolist() == [205, 205, 205]


def test_the_legend_names_each_trajectory(tmp_path):
    p = np.full((300, 400), np.nan)  # unknown: grey
    trajs = [(np.array([[1.0, 1.0], [2.0, 2.0]]), (30, 120, 230), "ground truth"),
             (np.array([[1.0, 2.0], [2.0, 1.0]]), (220, 40, 40), "estimate")]
    img = render_map_png(tmp_path / "map.png", p, 0.05, (0.0, 0.0), trajs)
    h, w = img.shape[:2]
    side = max(7, min(h, w) // 60)
    scale, gap = max(1, side // 7), side // 2
    for k, (_, colour, label) in enumerate(trajs):
        r0 = gap + k * (side + gap)
        assert img[r0 + side // 2, gap + side // 2].tolist() == list(colour)
        ink = text_mask(label, scale)
        top = r0 + (side - ink.shape[0]) // 2
        drawn = img[top : top + ink.shape[0], 2 * gap + side : 2 * gap + side + ink.shape[1]]
        np.testing.assert_array_equal(np.all(drawn == 0, axis=2), ink)
    assert img[0, 0].tolist() == [255, 255, 255]  # the panel behind it
    # Without the legend, the corner is the map's.
    bare = render_map_png(tmp_path / "bare.png", p, 0.05, (0.0, 0.0), trajs, legend=False)
    assert bare[0, 0].tolist() != [255, 255, 255]


def test_the_font_draws_every_supported_character_and_blanks_the_rest():
    for ch in "abcdefghijklmnopqrstuvwxyz0123456789-_.,:()/":
        assert text_mask(ch).any(), ch
        assert text_mask(ch).shape == (7, 6)
    np.testing.assert_array_equal(text_mask("A"), text_mask("a"))
    assert not text_mask("é ").any()
    assert text_mask("ab", 3).shape == (21, 36)
    with pytest.raises(ValueError, match="scale"):
        text_mask("a", 0)


def _drawn_whole(p, resolution, origin, trajectories, lw):
    """The map image drawn in one piece, as render_map_png did before it drew in blocks."""
    scale = max(1, int(np.ceil(800 / max(p.shape))))
    img = map_image(p, scale)
    h, w = img.shape[:2]
    for xy, colour, _ in trajectories:
        rr, cc = line_pixels((xy[:, 0] - origin[0]) * scale / resolution - 0.5,
                             (h - 0.5) - (xy[:, 1] - origin[1]) * scale / resolution, w, h)
        for dr in range(-(lw // 2), lw - lw // 2):
            for dc in range(-(lw // 2), lw - lw // 2):
                r2, c2 = rr + dr, cc + dc
                ok = (r2 >= 0) & (r2 < h) & (c2 >= 0) & (c2 < w)
                img[r2[ok], c2[ok]] = colour
    for rr, cc, colour in _legend_marks(h, w, trajectories):
        img[rr, cc] = colour
    return img


@pytest.mark.parametrize("shape, lw", [((20, 40), 2), ((700, 900), 3), ((2300, 1500), 1)])
def test_map_drawn_in_blocks_is_the_whole_drawing(tmp_path, shape, lw):
    rng = np.random.default_rng(shape[0])
    p = rng.random(shape).astype(np.float32)
    p[rng.random(shape) < 0.3] = np.nan
    extent = np.array(shape[::-1]) * 0.05
    walk = np.cumsum(rng.normal(0, 0.4, (3000, 2)), axis=0) % extent  # crosses every band
    trajs = [(walk, (30, 120, 230), "gt"), (walk[::-1] + 0.2, (220, 40, 40), "est"), (walk[:5] - 9.0, (0, 255, 0), "outside")]
    expect = _drawn_whole(p, 0.05, (0.0, 0.0), trajs, lw)
    img = render_map_png(tmp_path / "a.png", p, 0.05, (0.0, 0.0), trajs, line_width=lw)
    np.testing.assert_array_equal(img, expect)
    render_map_pixels_png(tmp_path / "b.png", probabilities_to_pixels(p), 0.05, (0.0, 0.0), trajs, line_width=lw)
    assert (tmp_path / "b.png").read_bytes() == (tmp_path / "a.png").read_bytes() == encode_png(expect)
    with pytest.raises(ValueError, match="uint8"):
        render_map_pixels_png(tmp_path / "c.png", p, 0.05, (0.0, 0.0))


def test_png_is_one_idat_of_filter_0_rows_at_level_6(tmp_path):
    img = (np.arange(3 * 70 * 50) % 251).astype(np.uint8).reshape(70, 50, 3)
    rows = np.zeros((70, 1 + 150), dtype=np.uint8)
    rows[:, 1:] = img.reshape(70, 150)
    ihdr = struct.pack(">IIBBBBB", 50, 70, 8, 2, 0, 0, 0)
    chunk = lambda kind, data: struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))  # noqa: E731
    expect = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(rows.tobytes(), 6)) + chunk(b"IEND", b"")
    assert encode_png(img) == expect
    write_png(tmp_path / "x.png", img)
    assert (tmp_path / "x.png").read_bytes() == expect
    with pytest.raises(ValueError):
        encode_png(img.astype(np.float32))


# --- sweep figures ---------------------------------------------------------------


def test_plot_sweep_writes_both_figures(tmp_path):
    pytest.importorskip("matplotlib")
    from lidarslam.plot import plot_sweep

    csv_path = tmp_path / "sweep.csv"
    rows = ["resolution,algorithm,delta_e,ate_rmse,ms_per_scan,lost"]
    for res in (10, 20, 50, 100):
        rows.append(f"{res},pattern,{1.0 / res},{2.0 / res},{0.01 * res * res},{int(res == 100)}")
        rows.append(f"{res},study-icp,0.3,0.4,0.5,0")
    csv_path.write_text("\n".join(rows) + "\n")
    out = tmp_path / "figs"
    paths = plot_sweep(csv_path, out)
    assert sorted(p.name for p in paths) == ["precision_vs_resolution.png", "runtime_vs_resolution.png"]
    for p in paths:
        assert p.read_bytes().startswith(b"\x89PNG")
    bad = tmp_path / "bad.csv"
    bad.write_text("resolution,algorithm\n1,pattern\n")
    with pytest.raises(InputError, match="lacks column"):
        plot_sweep(bad, out)
