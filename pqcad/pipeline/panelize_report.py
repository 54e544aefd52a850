"""report.json and report.html of a panelize run (the last thing written into the staging folder).

report.json is the same for the same input and parameters, byte for byte, except its
``timings_s`` field, which holds every time and the per-step peak memory.
"""
from __future__ import annotations

import numpy as np

from pqcad import report as rep
from pqcad.io_util import write_json, write_text
from pqcad.mesh.metrics import face_areas
from pqcad.pipeline.record import collect_timings, rejects_section, summary, versions


LAYOUT_KEYS = ("layout", "ran", "why", "net", "trust", "smoothing", "alignment_deg", "grid_alignment_deg", "conjugacy",
               "grid_conjugacy", "levels", "cells",
               "cell_warning", "compared", "replaced", "patches", "faces_used",
               # the patch layout's: its singular points (position, valence, umbilic), traced
               # lines, graph and the integer counts' band
               "singularities", "separatrices", "traced_lines", "graph_edges", "counts_relaxed",
               "counts_out_of_band", "field_length", "anisotropic")


def _status(run) -> str:
    if not run.planar.reached:
        return "tolerance not reached"
    if not run.panels.check.get("ok", True):
        return "failed"
    return "panels rejected" if run.panels.panels.rejects else "ok"


def _params(run) -> dict:
    p = run.p
    face = list(p.surface.face) if isinstance(p.surface.face, tuple) else p.surface.face
    return {"surface": str(p.surface.path), "face": face, "unit": run.unit, "panel_size": run.panel,
            "tolerance": {"kind": run.kind, "value": run.tol}, "thickness": run.thickness,
            "layout": p.layout if p.topology is None else f"user mesh {p.topology}", "levels": p.levels,
            "method": p.method, "side": p.panel.side, "edges": p.panel.edges, "gap": run.gap, "max_iter": p.max_iter}


def _planarize_section(res) -> dict:
    """Step 4 in report.json; ``returned_iteration``: the iterate the panels are made of (a run
    that missed its target returns its flattest one within the deviation, not its last)."""
    returned = int(res.returned_iteration)
    return {"method": res.method, "converged": bool(res.converged), "reason": res.reason,
            "iterations": int(res.iterations), "seconds": float(res.seconds),
            "returned_iteration": int(res.iterations) if returned < 0 else returned,
            "max_deviation": float(res.max_deviation) if np.isfinite(res.max_deviation) else None,
            "planarity_reached": bool(res.planarity_reached), "deviation_reached": bool(res.deviation_reached),
            "min_edge_ratio": float(res.min_edge_ratio), "min_corner_sine": float(res.min_corner_sine)}


def _scalars(info: dict) -> dict:
    """The entries of a dict that are not per-panel lists (those are in the schedule)."""
    return {k: v for k, v in info.items() if not isinstance(v, (list, tuple, dict))}


def build_report(run, outputs) -> dict:
    """The report of a run (before the manifest), every time moved into ``timings_s``."""
    pl, ps = run.planar, run.panels
    P, res, crude, sk = ps.panels, pl.result, run.layout.crude, run.sketch.sketch
    name = ps.name
    report = {
        "status": _status(run), "params": _params(run), "versions": versions(),
        "timings_s": {**{s.name: s.seconds for s in run.clock.steps}, "total": run.clock.total,
                      "peak_mb": {s.name: round(s.peak_bytes / 1e6, 1) for s in run.clock.steps}},
        "umbilics": [u.to_dict() for u in run.sketch.umbilics],
        "lpc": {"max_lines": len(sk.family("max")), "min_lines": len(sk.family("min")),
                "spacing": run.sketch.spacing, "step": sk.params.get("step"),
                "asymptotic_boundary": None if run.sketch.asymptotic is None else run.sketch.asymptotic.to_dict()},
        "crude": {"n_vertices": int(len(crude.V)), "n_faces": int(len(crude.F)),
                  "layout": {k: v for k, v in (crude.info or {}).items() if k in LAYOUT_KEYS}},
        "subdivided": summary(run.sub.metrics),
        "planarize": {**_planarize_section(res), **({"split": pl.split} if pl.split is not None else {}),
                      **({"recovery": pl.recovery} if pl.recovery else {})},
        "planar": summary(pl.metrics),
        "panels": {"file": name, "count": int(P.count), "faces": int(len(res.F)),
                   "verified": {**ps.check, "path": name}, "step": {**_scalars(ps.step_info), "path": name},
                   "times_s": ps.times, "torsion": P.torsion_summary() if hasattr(P, "torsion_summary") else None},
        "rejects": rejects_section(P, len(res.F)),
        "repetition": P.repetition.summary(P.ids, run.unit) if P.repetition is not None else None,
        "warnings": run.warnings + list(P.warnings),
        "outputs": sorted(set(outputs) | {"report.html", "report.json"}),
    }
    if run.several:
        report["shell"] = shell_section(run)
    if pl.top_down is not None:
        report["bottom_up"] = {"rounds": pl.bottom_up, "final_max_rp": float(pl.rp.max()),
                               "final_max_surface_distance": float(pl.distance.max()), "top_down": pl.top_down}
    collect_timings(report)
    return report


def shell_section(run) -> dict:
    """Several faces: the faces used and left out, the joins and creases, per-face metrics of
    the planar mesh (each face of the mesh counted on the design face it was laid on)."""

    lay, res, s = run.shell, run.planar.result, run.s
    rp = run.planar.rp
    dist = run.planar.distance
    area = face_areas(res.V, res.F)
    per_face = []
    for f, index in enumerate(s.indices):
        sel = np.flatnonzero(lay.panel_face == f)
        if not len(sel):
            continue
        verts = np.unique(res.F[sel][res.F[sel] >= 0])
        per_face.append({"face": index, "panels": int(len(sel)), "panel_area": float(area[sel].sum()),
                         "face_area": float(s.faces[f].area), "max_rp": float(np.nanmax(rp[sel])),
                         "max_surface_distance": float(dist[verts].max()),
                         "crude_cells": lay.counts.get(index)})
    joins = [{k: v for k, v in j.items() if k != "polyline"} for j in lay.joins]
    return {"faces_used": [x["face"] for x in per_face], "left_out": lay.left_out, "joins": joins,
            "creases": [j for j in joins if j["crease"]], "crease_deg": run.p.crease_deg,
            "crease_vertices": run.planar.crease_vertices, "per_face": per_face}


def _sections(run, report) -> list:
    p, pl = run.p, run.planar
    P, res = run.panels.panels, pl.result
    td = pl.top_down
    m_sub, m_pl = run.sub.metrics["metrics"], pl.metrics["metrics"]
    rp_pl, d_pl = pl.rp, pl.distance
    return [
        ("Summary", f"status: {report['status']}; {P.count} panels of about {run.panel:g} {run.unit}"
                    + (f" ({len(P.rejects)} faces rejected: {report['rejects']['summary']}, see rejects.obj)"
                       if P.rejects else "") + f", {p.method} planarisation "
                    f"{'reached' if pl.reached else 'did NOT reach'} {p.tolerance.share.text} in {res.iterations} "
                    "iterations (times: report.json, timings_s)", [], None),
        ("Step 1: lines of principal curvature and topology", f"{len(run.sketch.umbilics)} umbilic(s)", ["lpc.png"], None),
        ("Planarity before and after", "thesis relative planarity rp per panel",
         ["planarity_before.png", "planarity_after.png", "planarity_hist.png"],
         {"max rp": {"subdivided": m_sub["relative_planarity"]["max"], "planar": m_pl["relative_planarity"]["max"]},
          "max distance to surface": {"subdivided": float(run.sub.distance.max()), "planar": float(d_pl.max())}}),
        ("Convergence", res.reason, ["convergence.png"], None),
        ("Bottom-up against top-down", "thesis 5.8: a planar mesh moulded onto the surface" if td else
         "top-down only (run with --layout bottom-up to compare)", [],
         {"bottom-up": {"max rp": float(rp_pl.max()), "max distance": float(d_pl.max())},
          "top-down": {"max rp": td["max_rp"], "max distance": td["max_surface_distance"]}} if td else None),
        _repetition_section(report.get("repetition")),
        ("Outputs", ", ".join(report["outputs"]), [], None),
    ]


def _repetition_section(r) -> tuple:
    """report.html: unique panels and nodes, the largest types, the edge-length spread."""
    if not r:
        return ("Repetition", "not computed", [], None)
    e = r["edge_lengths"]
    text = (f"{r['panel_types']} panel types for {r['panels']} panels (congruent within {r['tolerance']:g} "
            f"{r['unit']} after a rigid motion, mirror images apart); {r['node_types']} node types for {r['nodes']} "
            f"nodes (edge stars within {r['node_angle_deg']:g} deg); edge lengths {e['min']:.4g}-{e['max']:.4g} "
            f"{r['unit']}, {e['distinct']} distinct, spread (std / mean) {100 * e['cv']:.3g} %; the type of each "
            "panel is in schedule.csv and panels.ifc")
    table = {t["type"]: {"panels": t["count"], "example": t["example"]} for t in r["largest_types"]}
    return ("Repetition: panel and node types", text, ["types.png"], table)


def write_report(run, job) -> dict:
    """Write NOT-REACHED.txt (when so), report.html and report.json (with the manifest) into the job."""

    out, pl = run.out, run.planar
    if not pl.reached:
        write_text(out / "NOT-REACHED.txt", f"The planarity target {run.p.tolerance.share.text} was not reached "
                   f"({pl.result.reason}); max rp {pl.metrics['metrics']['relative_planarity']['max']:.4g}. The files "
                   "marked NOT-REACHED hold the best result; panels beyond the tolerance are flagged in the schedule.\n")
    report = build_report(run, [q.name for q in out.iterdir()])
    rep.write_html(out / "report.html", f"pqcad panelize: {run.p.surface.path.name}", _sections(run, report))
    report["manifest"] = job.manifest()  # every output but report.json: name, size, SHA-256
    write_json(out / "report.json", report)
    return report
