"""Several faces as one design surface (issue: whole shells).

A :class:`CompoundSurface` answers the questions the pipeline asks of a
:class:`~pqcad.cad.surface.Surface` - closest points, normals, points, the boundary - over
a set of faces. Parameters are *face parameters* ``(N, 3)``: the face's position in the
compound as a float, then its ``u, v``. A closest point is the nearest of the faces'
closest points; a warm start keeps each point on its last face unless the foot lies on that
face's boundary (then every face is asked again: the point may have crossed a join).

The boundary of the compound is made of the *free* edges: boundary edges of a face that no
other face touches (within ``tol``). Joined edges are inside the design surface.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from pqcad.cad.surface import ClosestPoint
from pqcad.geometry import spread
from pqcad.geometry.segments import closest_on_segments


@dataclass
class FreeEdge:
    """A boundary edge of one face that no other face touches."""

    face: int  # position in the compound
    points: np.ndarray  # (k, 3) samples along it
    uv: np.ndarray  # (k, 2) their face parameters


class CompoundSurface:
    """Faces joined along shared edges, seen as one surface.

    Parameters
    ----------
    faces : list of :class:`~pqcad.cad.surface.Surface` (one unit)
    indices : list of int
        Each face's index in its file (for reports and messages).
    name : str
    tol : float, optional
        Distance under which two faces touch (default ``1e-4`` of the size, the sewing tolerance).
    """

    def __init__(self, faces, indices, name: str = "shell", tol: float | None = None):
        if not faces:
            raise ValueError("a compound needs at least one face")
        units = {f.unit for f in faces}
        if len(units) != 1:
            raise ValueError(f"faces in several units: {sorted(units)}")
        self.faces, self.indices, self.name = list(faces), [int(i) for i in indices], name
        self.unit = faces[0].unit
        lo = np.min([f.bbox[0] for f in faces], axis=0)
        hi = np.max([f.bbox[1] for f in faces], axis=0)
        self.bbox = np.array([lo, hi])
        self.size = float(np.linalg.norm(hi - lo))
        self.tol = 1e-4 * self.size if tol is None else float(tol)
        self.face = None  # no single kernel face (fabrication does not add the design surface)
        #: +1 / -1 per face: its normals against the panel mesh's orientation (set by the layout)
        self.orient = np.ones(len(self.faces))
        self.skipped = []  # faces of the request that could not be read: {"face", "reason"}

    def __repr__(self) -> str:
        return f"CompoundSurface({self.name!r}, faces {self.indices}, unit {self.unit!r})"

    @property
    def area(self) -> float:
        return float(sum(f.area for f in self.faces))

    @property
    def trimmed(self) -> bool:
        return any(f.trimmed for f in self.faces)

    # ------------------------------------------------------------------ evaluation
    def _split(self, fuv):
        fuv = np.asarray(fuv, float).reshape(-1, 3)
        return fuv[:, 0].astype(np.int64), fuv[:, 1:]

    def _per_face(self, fuv, fn, width):
        which, uv = self._split(fuv)
        out = np.full((len(which), width), np.nan)
        for k in np.unique(which):
            sel = which == k
            out[sel] = fn(self.faces[k], uv[sel])
        return out

    def points(self, fuv) -> np.ndarray:
        """Points ``(N, 3)`` at face parameters ``fuv (N, 3)``."""
        return self._per_face(fuv, lambda f, uv: f.points(uv), 3)

    def normals(self, fuv) -> np.ndarray:
        """Unit normals ``(N, 3)`` at face parameters ``fuv (N, 3)`` (each face's orientation)."""
        which, _ = self._split(fuv)
        return self._per_face(fuv, lambda f, uv: f.normals(uv), 3) * self.orient[which][:, None]

    # ------------------------------------------------------------------ closest points
    def closest_point(self, P, uv0=None, tol: float | None = None, max_iter: int = 40) -> ClosestPoint:
        """Closest points over all faces; ``uv`` of the result are face parameters ``(N, 3)``.

        Parameters
        ----------
        P : (N, 3)
        uv0 : (N, 3) face parameters, optional: warm starts (each point tries its last face
            first; one whose foot is on that face's boundary, or farther than ``tol`` of the
            compound, is asked of every face).
        """
        P = np.asarray(P, float).reshape(-1, 3)
        n = len(P)
        best = (np.zeros((n, 3)), np.zeros((n, 3)), np.full(n, np.inf), np.ones(n, bool))
        if uv0 is not None and np.shape(uv0) == (n, 3):
            which, uv = self._split(uv0)
            groups = [(k, np.flatnonzero(which == k)) for k in np.unique(which)]
            for k, sel in groups:
                self._try_faces(P, sel, [k], best, tol, max_iter, uv[sel])
            onb = best[3].copy()
            for k, sel in groups:  # a foot on the face's boundary: the point may have crossed a join
                self._try_faces(P, sel[onb[sel]], self.neighbours[k], best, tol, max_iter, seeded=True)
        else:
            self._cold(P, best, tol, max_iter)
        fuv, S, d, onb = best
        free = onb.copy()
        free[onb] = self._near_free(S[onb])
        return ClosestPoint(fuv, S, d, free)

    def _try_faces(self, P, idx, faces, best, tol, max_iter, uv0=None, seeded=False) -> None:
        """Closest points of ``P[idx]`` on ``faces`` (cold, from ``uv0``, or ``seeded`` from each
        face's nearest grid or boundary sample: one Newton run, for points next to a join), kept where
        nearer than ``best`` (``fuv, S, d, onb``, updated; on a tie the face whose foot is inside wins)."""
        if not len(idx):
            return
        d = best[2]
        for k in faces:
            # a face farther than the best foot + tol cannot win (_keep): its box tells before Newton
            near = np.flatnonzero(self.box_gap(k, P[idx]) <= d[idx] + self.tol)
            if not len(near):
                continue
            start = self.faces[k].seed_uv_near_boundary(P[idx[near]]) if seeded else (
                None if uv0 is None else np.asarray(uv0)[near])
            cp = self.faces[k].closest_point(P[idx[near]], uv0=start, tol=tol, max_iter=max_iter)
            self._keep(idx[near], k, cp, best)

    def _cold(self, P, best, tol, max_iter) -> None:
        """The search of every face in turn (:meth:`_try_faces` over all faces, in order) for
        the points ``P (N, 3)``, each face asked only for the points it could win.

        A face is accepted in that search only within ``tol`` of the state it meets, which is
        never farther than ``2 tol`` beyond the nearest foot ``m`` among the faces before it;
        and dropping every face whose foot is farther than ``m + 4 tol`` leaves the search's
        result as it is. So a point is asked of its nearest sample's face first, then of each
        face whose box (:attr:`_search_boxes`, holding the face) lies within ``4 tol`` of the
        nearest foot found so far, and the search runs over the faces it was asked of: the
        same result as asking every face, at a cost of a few faces per point.
        """
        n = len(P)
        asked = [[] for _ in self.faces]  # per face: (point indices, ClosestPoint)
        r = np.full(n, np.inf)  # the nearest foot found so far
        tree, owner = self._sample_tree
        first = owner[tree.query(P)[1]]
        for k in np.unique(first):
            idx = np.flatnonzero(first == k)
            cp = self.faces[k].closest_point(P[idx], tol=tol, max_iter=max_iter)
            asked[k].append((idx, cp))
            r[idx] = np.minimum(r[idx], cp.distance)
        for k, face in enumerate(self.faces):
            ask = self.box_gap(k, P) <= r + 4.0 * self.tol
            ask[first == k] = False
            idx = np.flatnonzero(ask)
            if len(idx):
                cp = face.closest_point(P[idx], tol=tol, max_iter=max_iter)
                asked[k].append((idx, cp))
                r[idx] = np.minimum(r[idx], cp.distance)
        for k, runs in enumerate(asked):
            for idx, cp in runs:
                self._keep(idx, k, cp, best)

    def _keep(self, idx, k, cp, best) -> None:
        """Keep face ``k``'s closest points ``cp`` of the points ``idx`` where they beat ``best``."""
        fuv, S, d, onb = best
        better = (cp.distance < d[idx] - self.tol) | ((cp.distance <= d[idx] + self.tol) & onb[idx] & ~cp.on_boundary)
        j = idx[better]
        fuv[j, 0], fuv[j, 1:], S[j], d[j], onb[j] = (k, cp.uv[better], cp.points[better], cp.distance[better],
                                                     cp.on_boundary[better])

    @cached_property
    def _sample_tree(self):
        """A KD-tree of 9 x 9 samples of each face's parameter box and the face of each sample."""
        g = (np.arange(9) + 0.5) / 9.0
        pts, owner = [], []
        for k, f in enumerate(self.faces):
            u0, u1, v0, v1 = f.bounds
            U, V = np.meshgrid(u0 + g * (u1 - u0), v0 + g * (v1 - v0), indexing="ij")
            pts.append(f.points(np.column_stack([U.ravel(), V.ravel()])))
            owner.append(np.full(U.size, k))
        return cKDTree(np.concatenate(pts)), np.concatenate(owner)

    def box_gap(self, k: int, P) -> np.ndarray:
        """Distance ``(N,)`` of the points ``P (N, 3)`` to a box holding face ``k`` (its bounding
        box and boundary samples, widened a little, :attr:`_search_boxes`): at most the distance
        to the face, 0 inside the box."""
        lo, hi = self._search_boxes
        P = np.asarray(P, float).reshape(-1, 3)
        return np.linalg.norm(np.maximum(np.maximum(lo[k] - P, P - hi[k]), 0.0), axis=1)

    @cached_property
    def _search_boxes(self):
        """Per face a box ``lo, hi (F, 3)`` holding every closest point it can give: its bounding
        box and its boundary edges' samples, widened by a thousandth of its size and ``2 tol``."""
        lo, hi = [], []
        for f in self.faces:
            pts = np.concatenate([f.bbox] + [e.points for e in f.boundary_edges])
            pad = 1e-3 * f.size + 2.0 * self.tol
            lo.append(pts.min(axis=0) - pad)
            hi.append(pts.max(axis=0) + pad)
        return np.array(lo), np.array(hi)

    def _near_free(self, S) -> np.ndarray:
        """Points within ``tol`` of a free edge (on the compound's own boundary)."""
        if not self.free_edges or not len(S):
            return np.zeros(len(S), bool)
        tree, gap = self._free_tree
        return tree.query(S)[0] <= max(self.tol, 1e-9 * self.size) + gap

    # ------------------------------------------------------------------ boundary
    @cached_property
    def _edge_contacts(self) -> list:
        """Per face, per boundary edge (not collapsed): ``(edge, {other face: share of its
        samples on that face})``."""
        out = []
        for k, f in enumerate(self.faces):
            edges = [e for e in f.boundary_edges if not e.degenerated]
            shares = self._touched([spread(e.points, 33) for e in edges], k)
            out.append([(e, {j: sh for j, sh in share.items() if sh > 0}) for e, share in zip(edges, shares)])
        return out

    @cached_property
    def free_edges(self) -> list:
        """The boundary edges no other face touches (sampled), as :class:`FreeEdge`."""
        out = []
        for k, rows in enumerate(self._edge_contacts):
            for e, contacts in rows:
                if sum(contacts.values()) < 0.5:
                    out.append(FreeEdge(k, spread(e.points, 513), spread(e.uv, 513)))
        return out

    @cached_property
    def neighbours(self) -> list:
        """Per face, the faces that touch its boundary (sorted positions)."""
        return [sorted({j for _, c in rows for j in c}) for rows in self._edge_contacts]

    def _touched(self, samples, k) -> list:
        """Per array of points ``(m, 3)`` in ``samples`` (the edges of face ``k``): the share of
        its points that lie on each other face (within ``tol``), ``{face: share}``. One
        closest-point call per other face, for all the edges whose points its box meets."""
        out = [{} for _ in samples]
        if not samples:
            return out
        allp = np.concatenate(samples)
        boxes = np.array([g.bbox for g in self.faces])  # (F, 2, 3)
        near = np.all((boxes[:, 0] - self.tol <= allp.max(axis=0)) & (boxes[:, 1] + self.tol >= allp.min(axis=0)),
                      axis=1)
        for j in (int(x) for x in np.flatnonzero(near)):  # the faces whose boxes meet the samples' box
            g = self.faces[j]
            if j == k:
                continue
            hit = [i for i, pts in enumerate(samples) if _boxes_meet(g.bbox, pts, self.tol)]
            if not hit:
                continue
            # only the samples in the face's box can lie on it: the others count as off it
            ins = [np.flatnonzero(self.box_gap(j, samples[i]) <= self.tol) for i in hit]
            Q = np.concatenate([samples[i][q] for i, q in zip(hit, ins)])
            d = g.closest_point(Q).distance if len(Q) else np.zeros(0)
            ends = np.cumsum([len(q) for q in ins])
            for i, di in zip(hit, np.split(d, ends[:-1])):
                out[i][j] = float(np.count_nonzero(di <= self.tol) / len(samples[i]))
        return out

    @cached_property
    def _free_segments(self):
        """Segment ends ``A, B (s, 3)``, their face parameters ``uA, uB (s, 2)`` and faces ``(s,)``."""
        fe = self.free_edges
        cat = np.concatenate
        return (cat([e.points[:-1] for e in fe]), cat([e.points[1:] for e in fe]), cat([e.uv[:-1] for e in fe]),
                cat([e.uv[1:] for e in fe]), cat([np.full(len(e.points) - 1, e.face) for e in fe]))

    @cached_property
    def _free_tree(self):
        """A KD-tree of the free edges' samples and the longest gap between two of them."""
        A, B = self._free_segments[:2]
        return cKDTree(np.concatenate([A, B])), float(np.linalg.norm(B - A, axis=1).max())

    def closest_boundary_point(self, P):
        """Closest points on the free edges: ``points (N, 3), face parameters (N, 3), distance (N,)``
        (NaN parameters and infinite distances when the compound is closed)."""
        P = np.asarray(P, float).reshape(-1, 3)
        if not self.free_edges:
            return np.full_like(P, np.nan), np.full((len(P), 3), np.nan), np.full(len(P), np.inf)
        A, B, uA, uB, owner = self._free_segments
        Q, d, seg, t = closest_on_segments(P, A, B)
        fuv = np.column_stack([owner[seg], uA[seg] + t[:, None] * (uB[seg] - uA[seg])])
        return Q, fuv, d

    def face_of(self, P) -> np.ndarray:
        """The compound position of the face nearest to each point ``(N,)``."""
        return self.closest_point(P).uv[:, 0].astype(np.int64)


def _boxes_meet(bbox, pts, tol) -> bool:
    lo, hi = bbox[0] - tol, bbox[1] + tol
    return bool(np.any(np.all((pts >= lo) & (pts <= hi), axis=1)))
