"""The built-in outputs of the panels job (:mod:`pqcad.fabricate.writers`): flat patterns (DXF),
the schedule (CSV and JSON) and the panels for BIM (IFC4). Each format's library is loaded
when it writes."""
from __future__ import annotations

import time

import numpy as np

from pqcad.fabricate.flat import write_dxf
from pqcad.fabricate.panels import write_schedule
from pqcad.fabricate.writers import WriteContext, Writer, register_writer
from pqcad.units import METRES_PER_UNIT

#: plates whose volume the job checks with IfcOpenShell's geometry engine (as the STEP's 256)
IFC_SAMPLE = 256


def default_sheet(P, unit):
    """A standard 3.21 x 6 m glass sheet (metres, what ``nest()`` takes), larger when a panel needs it.

    Sized by the largest panel's diameter (its longest corner-to-corner distance): the
    nesting turns each panel to its own orientation, whose bounding box can be longer than
    the panel's extent along the pattern's axes (a long panel lying diagonally), never
    longer than its diameter."""
    m = METRES_PER_UNIT[unit]
    O2 = P.coords2d("outline")
    big = max(float(np.max(np.linalg.norm(Q[:, None] - Q[None], axis=2)))
              for Q in (O2[i, :int(P.sizes[i])] for i in range(P.count)))
    side = 1.05 * big + 0.05 / m
    return (max(3.21 / m, side) * m, max(6.0 / m, side) * m)


def write_flat(ctx: WriteContext, path) -> None:
    """flat.dxf: every panel's cutting pattern, nested on sheets (the option's or the default)."""
    P, opt = ctx.panels, ctx.options
    sheet = opt.sheet if opt.sheet is not None else default_sheet(P, ctx.unit)
    write_dxf(path, P, ctx.unit, sheet=sheet, types=P.repetition.names)


def _schedule(csv_path, json_path):
    def write(ctx: WriteContext, path) -> None:
        write_schedule(path if csv_path else None, path if json_path else None, ctx.panels, ctx.unit,
                       density=ctx.options.density)
    return write


def write_bim(ctx: WriteContext, path) -> dict:
    """panels.ifc, read back with IfcOpenShell: plates and ids, unit, every sampled volume from
    its geometry engine (the schema validation, a second per thousand panels, is the tests')."""
    from pqcad.fabricate.ifc import verify_ifc, write_ifc  # IfcOpenShell, loaded when an IFC is written

    P = ctx.panels
    t = time.perf_counter()
    info = write_ifc(path, P, ctx.unit, types=P.repetition.names, members=ctx.options.members)
    ctx.times["ifc_write"] = time.perf_counter() - t
    t = time.perf_counter()
    check = verify_ifc(path, P, ctx.unit, schema=False, sample=IFC_SAMPLE)
    ctx.times["ifc_verify"] = time.perf_counter() - t
    return {**check, "bytes": info["bytes"]}


register_writer(Writer("dxf", "flat.dxf", "FLAT.dxf", "flat cutting patterns nested on sheets", write_flat,
                       first=True))
register_writer(Writer("schedule", "schedule.csv", "PANELS.csv", "the panel schedule (CSV)",
                       _schedule(True, False)))
register_writer(Writer("json", "schedule.json", "PANELS.json", "the schedule as JSON", _schedule(False, True)))
register_writer(Writer("ifc", "{stem}.ifc", "PANELS.ifc", "the panels for BIM: IFC4, one IfcPlate per panel",
                       write_bim))
