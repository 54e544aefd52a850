#!/usr/bin/env python
"""Planarisation benchmark (issues 5, 15, 32): pqcad fast, DR, ShapeUp and peers side by side.

pqcad fast, the thesis's DR and the ShapeUp baseline against libigl, ShapeOp and a plain
ShapeUp loop (the reference of issue 32).

Table 1 (scale, the default): noisy hyperbolic-paraboloid grids of about 1,000, 10,000
and 100,000 quads (1 m edges, z = x^2/4k - y^2/6k over a k x k grid, 2 cm of normal noise,
the same arrays for every solver; the mesh corners fixed as the pqcad entry does by
default). Each cell is one run of the solver to that diagonal planarity (the libigl /
Evolute measure, :func:`pqcad.mesh.metrics.diagonal_planarity`), timed from the call to
its return (set-up included, imports warmed): seconds and iterations, ``-`` where the
looser target was not reached or the run was stopped at the time budget (``>Ns``). Each
result is checked independently with the metric. DR and ShapeUp run with
``continuity=False`` (no continuity log columns: the fastest they run).

The peers (issue 32, item 6), on the same arrays and with the same fixed corners:

* libigl ``igl.planarize_quad_mesh`` (cannot be stopped: a cell whose estimate is over the
  budget is skipped);
* ShapeOp through ``compas_shapeop``: a plane constraint on every quad (weight 1), a
  closeness constraint to the start on every vertex (weight :data:`W_CLOSE`) and a strong
  one (:data:`W_FIX`) on the 4 corners, solved in chunks of iterations until the target
  or the budget. The native ``compas_shapeop._shapeop.SolverWrapper`` is used (the
  ``compas_shapeop.Solver`` wrapper only adds an import of ``compas``, and copies);
* "ShapeUp ref": a plain ShapeUp local/global loop written here (Bouaziz et al. 2012):
  local step, each quad's corners projected onto its best-fit plane; global step, least
  squares of the centred projections plus closeness :data:`W_CLOSE` to the start, the
  corners eliminated, the sparse matrix factorised once (``splu``), one back-substitution
  per iteration. The same energy as the ShapeOp entry.

Every cell is checked independently beside its time: max diagonal planarity, closeness
(max distance of a vertex to the START positions, in edges: the edges are 1 m), the
shortest-edge ratio (min over edges of final / start length) and the number of folded
quads (:func:`fold_count`). A solver that is not installed is listed once and skipped.

    python scripts/bench_planarize.py [--sizes 1000,10000,100000] [--budget 120] [--thesis] [--command]

``--thesis`` adds table 2 (the earlier benchmark): the thesis's five basic tests (section
5.3) and the wave roof with the surface, all three pqcad methods, with max rp, max
diagonal planarity, max distance to the surface and max displacement.

``--command`` adds table 3: wall seconds of ``python -m pqcad.cli planarize`` (methods fast,
dr, shapeup; ``--tolerance 1%``) on the largest grid of ``--sizes`` written as OBJ (no
surface) and on a 768-quad wavy roof (72 m x 24 m, waves along x and a dome) with its
surface (``--max-deviation 1m``), built with the CLI's topology and subdivide commands in a
temporary directory: exit code, seconds, and the final max rp and max distance to the
surface read back from the written OBJ. The roof's commands run twice: the surface read by
the kernel (``PQCAD_CACHE=off``) and from the surface cache (``pqcad.pipeline.surface_cache``,
warmed by the commands that built the mesh); the subdivide command is timed the same way.
Run it with bytecode caching on (not ``PYTHONDONTWRITEBYTECODE``), as an installed pqcad runs.
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_kernel import machine  # noqa: E402

from pqcad.mesh import corner_vertices, metrics  # noqa: E402
from pqcad.planarize import planarize  # noqa: E402

TOLERANCES = (1e-2, 1e-3, 1e-4)
#: weight of the closeness to the start (ShapeOp and the ShapeUp reference; planes weigh 1). It
#: sets a floor: at 1e-3 both stall at a max diagonal planarity of 2.2e-4 on the 1k grid
W_CLOSE = 1e-4
#: weight of the closeness constraints that hold ShapeOp's corners
W_FIX = 1e5
#: the solvers: key, label, pip name (for "not installed")
SOLVERS = (("fast", "pqcad fast", None), ("dr", "pqcad DR", None), ("shapeup", "pqcad ShapeUp", None),
           ("libigl", "libigl", "libigl"), ("shapeop", "ShapeOp", "compas_shapeop"),
           ("ref", "ShapeUp ref", None))


def hypar_grid(n_faces, seed=0):
    """A hyperbolic-paraboloid grid of about ``n_faces`` quads (1 m edges, grid along the
    principal directions) with 2 cm of noise in z."""
    k = int(round(np.sqrt(n_faces)))
    x, y = np.meshgrid(np.arange(k + 1, dtype=float), np.arange(k + 1, dtype=float), indexing="ij")
    z = (x - k / 2) ** 2 / (4 * k) - (y - k / 2) ** 2 / (6 * k)
    V = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    V[:, 2] += 0.02 * np.random.default_rng(seed).standard_normal(len(V))
    idx = np.arange((k + 1) ** 2).reshape(k + 1, k + 1)
    F = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    return V, F


def noisy_grid(n_faces, seed=0):
    """A paraboloid grid of about n_faces quads (1 m edges) with 2 cm of normal noise."""
    k = int(round(np.sqrt(n_faces)))
    x, y = np.meshgrid(np.arange(k + 1, dtype=float), np.arange(k + 1, dtype=float), indexing="ij")
    z = (x - k / 2) ** 2 / (4 * k) + (y - k / 2) ** 2 / (6 * k)
    V = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    V[:, 2] += 0.02 * np.random.default_rng(seed).standard_normal(len(V))
    idx = np.arange((k + 1) ** 2).reshape(k + 1, k + 1)
    F = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    return V, F


# ----------------------------------------------------------------------------- solvers
def _pqcad(method, **extra):
    def run(V, F, tol, budget):
        t0 = time.perf_counter()

        def progress(_it):  # the time budget
            return time.perf_counter() - t0 < budget

        res = planarize(V, F, tol, kind="diagonal", method=method, progress=progress,
                        max_iter=None if method == "fast" else 1_000_000, **extra)
        return res.V, res.iterations
    return run


def _libigl():
    try:
        import igl
    except ImportError:
        return None

    def run(V, F, tol, budget):
        # planarize_quad_mesh stops when the max planarity (same measure) is below threshold
        return igl.planarize_quad_mesh(V, F.astype(np.int64), 100_000, tol), None
    return run


def _chunked(step, F, tol, budget, t0):
    """Run ``step(k) -> V`` (k more iterations) in chunks until the max diagonal planarity is
    ``<= tol`` or ``budget`` seconds since ``t0`` ran out; a chunk is about 0.25 s of
    iterations (the check is cheap beside it). Returns ``(V, iterations)``."""
    its, chunk = 0, 5
    while True:
        t = time.perf_counter()
        W = step(chunk)
        its += chunk
        now = time.perf_counter()
        if float(np.max(metrics.diagonal_planarity(W, F)[0])) <= tol or now - t0 >= budget:
            return W, its
        per_it = (now - t) / chunk
        left = budget - (now - t0)
        chunk = int(max(1, min(2 * chunk, 0.25 / max(per_it, 1e-9), left / max(per_it, 1e-9) + 1)))


def _shapeop():
    try:
        from compas_shapeop._shapeop import SolverWrapper
    except ImportError:
        return None

    def run(V, F, tol, budget):
        t0 = time.perf_counter()
        s = SolverWrapper()
        s.set_points(np.asfortranarray(V.T))  # (3, n), the layout ShapeOp keeps
        for f in F.tolist():
            s.add_plane_constraint(f, 1.0)
        for i in range(len(V)):  # closeness to the start positions, weak
            s.add_closeness_constraint(i, W_CLOSE)
        for i in corner_vertices(V, F).tolist():  # the corners held, as ShapeOp users fix points
            s.add_closeness_constraint(int(i), W_FIX)
        if not s.initialize(False, 1.0, 1.0, 1.0):  # static solve: factorises the global matrix
            raise RuntimeError("ShapeOp failed to initialise")

        def step(k):
            s.solve(k)
            return np.array(s.get_points().T)
        return _chunked(step, F, tol, budget, t0)
    return run


class ShapeUpRef:
    """A plain ShapeUp local/global loop (planes + weak closeness to the start, corners fixed).

    Energy ``sum_f |C (x_f - p_f)|^2 + w |x - x0|^2`` with ``C = I - 1/4`` (centring, the
    ShapeOp plane constraint), ``p_f`` the projection of quad f onto its best-fit plane. The
    normal matrix ``sum_f S_f^T C S_f + w I`` restricted to the free vertices is factorised
    once; an iteration is one local step (all quads at once) and one back-substitution.
    """

    def __init__(self, V, F, w=W_CLOSE):
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        n, q = len(V), len(F)
        self.V0, self.F, self.w = V.copy(), F, w
        rows = np.repeat(F, 4, axis=1).ravel()  # vertex of corner a, paired with each corner b
        cols = np.tile(F, (1, 4)).ravel()
        C = np.eye(4) - 0.25
        L = sp.csc_matrix((np.tile(C.ravel(), q), (rows, cols)), shape=(n, n)) + w * sp.identity(n, format="csc")
        fixed = np.zeros(n, bool)
        fixed[corner_vertices(V, F)] = True
        self.free = np.flatnonzero(~fixed)
        self.fixed = np.flatnonzero(fixed)
        L = L.tocsr()
        self.L_fc = L[self.free][:, self.fixed]
        self.lu = splu(L[self.free][:, self.free].tocsc())
        # scatter of the (4q, 3) centred projections to the vertices
        self.S = sp.csr_matrix((np.ones(4 * q), (F.ravel(), np.arange(4 * q))), shape=(n, 4 * q))
        self.const = w * V[self.free] - self.L_fc @ V[self.fixed]
        self.X = V.copy()

    def step(self, k):
        for _ in range(k):
            P = self.X[self.F]
            Pc = P - P.mean(axis=1, keepdims=True)
            cov = np.einsum("qki,qkj->qij", Pc, Pc)
            nrm = np.linalg.eigh(cov)[1][:, :, 0]  # smallest eigenvalue: the best-fit normal
            R = Pc - np.einsum("qk,qi->qki", np.einsum("qki,qi->qk", Pc, nrm), nrm)
            b = (self.S @ R.reshape(-1, 3))[self.free] + self.const
            self.X[self.free] = self.lu.solve(b)
        return self.X


def _shapeup_ref(V, F, tol, budget):
    t0 = time.perf_counter()
    ref = ShapeUpRef(V, F)
    return _chunked(ref.step, F, tol, budget, t0)


def solvers(names=None):
    """``(key, label, run)`` of the solvers to compare (``run`` None: not installed); ``names``
    a subset of the keys of :data:`SOLVERS`."""
    runs = {"fast": _pqcad("fast"), "dr": _pqcad("dr", continuity=False),
            "shapeup": _pqcad("shapeup", continuity=False), "libigl": _libigl(), "shapeop": _shapeop(),
            "ref": _shapeup_ref}
    return [(key, label, runs[key]) for key, label, _ in SOLVERS if names is None or key in names]


def not_installed(names=None):
    """One line per solver asked for whose package is missing."""
    pip = {key: name for key, _, name in SOLVERS}
    return [f"{label}: not installed (pip install {pip[key]})" for key, label, run in solvers(names) if run is None]


# ----------------------------------------------------------------------------- checks
def fold_count(V0, V, F):
    """Quads that folded: a corner whose turn ``(p_k - p_{k-1}) x (p_{k+1} - p_k)`` points against
    the quad's normal (the cross product of its diagonals), i.e. a corner sine below 0, or a
    normal that turned over against the start's."""
    P, P0 = V[F], V0[F]
    e_in = P - np.roll(P, 1, axis=1)
    e_out = np.roll(P, -1, axis=1) - P
    nrm = np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1])
    nrm0 = np.cross(P0[:, 2] - P0[:, 0], P0[:, 3] - P0[:, 1])
    turn = np.einsum("qki,qi->qk", np.cross(e_in, e_out), nrm)
    flipped = np.einsum("qi,qi->q", nrm, nrm0) <= 0
    return int(np.count_nonzero((turn <= 0).any(axis=1) | flipped))


def check(V0, V, F):
    """Independent checks of a result: (max diagonal planarity, closeness to the start in
    edges, shortest-edge ratio, folded quads)."""
    dp = float(np.max(metrics.diagonal_planarity(V, F)[0]))
    close = float(np.linalg.norm(V - V0, axis=1).max()) / float(np.mean(metrics.edge_lengths(V0, F)))
    ratio = float(np.min(metrics.edge_lengths(V, F) / metrics.edge_lengths(V0, F)))
    return dp, close, ratio, fold_count(V0, V, F)


def scale_table(sizes, budget, names=None):
    V, F = hypar_grid(100)
    for _, _, run in solvers(names):  # warm the imports
        if run is not None:
            run(V, F, 1e-2, budget)
    rows = []
    last = {}  # libigl cannot be stopped: (quads, seconds) of its cells at the earlier sizes
    for n in sizes:
        V, F = hypar_grid(n)
        start = float(np.max(metrics.diagonal_planarity(V, F)[0]))
        for key, name, run in solvers(names):
            if run is not None:
                rows.append((len(F), start, name, _cells(key, name, run, V, F, budget, last)))
    return rows


def _cells(key, name, run, V, F, budget, last):
    """One solver's cells at the targets: ``(seconds, iterations, reached, checks)`` or None
    (not run: the looser target was not reached)."""
    cells = []
    for i, tol in enumerate(TOLERANCES):
        if cells and (cells[-1] is None or not cells[-1][2]):
            cells.append(None)
            continue
        if key == "libigl" and _too_long(last.get(i, []), cells, len(F), budget):
            cells.append((budget, None, False, None))
            continue
        t = time.perf_counter()
        W, its = run(V.copy(), F, tol, budget)
        sec = time.perf_counter() - t
        chk = check(V, np.asarray(W, float), F)
        cells.append((sec, its, chk[0] <= tol, chk))
        if key == "libigl":
            last.setdefault(i, []).append((len(F), sec))
        print(f"  {len(F):7d} quads {name:14s} {tol:g}: {sec:7.2f} s, {its} iterations, max diagonal "
              f"planarity {chk[0]:.2e}, closeness {chk[1]:.3g}, edge ratio {chk[2]:.3f}, folded {chk[3]}",
              file=sys.stderr, flush=True)
    return cells


def _too_long(prev, cells, n, budget):
    """libigl runs to the end: skip a cell whose estimate (the same target at the last size
    scaled by the size, to the power seen between the last two sizes, 1 to 3; or ten times
    the looser target) is over the budget. ``prev``: (quads, seconds) of the earlier sizes."""
    est = 0.0
    if prev:
        (n1, t1), power = prev[-1], 1.0
        if len(prev) > 1 and prev[-2][1] > 0 and n1 > prev[-2][0]:
            power = min(3.0, max(1.0, math.log(t1 / prev[-2][1]) / math.log(n1 / prev[-2][0])))
        est = t1 * (n / n1) ** power
    if cells:
        est = max(est, 10.0 * cells[-1][0])
    return est > budget


def print_scale(rows, budget):
    print("Table 1. Seconds (iterations) to max diagonal planarity; one run per cell, set-up included "
          "(ShapeOp, ShapeUp ref: iterations run in chunks, so an upper bound)")
    head = f"{'quads':>7s} {'start':>8s} {'solver':14s}" + "".join(f" {f'to {t:g}':>16s}" for t in TOLERANCES)
    print(head)
    for n, start, name, cells in rows:
        txt = []
        for c in cells:
            if c is None:
                txt.append("-")
            elif not c[2]:
                got = c[3][0] if c[3] is not None else math.nan
                txt.append(f">{budget:.0f}s" + (f" ({got:.1e})" if math.isfinite(got) else "")
                           if c[0] >= budget else f"no ({got:.1e})")
            else:
                txt.append(f"{c[0]:.2f} ({c[1] if c[1] is not None else '?'})")
        print(f"{n:7d} {start:8.2e} {name:14s}" + "".join(f" {t:>16s}" for t in txt))


def print_checks(rows):
    print("Table 1, checked: every cell that ran, its result measured again (closeness: max distance "
          "to the start / mean start edge; edge ratio: min final / start edge length; folded quads)")
    print(f"{'quads':>7s} {'solver':14s} {'target':>7s} {'seconds':>8s} {'iter':>7s} {'max diag':>9s} "
          f"{'reached':>7s} {'closeness':>9s} {'edge ratio':>10s} {'folded':>6s}")
    for n, _, name, cells in rows:
        for tol, c in zip(TOLERANCES, cells):
            if c is None or c[3] is None:
                continue
            dp, close, ratio, folded = c[3]
            its = "?" if c[1] is None else str(c[1])
            print(f"{n:7d} {name:14s} {tol:7.0e} {c[0]:8.2f} {its:>7s} {dp:9.2e} {'yes' if c[2] else 'NO':>7s} "
                  f"{close:9.4f} {ratio:10.4f} {folded:6d}")


# ----------------------------------------------------------------------------- table 2
def _row(name, method, V0, F, res, surface=None):
    V = res.V
    rp = metrics.relative_planarity(V, F).max()
    dr, _ = metrics.diagonal_planarity(V, F)
    dist = surface.closest_point(V).distance.max() if surface is not None else float("nan")
    disp = np.linalg.norm(V - V0, axis=1).max() if V.shape == V0.shape else float("nan")
    return (name, len(F), method, res.iterations, res.seconds, rp, float(np.nanmax(dr)), dist, disp,
            "yes" if res.converged else "no")


def thesis_table():
    from pqcad import api, thesis_meshes as tm
    from pqcad.cad import load_surface

    rows = []
    cases = [("2x2", tm.mesh_2x2(), 1e-3), ("5x5", tm.mesh_5x5(), 1e-3), ("twisted cube", tm.twisted_cube(), 1e-3),
             ("paraboloid 529", tm.paraboloid_translation(), 1e-3), ("ellipsoid 22x28", tm.ellipsoid_drape(), 1e-2)]
    for name, (V, F, fixed), tol in cases:
        for method in ("fast", "dr", "shapeup"):
            res = planarize(V, F, tol, method=method, fixed=fixed, max_iter=20000 if method != "fast" else 200)
            rows.append(_row(name, method, V, F, res))
    roof = load_surface(ROOT / "fixtures" / "wave_roof.step")
    crude = api.topology(roof, panel_size=1.0, levels=2, layout="grid")
    mesh = api.subdivide(crude, roof, levels=2)
    # perturb the subdivided roof a little so that there is work at both targets
    V0 = mesh.V + 0.01 * np.random.default_rng(1).standard_normal(mesh.V.shape)
    for tol in (1e-2, 1e-3):
        for method in ("fast", "dr", "shapeup"):
            res = planarize(V0, mesh.F, tol, method=method, surface=roof if method == "fast" else None,
                            max_iter=50000 if method != "fast" else 200)
            rows.append(_row(f"wave roof, rp {100 * tol:g}%", method, V0, mesh.F, res, roof))
    head = ("mesh", "faces", "method", "iter", "seconds", "max rp", "max diag", "max dist", "max disp", "reached")
    print(f"{head[0]:22s} {head[1]:>7s} {head[2]:8s} {head[3]:>6s} {head[4]:>8s} {head[5]:>9s} {head[6]:>9s} "
          f"{head[7]:>9s} {head[8]:>9s} {head[9]:>7s}")
    for r in rows:
        print(f"{r[0]:22s} {r[1]:7d} {r[2]:8s} {r[3]:6d} {r[4]:8.2f} {r[5]:9.2e} {r[6]:9.2e} {r[7]:9.2e} "
              f"{r[8]:9.3g} {r[9]:>7s}")


# ----------------------------------------------------------------------------- table 3
METHODS = ("fast", "dr", "shapeup")


def roof_height(x, y):
    """The wavy roof of table 3: waves along x, a dome, 72 m x 24 m (x in -36..36, y in -12..12)."""
    return (6 + 1.5 * np.sin(2 * np.pi * x / 24) * (1 - 0.5 * (y / 12) ** 2)
            + 3 * np.exp(-((x - 10) ** 2 + (y - 2) ** 2) / 60) + 2 * (1 - (y / 12) ** 2))


def _cli(args, timeout, cache=None):
    """``python -m pqcad.cli ARGS``: (exit code or None on timeout, wall seconds, stdout + stderr).
    ``cache``: the surface cache folder (``PQCAD_CACHE``), None for off."""
    env = dict(os.environ, PQCAD_CACHE=str(cache) if cache is not None else "off")
    t = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, "-m", "pqcad.cli", *map(str, args)], cwd=ROOT, capture_output=True,
                           text=True, timeout=timeout, env=env)
        return p.returncode, time.perf_counter() - t, p.stdout + p.stderr
    except subprocess.TimeoutExpired:
        return None, time.perf_counter() - t, ""


def build_roof(tmp, timeout, cache=None):
    """The roof surface (STEP, metres) and its 768-quad mesh made with the CLI (``cache``: the
    surface cache the commands use, None for off); returns the paths."""
    from pqcad.cad.io import write_step
    from pqcad.cad.make import bspline_face
    from pqcad.geometry.analytic import interpolated_patch

    step, crude, sub = tmp / "roof.step", tmp / "crude.obj", tmp / "sub.obj"
    write_step(step, bspline_face(interpolated_patch(roof_height, (-36, 36), (-12, 12), (40, 16))), unit="m")
    for args in (["topology", step, "--panel-size", "1.5", "--layout", "grid", "--levels", "2", "-o", crude],
                 ["subdivide", crude, "--surface", step, "--levels", "2", "-o", sub, "-q"]):
        code, _, out = _cli(args, timeout, cache)
        if code != 0:
            raise RuntimeError(f"pqcad {args[0]} failed ({code}): {out.strip()[-400:]}")
    return step, sub


def _result(path, surface):
    """(max rp, max distance to the surface) of a written OBJ."""
    from pqcad.mesh.io import read_obj

    V, F = read_obj(path)[:2]
    rp = float(np.max(metrics.relative_planarity(V, F)))
    dist = float(surface.closest_point(V).distance.max()) if surface is not None else math.nan
    return rp, dist


def command_table(sizes, timeout):
    """Table 3: the planarize command per method on the largest grid (no surface) and on the
    roof, its surface read by the kernel (the surface cache off) and from the cache (warmed
    by the subdivide command that made the mesh)."""
    from pqcad.cad import load_surface
    from pqcad.mesh.io import read_obj, write_obj

    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_planarize_") as d:
        tmp = Path(d)
        cache = tmp / "cache"
        grid = tmp / "grid.obj"
        V, F = hypar_grid(max(sizes))
        write_obj(grid, V, F, unit="m")
        step, sub = build_roof(tmp, timeout, cache)
        roof = load_surface(step)
        nroof = len(read_obj(sub)[1])
        cases = [(f"hypar {len(F)}", "-", grid, [], None, None),
                 (f"roof {nroof}", "kernel", sub, ["--surface", step, "--max-deviation", "1m"], roof, None),
                 (f"roof {nroof}", "cached", sub, ["--surface", step, "--max-deviation", "1m"], roof, cache)]
        crude = tmp / "crude.obj"
        for read, folder in (("kernel", None), ("cached", cache)):  # step 3's command beside step 4's
            out = tmp / f"sub_{read}.obj"
            code, sec, _ = _cli(["subdivide", crude, "--surface", step, "--levels", "2", "-o", out, "-q"], timeout,
                                folder)
            rp, dist = _result(out, roof) if out.exists() else (math.nan, math.nan)
            rows.append((f"crude {len(read_obj(crude)[1])}", read, "subdiv.", code, sec, rp, dist))
        for name, read, mesh, extra, surface, folder in cases:
            for method in METHODS:
                out = tmp / f"out_{method}.obj"
                out.unlink(missing_ok=True)
                code, sec, _ = _cli(["planarize", mesh, *extra, "--tolerance", "1%", "--method", method,
                                     "-o", out, "-q"], timeout, folder)
                rp, dist = _result(out, surface) if out.exists() else (math.nan, math.nan)
                rows.append((name, read, method, code, sec, rp, dist))
                print(f"  command {name} ({read}) {method}: exit {code}, {sec:.1f} s", file=sys.stderr, flush=True)
    print("Table 3. python -m pqcad.cli planarize MESH.obj [--surface S.step --max-deviation 1m] "
          "--tolerance 1% --method M -o OUT.obj -q (wall seconds, interpreter start included); surface: "
          "read by the kernel (PQCAD_CACHE=off) or from the surface cache")
    print(f"{'mesh':12s} {'surface':8s} {'method':8s} {'exit':>5s} {'seconds':>8s} {'max rp':>8s} {'max dist':>9s}")
    for name, read, method, code, sec, rp, dist in rows:
        ex = "time" if code is None else str(code)
        print(f"{name:12s} {read:8s} {method:8s} {ex:>5s} {sec:8.2f} {100 * rp:7.3f}% "
              + (f"{dist:8.3g}m" if math.isfinite(dist) else f"{'-':>9s}"))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1000,10000,100000", help="quad counts (comma-separated)")
    ap.add_argument("--budget", type=float, default=120.0, help="seconds per run before it is stopped")
    keys = ",".join(key for key, _, _ in SOLVERS)
    ap.add_argument("--solvers", default=keys, help=f"subset of {keys}")
    ap.add_argument("--thesis", action="store_true", help="also the thesis meshes and the wave roof")
    ap.add_argument("--command", action="store_true",
                    help="also table 3: the planarize command on the largest grid and on a 768-quad roof")
    args = ap.parse_args()
    load0 = os.getloadavg()
    sizes = [int(s) for s in args.sizes.split(",")]
    names = set(args.solvers.split(","))
    rows = scale_table(sizes, args.budget, names)
    print(f"machine: {machine()}; load average {load0[0]:.2f} at the start, {os.getloadavg()[0]:.2f} at the end")
    for line in not_installed(names):
        print(line)
    print_scale(rows, args.budget)
    print()
    print_checks(rows)
    if args.thesis:
        print()
        thesis_table()
    if args.command:
        print()
        command_table(sizes, timeout=max(60.0, 5 * args.budget))


if __name__ == "__main__":
    main()
