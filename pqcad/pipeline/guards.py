"""Guards before any work: jobs out of proportion, parameters out of proportion with the surface."""
from __future__ import annotations

import numpy as np

from pqcad.errors import InputError

MAX_PANELS = 200_000  # a job estimated beyond this many panels or faces needs force=True (--force)
BYTES_PER_FACE = 3300  # measured: 328k faces took about 1 GB in step 3
MAX_RELATIVE_TOLERANCE = 0.20



def estimate_job(surface, panel, levels, crude_F=None) -> dict:
    """The size of a panelize job before any step, from the surface and the parameters.

    Panels: area / panel_size^2. Faces after subdivision: the crude grid (iso-line lengths
    / crude edge, at least 1 x 1), or the faces of the user's crude mesh ``crude_F`` (a
    k-gon makes k quads at the first level), times ``4**levels``. Memory:
    :data:`BYTES_PER_FACE` per face.

    Returns
    -------
    dict: panels, crude_faces, faces, memory_bytes, area
    """
    from pqcad.topology import _iso_length, crude_edge_length

    area = float(surface.area)
    panels = area / (panel * panel)
    if crude_F is not None:
        from pqcad.mesh import face_sizes

        crude = float(len(crude_F))
        first = float(face_sizes(crude_F).sum())
        faces = crude if levels == 0 else first * 4.0 ** (int(levels) - 1)
    else:
        edge = crude_edge_length(panel, levels)
        crude = 0.0
        for face in getattr(surface, "faces", [surface]):  # a shell: face by face
            with np.errstate(over="ignore"):
                crude += max(1.0, round(_iso_length(face, 0) / edge)) * max(1.0, round(_iso_length(face, 1) / edge))
        faces = crude * 4.0 ** int(levels)
    return {"panels": float(panels), "crude_faces": crude, "faces": float(faces),
            "memory_bytes": float(max(faces, panels) * BYTES_PER_FACE), "area": area}


def describe_estimate(est, unit) -> str:
    """One line: ``about 9.6e+09 panels (area 9600 m^2), 9.6e+09 faces after subdivision, ~32 TB``."""
    def num(x):
        return f"{x:,.0f}" if x < 1e7 else f"{x:.3g}"

    mem = est["memory_bytes"]
    mtxt = next(f"{mem / f:.3g} {u}" for f, u in ((1e12, "TB"), (1e9, "GB"), (1e6, "MB"), (1, "B")) if mem >= f or u == "B")
    crude = f" ({num(est['crude_faces'])} crude)" if est.get("crude_faces") else ""
    return (f"about {num(est['panels'])} panels (area {est['area']:.4g} {unit}^2), {num(est['faces'])} faces after "
            f"subdivision{crude}, ~{mtxt} of memory")


def check_proportions(surface, panel, thickness, kind, tol) -> list:
    """Refuse parameters out of proportion with the surface (exit 2, one line each).

    Refused: a panel size above the surface size (bounding-box diagonal), a relative
    tolerance above 20 % or an absolute one above 20 % of the panel. A thickness above the
    panel size is only warned about (the default 24 mm on a small part in mm); the
    warnings are returned.
    """
    u = surface.unit
    warnings = []
    if panel > surface.size:
        raise InputError(f"--panel-size {panel:g} {u} is larger than the surface ({surface.size:.4g} {u} "
                         f"across): at most one panel would fit")
    if thickness > panel:
        warnings.append(f"the thickness {thickness:g} {u} is larger than a panel ({panel:g} {u}): "
                        f"check --thickness and its unit")
    if kind == "relative" and tol > MAX_RELATIVE_TOLERANCE:
        raise InputError(f"--tolerance {100 * tol:g}% is above {100 * MAX_RELATIVE_TOLERANCE:g}%: "
                         f"such panels are not planar (did you mean {tol:g}%?)")
    if kind == "absolute" and tol > MAX_RELATIVE_TOLERANCE * panel:
        raise InputError(f"--tolerance {tol:g} {u} is above 20% of the panel size {panel:g} {u}")
    return warnings


def check_sheet(sheet, panel: float, unit: str) -> None:
    """Refuse, before any work, a ``--sheet`` whose shorter side is below the panel size
    (``sheet``: two :class:`pqcad.units.Length` or None): no panel of the job would fit on it.
    (The exact check, every part against the sheet, runs where the flat patterns are nested.)"""
    if not sheet:
        return
    w, h = (x.to(unit) for x in sheet)
    if min(w, h) < panel:
        raise InputError(f"--sheet {sheet[0].text} x {sheet[1].text} is smaller than a panel ({panel:g} {unit}): "
                         f"no panel would fit on it")


def check_job_size(est, unit, force, path) -> None:
    """Refuse a job estimated beyond :data:`MAX_PANELS` panels or faces unless ``force``."""
    if not force and max(est["panels"], est["faces"]) > MAX_PANELS:
        raise InputError(f"job out of proportion: {describe_estimate(est, unit)}; the limit is "
                         f"{MAX_PANELS:,} panels: raise --panel-size, lower --levels, or pass --force", path)


def check_subdivision_size(F, levels, force, path) -> None:
    """Refuse a subdivision whose face count (k quads per k-gon, then x4 a level) is out of proportion."""
    from pqcad.mesh import face_sizes

    faces = float(len(F)) if levels == 0 else float(face_sizes(F).sum()) * 4.0 ** (levels - 1)
    if faces > MAX_PANELS and not force:
        est = {"panels": faces, "faces": faces, "crude_faces": float(len(F)), "area": float("nan"),
               "memory_bytes": faces * BYTES_PER_FACE}
        text = describe_estimate(est, "").split("), ", 1)[1]
        raise InputError(f"job out of proportion: {len(F)} faces x 4^{levels} levels = {text}; the limit is "
                         f"{MAX_PANELS:,} faces: lower --levels or pass --force", path)
