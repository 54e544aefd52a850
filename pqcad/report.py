"""Pictures: LPC sketches, planarity colour maps, convergence plots (matplotlib, Agg).

Every function writes a PNG atomically and returns its path. Colours follow the thesis's
Rhino plugin: maximum-curvature lines red, minimum-curvature lines blue.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pqcad.io_util import atomic_file, write_text
from pqcad.mesh import edges, face_lists

FAMILY_COLOURS = {"max": "#d62728", "min": "#1f5fd6"}
UMBILIC_MARKERS = {"lemon": ("o", "#2ca02c"), "star": ("*", "#ff7f0e"), "monstar": ("D", "#9467bd"),
                   "unknown": ("x", "black")}


def figure(ncols=2, size=(13, 6)):
    """``(pyplot, a new figure of size inches)`` on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt, plt.figure(figsize=size)


_figure = figure  # the name inside the package


def save_png(fig, path, protect=()) -> Path:
    """Save a figure atomically (:func:`pqcad.io_util.atomic_file`), without a date in it."""
    import matplotlib.pyplot as plt


    path = Path(path)
    try:
        with atomic_file(path, protect, suffix=".png") as tmp:
            fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight", metadata={"Software": None})
    finally:
        plt.close(fig)
    return path


def _segments(ax, S, **kw) -> None:
    """Draw the segments ``S (k, 2, 2)`` as one collection (a plot call per edge costs a
    second on a thousand edges)."""
    from matplotlib.collections import LineCollection

    if len(S):  # zorder of lines: drawn in the order added, as the plot calls were
        ax.add_collection(LineCollection(np.asarray(S, float), **{"zorder": 2, **kw}))
        ax.autoscale_view()


def _view_segments(S3) -> np.ndarray:
    """``(k, 2, 2)`` the axonometric view (:func:`_view_axes`) of the 3D segments ``S3 (k, 2, 3)``."""
    x, y = _view_axes(np.asarray(S3, float).reshape(-1, 3))
    return np.stack([x, y], axis=1).reshape(-1, 2, 2)


def _view_axes(P):
    """An axonometric 2D projection of 3D points (looking from above, tilted)."""
    az, el = np.radians(-60.0), np.radians(35.0)
    x = P[:, 0] * np.cos(az) - P[:, 1] * np.sin(az)
    y = (P[:, 0] * np.sin(az) + P[:, 1] * np.cos(az)) * np.sin(el) + P[:, 2] * np.cos(el)
    return x, y


#: the patch layout's singular points by valence: (marker, colour)
SINGULAR_MARKERS = {3: ("^", "tab:blue"), 5: ("p", "tab:red")}


def _singular_points(ax_uv, ax_3d, singular) -> None:
    """The patch layout's singular points (dicts with ``uv``, ``position``, ``valence``) on both views."""
    seen = set()
    for x in singular or ():
        v = int(x["valence"])
        marker, col = SINGULAR_MARKERS.get(v, ("*", "tab:purple"))
        label = f"valence {v}" if v not in seen else None
        seen.add(v)
        ax_uv.plot(*x["uv"], marker=marker, color=col, ms=8, ls="", mec="black", label=label)
        px, py = _view_axes(np.asarray(x["position"], float).reshape(1, 3))
        ax_3d.plot(px, py, marker=marker, color=col, ms=8, ls="", mec="black")


def plot_sketch(sketch, surface, path, mesh=None, title=None, singular=None, patches=None,
                asymptotic=None) -> Path:
    """The LPC sketch in the parameter domain (left) and in 3D (right), umbilics by type.

    Parameters
    ----------
    sketch : pqcad.sketch.lpc.Sketch
    surface : Surface (for the trim loops and boundary)
    path : output PNG
    mesh : (V, F) or (V, F, uv), optional, a topology mesh drawn on top (dark grey edges;
        in the parameter view too when its uv are given)
    singular : optional, the patch layout's singular points (``crude.info["singularities"]``),
        drawn by valence (3: triangles, 5: pentagons)
    patches : optional, the patch layout's graph (``crude.info["graph_uv"]``: ``(k, 2)``
        polylines, the separatrices and boundary pieces bounding its patches), drawn over the
        mesh in magenta
    asymptotic : optional, the boundary stretches along asymptotic directions
        (:class:`pqcad.sketch.asymptotic.AsymptoticBoundary`), drawn thick in orange
    """
    plt, fig = _figure()
    ax_uv = fig.add_subplot(1, 2, 1)
    ax_3d = fig.add_subplot(1, 2, 2)
    for loop_uv, loop_3d in zip(surface.uv_loops, surface.boundary_loops):
        cl = np.vstack([loop_uv, loop_uv[:1]])
        ax_uv.plot(cl[:, 0], cl[:, 1], color="0.3", lw=1.0)
        x, y = _view_axes(np.vstack([loop_3d, loop_3d[:1]]))
        ax_3d.plot(x, y, color="0.3", lw=1.0)
    for ln in sketch.lines:
        col = FAMILY_COLOURS[ln.family]
        ax_uv.plot(ln.uv[:, 0], ln.uv[:, 1], color=col, lw=0.7)
        x, y = _view_axes(ln.points)
        ax_3d.plot(x, y, color=col, lw=0.7)
    if mesh is not None:
        V, F = mesh[0], mesh[1]
        uvm = mesh[2] if len(mesh) > 2 else None
        E = edges(F)
        _segments(ax_3d, _view_segments(V[E]), colors="0.25", linewidths=1.3)
        if uvm is not None:
            _segments(ax_uv, np.asarray(uvm)[E], colors="0.25", linewidths=1.3)
    seen = set()
    for u in sketch.umbilics:
        kind = getattr(u, "kind", "unknown")
        marker, col = UMBILIC_MARKERS.get(kind, UMBILIC_MARKERS["unknown"])
        label = kind if kind not in seen else None
        seen.add(kind)
        uv = np.asarray(u.uv)
        ax_uv.plot(uv[0], uv[1], marker=marker, color=col, ms=10, ls="", label=label, mec="black")
        x, y = _view_axes(np.asarray(u.point).reshape(1, 3))
        ax_3d.plot(x, y, marker=marker, color=col, ms=10, ls="", mec="black")
    for uv in patches or ():
        uv = np.asarray(uv, float)
        ax_uv.plot(uv[:, 0], uv[:, 1], color="m", lw=2.0)
        x, y = _view_axes(surface.evaluate(uv, 0)["S"])
        ax_3d.plot(x, y, color="m", lw=2.0)
    if patches:
        ax_uv.plot([], [], color="m", lw=2.0, label="patch sides")
    _asymptotic_stretches(ax_uv, ax_3d, asymptotic)
    _singular_points(ax_uv, ax_3d, singular)
    _family_legend(ax_uv, sketch)
    ax_uv.set_title("parameter domain (u, v)")
    ax_uv.set_xlabel("u")
    ax_uv.set_ylabel("v")
    ax_3d.set_title(f"3D view ({surface.unit})")
    ax_3d.set_aspect("equal")
    ax_3d.axis("off")
    fig.suptitle(title or f"LPC sketch: {surface.name}")
    return save_png(fig, path)


def _asymptotic_stretches(ax_uv, ax_3d, asym) -> None:
    """The boundary segments along asymptotic directions, thick and orange, in both views."""
    if asym is None or not len(asym.segments):
        return
    kw = dict(colors="darkorange", linewidths=3.5, capstyle="butt")
    _segments(ax_uv, asym.segments_uv, **kw)
    _segments(ax_3d, _view_segments(asym.segments), **kw)
    ax_uv.plot([], [], color="darkorange", lw=3.5, label=f"asymptotic boundary ({100 * asym.share:.0f} %)")


def _family_legend(ax, sketch) -> None:
    """The legend: both families with their line counts (and the labelled umbilics)."""
    ax.plot([], [], color=FAMILY_COLOURS["max"], label=f"max LPC ({len(sketch.family('max'))})")
    ax.plot([], [], color=FAMILY_COLOURS["min"], label=f"min LPC ({len(sketch.family('min'))})")
    ax.legend(loc="upper right", fontsize=8, framealpha=0.9)


def plot_sketch_3d(sketch, path, mesh=None, boundary=(), title=None, asymptotic=None) -> Path:
    """The LPC sketch of several faces in the axonometric view: lines by family, umbilics by
    type, the crude mesh (``(V, F)``), the outline polylines ``boundary`` in grey and the
    stretches of it along asymptotic directions (``asymptotic``, as :func:`plot_sketch`)."""
    plt, fig = _figure()
    ax = fig.add_subplot(1, 1, 1)
    for P in boundary:
        x, y = _view_axes(np.asarray(P))
        ax.plot(x, y, color="0.3", lw=1.0)
    if mesh is not None:
        _segments(ax, _view_segments(np.asarray(mesh[0])[edges(mesh[1])]), colors="0.25", linewidths=1.1)
    for ln in sketch.lines:
        x, y = _view_axes(ln.points)
        ax.plot(x, y, color=FAMILY_COLOURS[ln.family], lw=0.7)
    for u in sketch.umbilics:
        marker, col = UMBILIC_MARKERS.get(getattr(u, "kind", "unknown"), UMBILIC_MARKERS["unknown"])
        x, y = _view_axes(np.asarray(u.point).reshape(1, 3))
        ax.plot(x, y, marker=marker, color=col, ms=10, ls="", mec="black")
    if asymptotic is not None and len(asymptotic.segments):
        _segments(ax, _view_segments(asymptotic.segments), colors="darkorange", linewidths=3.5, capstyle="butt")
        ax.plot([], [], color="darkorange", lw=3.5, label=f"asymptotic boundary ({100 * asymptotic.share:.0f} %)")
    _family_legend(ax, sketch)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(f"3D view ({sketch.unit})")
    fig.suptitle(title or "LPC sketch")
    return save_png(fig, path)


def plot_face_values(V, F, values, path, title="", label="", vmax=None, cmap="RdYlGn_r") -> Path:
    """A colour map of one value per face on the mesh, in the axonometric view."""
    from matplotlib.collections import PolyCollection


    plt, fig = _figure(size=(11, 6))
    ax = fig.add_subplot(1, 1, 1)
    polys = []
    depth = []
    for f in face_lists(F):
        x, y = _view_axes(V[f])
        polys.append(np.column_stack([x, y]))
        depth.append(V[f, 2].mean())
    order = np.argsort(depth)
    vals = np.asarray(values, float)
    pc = PolyCollection([polys[i] for i in order], array=vals[order], cmap=cmap, edgecolors="0.2",
                        linewidths=0.2)
    pc.set_clim(0, vmax if vmax is not None else max(float(np.nanmax(vals)), 1e-300))
    ax.add_collection(pc)
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.axis("off")
    fig.colorbar(pc, ax=ax, label=label, shrink=0.7)
    ax.set_title(title)
    return save_png(fig, path)


def plot_convergence(history: dict, path, tolerance=None, title="convergence") -> Path:
    """Max planarity (log scale) and, when known, max distance to the surface per iteration.

    Parameters
    ----------
    history : dict with ``"planarity"`` (list per iteration) and optionally
        ``"surface_distance"``, ``"label"``
    """
    plt, fig = _figure(size=(9, 5))
    ax = fig.add_subplot(1, 1, 1)
    y = np.asarray(history.get("planarity", []), float)
    ax.semilogy(np.arange(1, len(y) + 1), np.maximum(y, 1e-16), color="#d62728",
                label=history.get("label", "max planarity"))
    if tolerance is not None:
        ax.axhline(tolerance, color="0.4", ls="--", lw=1, label=f"target {tolerance:.3g}")
    ax.set_xlabel("iteration")
    ax.set_ylabel("max planarity")
    d = history.get("surface_distance")
    if d is not None and len(d):
        ax2 = ax.twinx()
        ax2.plot(np.arange(1, len(d) + 1), d, color="#1f5fd6", label="max distance to surface")
        ax2.set_ylabel("max distance to the design surface")
        ax2.legend(loc="upper center", fontsize=8)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title)
    return save_png(fig, path)


def plot_histogram(values, path, tolerance=None, title="panel planarity", label="relative planarity") -> Path:
    """Histogram of one value per panel, with the tolerance marked."""
    plt, fig = _figure(size=(8, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    ax.hist(v, bins=40, color="#4c72b0", edgecolor="white")
    if tolerance is not None:
        ax.axvline(tolerance, color="#d62728", ls="--", label=f"tolerance {tolerance:.3g}")
        ax.legend()
    ax.set_xlabel(label)
    ax.set_ylabel("panels")
    ax.set_title(title)
    return save_png(fig, path)


def plot_type_sizes(sizes, path, title="panel types", top: int = 40) -> Path:
    """Bar chart of how many panels each type has, largest first (at most ``top`` bars)."""
    plt, fig = _figure(size=(8, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    v = np.sort(np.asarray(sizes, int))[::-1][:top]
    ax.bar(np.arange(1, len(v) + 1), v, color="#4c72b0", edgecolor="white")
    ax.set_xlabel(f"type (largest first{', the first ' + str(top) if len(sizes) > top else ''})")
    ax.set_ylabel("panels")
    ax.set_title(title)
    return save_png(fig, path)


def write_html(path, title: str, sections: list) -> Path:
    """A self-contained HTML report: sections of (heading, text, [png file names], table dict)."""
    import html


    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
             "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto}img{max-width:100%}"
             "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}"
             "th{background:#eee}</style></head><body>", f"<h1>{html.escape(title)}</h1>"]
    for heading, text, images, table in sections:
        parts.append(f"<h2>{html.escape(heading)}</h2>")
        if text:
            parts.append(f"<p>{html.escape(text)}</p>")
        if table:
            cols = list(next(iter(table.values())).keys()) if isinstance(next(iter(table.values())), dict) else None
            parts.append("<table>")
            if cols:
                parts.append("<tr><th></th>" + "".join(f"<th>{html.escape(str(c))}</th>" for c in cols) + "</tr>")
                for k, row in table.items():
                    parts.append(f"<tr><th>{html.escape(str(k))}</th>" + "".join(
                        f"<td>{_fmt_cell(row.get(c))}</td>" for c in cols) + "</tr>")
            else:
                for k, v in table.items():
                    parts.append(f"<tr><th>{html.escape(str(k))}</th><td>{_fmt_cell(v)}</td></tr>")
            parts.append("</table>")
        for img in images or []:
            parts.append(f"<p><img src='{html.escape(str(img))}' alt='{html.escape(str(img))}'></p>")
    parts.append("</body></html>")
    return write_text(path, "\n".join(parts))


def _fmt_cell(v):
    import html

    if isinstance(v, float):
        return f"{v:.4g}"
    return html.escape("" if v is None else str(v))
