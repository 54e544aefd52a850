"""The study's own files: study.csv, study.json, study.png (panels against max distance and
max rp, the Pareto front marked) and study.html, each written atomically."""
from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from pqcad.io_util import write_json, write_text
from pqcad.report import figure, save_png, write_html
from pqcad.study.plan import StudyPlan, StudyRow, exit_code

OUTPUTS = ("study.csv", "study.json", "study.png", "study.html")
COLUMNS = tuple(StudyRow.__dataclass_fields__) + ("reused",)


def pareto(points) -> list:
    """Indices of the points ``(panels, x)`` no other point beats in both (fewer or as many
    panels and less or equal x, one of them strictly), by panel count."""
    order = sorted(range(len(points)), key=lambda i: points[i])
    front, best = [], math.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def plot_study(rows, path) -> Path:
    """Panel count against max distance and against max rp, one marker per job (colour: the
    tolerance, shape: the layout, hollow: target missed), the Pareto front ringed and joined."""
    plt, fig = figure(size=(13, 5.5))
    done = [r for r in rows if not r.failed and r.max_rp is not None and r.max_distance is not None]
    tols = list(dict.fromkeys(r.tolerance for r in rows))
    lays = list(dict.fromkeys(r.layout for r in rows))
    marks, colours = "osD^vP*X", plt.get_cmap("tab10")
    unit = next((r.unit for r in done), "")
    for k, (key, label) in enumerate((("max_distance", f"max distance to the surface ({unit})"),
                                      ("max_rp", "max relative planarity rp (%)"))):
        ax = fig.add_subplot(1, 2, k + 1)
        scale = 100.0 if key == "max_rp" else 1.0
        for r in done:
            c = colours(tols.index(r.tolerance) % 10)
            ax.scatter(getattr(r, key) * scale, r.panels, marker=marks[lays.index(r.layout) % len(marks)], s=46,
                       color=c if r.reached else "none", edgecolors=c, linewidths=1.4, zorder=3)
            ax.annotate(r.panel_size, (getattr(r, key) * scale, r.panels), fontsize=7, xytext=(4, 3),
                        textcoords="offset points")
        front = sorted((done[i] for i in pareto([(r.panels, getattr(r, key)) for r in done])),
                       key=lambda r: getattr(r, key))
        if front:
            ax.step([getattr(r, key) * scale for r in front], [r.panels for r in front], where="post", color="0.3",
                    ls="--", lw=1, zorder=2, label="Pareto front")
            ax.scatter([getattr(r, key) * scale for r in front], [r.panels for r in front], s=160, facecolors="none",
                       edgecolors="black", linewidths=1, zorder=4)
        for t in tols:
            ax.scatter([], [], marker="s", color=colours(tols.index(t) % 10), label=f"tolerance {t}")
        for lay in lays:
            ax.scatter([], [], marker=marks[lays.index(lay) % len(marks)], color="0.4", label=f"layout {lay}")
        ax.set_xlabel(label)
        ax.set_ylabel("panels")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    failed = len(rows) - len(done)
    fig.suptitle(f"design study: {len(done)} job(s)" + (f", {failed} failed (not shown)" if failed else "")
                 + "; hollow: target missed; ringed: the Pareto front (fewest panels for the least value)")
    return save_png(fig, path)


def _csv(rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        d = r.to_dict()
        w.writerow(["" if d[c] is None else f"{d[c]:.9g}" if isinstance(d[c], float) else d[c] for c in COLUMNS])
    return buf.getvalue()


def write_outputs(plan: StudyPlan, rows, where: str, seconds: float) -> list:
    """study.csv, study.json, study.png and study.html into the study folder (each atomic)."""
    out = plan.outdir
    code = exit_code(rows)
    missed = sum(not r.reached and not r.failed for r in rows)
    summary = {"jobs": len(rows), "reached": sum(r.reached for r in rows), "missed": missed,
               "failed": sum(r.failed for r in rows), "ran": sum(r.ran for r in rows),
               "reused": sum(r.reused for r in rows), "exit_code": code, "seconds": round(seconds, 3), "where": where}
    study = {"files": [{"path": p, "sha256": h} for p, h in plan.files],
             "axes": {k: list(dict.fromkeys(getattr(j, k) for j in plan.jobs)) for k in ("panel_size", "tolerance",
                                                                                        "layout")},
             "face": plan.jobs[0].face if plan.jobs else None,
             "options": dict(plan.jobs[0].options) if plan.jobs else {}}
    write_text(out / "study.csv", _csv(rows))
    write_json(out / "study.json", {"study": study, "summary": summary, "rows": [r.to_dict() for r in rows]})
    plot_study(rows, out / "study.png")
    table = {r.job: {"exit": r.exit_code, "status": r.status, "ran": "ran" if r.ran else "reused", "panels": r.panels,
                     "quads split": r.quads_split, "max rp %": None if r.max_rp is None else 100 * r.max_rp,
                     "max distance": r.max_distance, "unit": r.unit, "panel types": r.panel_types,
                     "seconds": r.seconds, "message": r.message} for r in rows}
    text = (f"{summary['jobs']} job(s) {where}: {summary['reached']} reached, {missed} missed, "
            f"{summary['failed']} failed; {summary['ran']} ran, {summary['reused']} reused ({seconds:.1f} s)")
    write_html(out / "study.html", "pqcad design study", [("Summary", text, ["study.png"], None),
                                                          ("Jobs", "", [], table)])
    return [out / n for n in OUTPUTS]
