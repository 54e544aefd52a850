"""The report's pictures and HTML (pqcad.report): real PNG files, read back with matplotlib.

Each picture is opened with ``matplotlib.image.imread``: its size is what the figure size
and the 110 dpi make of it (less the tight crop), it is not blank, and the colours it is
meant to show are in it (the planarity ramp's both ends, the convergence plot's two lines).
"""
from __future__ import annotations

import numpy as np

from pqcad import report


def _read(path):
    import matplotlib.image as mpimg

    img = mpimg.imread(str(path))
    assert img.ndim == 3 and img.shape[2] in (3, 4), img.shape
    return img[..., :3]


def _has_colour(img, rgb, tol=0.08, share=1e-4):
    """Whether at least ``share`` of the pixels lie within ``tol`` of ``rgb`` (0..1)."""
    near = np.all(np.abs(img - np.asarray(rgb, float)) <= tol, axis=-1)
    return near.mean() >= share


def _not_blank(img):
    """More than a background: many distinct colours and a good share of non-white pixels."""
    ink = np.any(img < 0.9, axis=-1).mean()
    colours = len(np.unique((img * 255).astype(np.uint8).reshape(-1, 3), axis=0))
    return ink > 0.02 and colours > 20


def _grid(n=6):
    """A wavy n x n quad grid and one value per face rising from 0 to 1 along x."""
    x = np.linspace(0, 10, n + 1)
    X, Y = np.meshgrid(x, x, indexing="ij")
    V = np.column_stack([X.ravel(), Y.ravel(), 0.5 * np.sin(X.ravel() / 3) * np.cos(Y.ravel() / 4)])
    F = np.array([[i * (n + 1) + j, (i + 1) * (n + 1) + j, (i + 1) * (n + 1) + j + 1, i * (n + 1) + j + 1]
                  for i in range(n) for j in range(n)])
    values = np.repeat(np.linspace(0, 1, n), n)
    return V, F, values


def test_planarity_map_png(tmp_path):
    V, F, values = _grid()
    path = report.plot_face_values(V, F, values, tmp_path / "map.png", title="rp", label="rp", vmax=1.0)
    assert path == tmp_path / "map.png" and not list(tmp_path.glob("*.tmp*"))
    img = _read(path)
    h, w = img.shape[:2]
    assert 0.4 * 11 * 110 <= w <= 11 * 110 + 2 and 0.4 * 6 * 110 <= h <= 6 * 110 + 2, img.shape
    assert _not_blank(img)
    # RdYlGn_r: value 0 green, vmax red; the faces (left of the colour bar) show both ends of
    # the ramp, and only the end their values reach
    import matplotlib

    cmap = matplotlib.colormaps["RdYlGn_r"]
    lo, hi = cmap(0.0)[:3], cmap(1.0)[:3]
    faces = img[:, : int(0.7 * w)]
    assert _has_colour(faces, lo) and _has_colour(faces, hi)
    low = _read(report.plot_face_values(V, F, 0.05 * values, tmp_path / "low.png", vmax=1.0))
    faces = low[:, : int(0.7 * low.shape[1])]
    assert _has_colour(faces, lo) and not _has_colour(faces, hi)


def test_convergence_and_histogram_png(tmp_path):
    it = np.arange(1, 41)
    hist = {"planarity": list(0.2 * 0.85 ** it), "surface_distance": list(0.01 * (1 - 0.9 ** it))}
    img = _read(report.plot_convergence(hist, tmp_path / "conv.png", tolerance=0.01))
    assert img.shape[1] >= 0.4 * 9 * 110 and img.shape[0] >= 0.4 * 5 * 110 and _not_blank(img)
    assert _has_colour(img, (0xd6 / 255, 0x27 / 255, 0x28 / 255), tol=0.1)  # the planarity line, red
    assert _has_colour(img, (0x1f / 255, 0x5f / 255, 0xd6 / 255), tol=0.1)  # the distance line, blue
    rng = np.random.default_rng(3)
    img = _read(report.plot_histogram(rng.gamma(2.0, 0.003, 500), tmp_path / "hist.png", tolerance=0.01))
    assert img.shape[1] >= 0.4 * 8 * 110 and _not_blank(img)
    assert _has_colour(img, (0x4c / 255, 0x72 / 255, 0xb0 / 255), tol=0.06, share=0.01)  # the bars


def test_same_picture_same_bytes(tmp_path):
    """No date or software name in the PNG: the same figure twice is the same file."""
    V, F, values = _grid(4)
    a = report.plot_face_values(V, F, values, tmp_path / "a.png")
    b = report.plot_face_values(V, F, values, tmp_path / "b.png")
    assert a.read_bytes() == b.read_bytes()


def test_html_report_names_its_pictures_and_tables(tmp_path):
    V, F, values = _grid(4)
    report.plot_face_values(V, F, values, tmp_path / "map.png")
    path = report.write_html(tmp_path / "r.html", "A <roof>", [
        ("Planarity", "max rp & more", ["map.png"], {"max rp": 0.0123, "panels": 16}),
        ("Per step", "", [], {"lpc": {"s": 1.5, "MB": 400}, "panelize": {"s": 2.25, "MB": 512}}),
    ])
    text = path.read_text()
    assert text.startswith("<!doctype html>") and text.rstrip().endswith("</html>")
    assert "<h1>A &lt;roof&gt;</h1>" in text and "max rp &amp; more" in text
    assert "<img src='map.png'" in text and (tmp_path / "map.png").is_file()
    assert "<th>s</th><th>MB</th>" in text and "<th>panelize</th>" in text
