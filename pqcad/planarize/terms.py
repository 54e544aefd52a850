"""The fast solver's energy as a sum of named terms (issue 28; the shape of geometrylab's
guided projection): each term is a least-squares residual ``r(X)`` with its energy
``|r|^2``, gradient ``J^T r`` and Gauss-Newton blocks ``J^T J``, so the right-hand side, the
system, the merit a step must decrease and the log are all the same sum, and a term left out
of one is left out of all.

Two shapes:

* **vertex terms** act on each vertex alone (a ``3 x 3`` block of ``J^T J`` per vertex): the
  pull to the surface's tangent planes (:class:`PlaneTerm`), to the boundary curves' tangent
  lines (:class:`LineTerm`), to control targets (:class:`PointTerm`), and the deviation's
  hinge (:class:`HingeTerm`, zero inside its dead zone);
* **row terms** couple vertices through a sparse Jacobian: the quads' planarity, the
  fairness (second differences along mesh polylines) and the no-fold guard's rows
  (:class:`RowTerm`; the planarity's hinge and the guard's rows are built each iteration by
  :mod:`pqcad.planarize.fast` and :mod:`pqcad.planarize.nofold`).

Every array is in the solver's scaled units, ``X (n, 3)``; a term's weight in the sum (the
soft terms' continuation, the fairness schedule) is the solver's, not the term's.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


@dataclass(frozen=True)
class PlaneTerm:
    """``sum_i c_i (nu_i . (x_i - q_i))^2``: each vertex to the plane through ``q_i`` normal to
    the unit ``nu_i`` (the design surface's tangent plane at the foot point)."""

    name: str
    c: np.ndarray  # (n,)
    nu: np.ndarray  # (n, 3)
    q: np.ndarray  # (n, 3)

    def energy(self, X) -> float:
        return float(np.sum(self.c * _dot(self.nu, X - self.q) ** 2))

    def gradient(self, X) -> np.ndarray:
        return self.nu * (self.c * _dot(self.nu, X - self.q))[:, None]

    def blocks(self, X) -> np.ndarray:
        return (self.c[:, None] * self.nu)[:, :, None] * self.nu[:, None, :]


@dataclass(frozen=True)
class LineTerm:
    """``sum_i beta_i |(I - t_i t_i^T)(x_i - y_i)|^2``: each vertex to the line through ``y_i``
    along the unit ``t_i`` (a boundary curve's tangent; ``t_i = 0``: the point ``y_i``)."""

    name: str
    beta: np.ndarray  # (n,)
    t: np.ndarray  # (n, 3)
    y: np.ndarray  # (n, 3)

    def _off(self, X):
        d = X - self.y
        return d - self.t * _dot(self.t, d)[:, None]

    def energy(self, X) -> float:
        d = self._off(X)
        return float(np.sum(self.beta * _dot(d, d)))

    def gradient(self, X) -> np.ndarray:
        return self.beta[:, None] * self._off(X)

    def blocks(self, X) -> np.ndarray:
        K = -(self.beta[:, None] * self.t)[:, :, None] * self.t[:, None, :]
        K[:, [0, 1, 2], [0, 1, 2]] += self.beta[:, None]
        return K


@dataclass(frozen=True)
class PointTerm:
    """``sum_i k_i |x_i - y_i|^2``: each vertex to a target point (a control's)."""

    name: str
    k: np.ndarray  # (n,)
    y: np.ndarray  # (n, 3)

    def energy(self, X) -> float:
        d = X - self.y
        return float(np.sum(self.k * _dot(d, d)))

    def gradient(self, X) -> np.ndarray:
        return self.k[:, None] * (X - self.y)

    def blocks(self, X) -> np.ndarray:
        K = np.zeros((len(self.k), 3, 3))
        K[:, [0, 1, 2], [0, 1, 2]] = self.k[:, None]
        return K


def hinge(r, tau):
    """``sign(r) max(|r| - tau, 0)``: the part of a residual outside the dead zone."""
    return np.sign(r) * np.maximum(np.abs(r) - tau, 0.0)


@dataclass(frozen=True)
class HingeTerm:
    """``sum_i (w hinge(nu_i . (x_i - q_i), tau))^2``: a vertex farther than ``tau`` from its
    tangent plane is pulled back to the band (the deviation limit); inside the band, nothing."""

    name: str
    w: float
    nu: np.ndarray  # (n, 3)
    q: np.ndarray  # (n, 3)
    tau: float

    def residual(self, X) -> np.ndarray:
        return self.w * hinge(_dot(self.nu, X - self.q), self.tau)

    def energy(self, X) -> float:
        r = self.residual(X)
        return float(r @ r)

    def gradient(self, X) -> np.ndarray:
        return self.nu * (self.w * self.residual(X))[:, None]

    def blocks(self, X) -> np.ndarray:
        a = np.where(self.residual(X) != 0, self.w * self.w, 0.0)
        return (a[:, None] * self.nu)[:, :, None] * self.nu[:, None, :]


@dataclass(frozen=True)
class RowTerm:
    """``|r + J (X' - X)|^2`` linearised at ``X``: rows ``r (k,)`` with the sparse Jacobian
    ``J (k, 3n)`` (the planarity's hinge, the guard's rows), or a linear operator ``L``
    applied to each coordinate, ``|L X|^2`` (the fairness: ``J = L``, ``r = L X``)."""

    name: str
    J: object  # scipy.sparse (k, 3n), or (k, n) with ``per_coordinate``
    r: np.ndarray | None = None  # (k,) or, per coordinate, None (then r = J X)
    per_coordinate: bool = False

    def residual(self, X) -> np.ndarray:
        return self.J @ X if self.per_coordinate else self.r

    def energy(self, X) -> float:
        r = self.residual(X)
        return float(np.sum(r * r))

    def gradient(self, X) -> np.ndarray:
        n = len(X)
        r = self.residual(X)
        return self.J.T @ r if self.per_coordinate else (self.J.T @ r).reshape(n, 3)

    def apply(self, Y) -> np.ndarray:
        """``J^T J Y`` for a step ``Y (n, 3)``."""
        if self.per_coordinate:
            return self.J.T @ (self.J @ Y)
        return (self.J.T @ (self.J @ Y.ravel())).reshape(Y.shape)


def vertex_sum(terms, weights, X):
    """``(gradient (n, 3), blocks (n, 3, 3))`` of the vertex terms, each times its weight
    (``weights[term.name]``)."""
    b = np.zeros_like(X)
    K = np.zeros((len(X), 3, 3))
    for t in terms:
        w = weights[t.name]
        if w == 0:
            continue
        b += w * t.gradient(X)
        K += w * t.blocks(X)
    return b, K


def energies(terms, X) -> dict:
    """``name -> energy`` of every term at ``X`` (unweighted)."""
    return {t.name: t.energy(X) for t in terms}
