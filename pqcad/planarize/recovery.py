"""Step 4's recovery when the kept layout misses the target: one strategy, one result.

``pqcad panelize`` planarises the layout ``auto`` kept; when that misses the target this
tries, in order, and keeps the first that reaches it:

1. **auto's other candidates** (at most :data:`MAX_ALTERNATES`, best ranked first): the
   flatter start after subdivision is not always the one that planarises (the monkey saddle
   at 1.5 m: star sectors at 2 levels stop at rp 1.9 %, at 1 level they reach 1 %);
2. **a wider deviation** (:data:`WIDE_DEVIATION` of the panel, only where the user gave no
   ``--max-deviation``): a flat panel a little farther off (hullmod at 1/30 of its size: rp
   3 % at 2.2 % of the panel, 0.86 % at 4.5 %) is worth more than a bent one close by;
3. **split quads** (``--split-quads``): the most warped quads split into triangle pairs and
   the rest solved again (:func:`pqcad.planarize.split.split_warped`), on the kept layout,
   then on the alternates tried in 1 (a lattice with a few quads no flat quad fits is worth
   more than a grid warped all over that had the flatter start).

:func:`recover` returns a :class:`RecoveryOutcome`: the planarisation kept, which candidate
won, every attempt and what came of it (``route``), and the split if there was one. The
job writes the files (the winner's crude mesh, its log) from it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from pqcad.mesh import Mesh, face_sizes
from pqcad.planarize.fast import planarity_values
from pqcad.planarize.split import SplitOptions, split_warped

#: auto's other layouts tried when the kept one misses the target, at most
MAX_ALTERNATES = 2
#: the distance to the surface a run may take, as a share of the panel size, when the
#: planarity target is missed within the solver's default (2.5 % of the mean edge) and no
#: --max-deviation was given: under the 5 % of the panel that a panel may stand off
WIDE_DEVIATION = 0.045


@dataclass(frozen=True)
class RecoveryPolicy:
    """What the recovery may try: ``kind``, ``tolerance`` (the target); ``wide_deviation``
    (model units; None: never widen: the user gave ``--max-deviation``, or a shell); ``split_share``
    (``--split-quads``; 0: quads only); ``alternates``: how many of auto's other candidates;
    ``unit``: the model unit, for the messages."""

    kind: str
    tolerance: float
    wide_deviation: float | None = None
    split_share: float = 0.10
    alternates: int = MAX_ALTERNATES
    unit: str = ""


@dataclass
class RecoveryOutcome:
    """The planarisation kept (``result``), the candidate it came from (``winner``: 0 the
    kept layout, ``i`` the ``i``-th alternate), every attempt in order (``route``: lines),
    and, when quads were split, ``split`` (quads, of, faces, worst_before) and its
    ``warning``."""

    result: object
    winner: int = 0
    route: list = field(default_factory=list)
    split: dict | None = None
    warning: str | None = None


def _label(crude) -> str:
    info = crude.info or {}
    return f"{info.get('ran')} at {info.get('levels')} level(s)"


def recover(candidates, first, solve: Callable, policy: RecoveryPolicy, log=None) -> RecoveryOutcome:
    """Step 4's recovery (module doc) after ``first``, the solve of ``candidates[0]``.

    Parameters
    ----------
    candidates : list of ``(crude, mesh)`` Mesh pairs: the kept layout first, then auto's others
    first : the planarisation of ``candidates[0][1]`` that missed the target
    solve : ``solve(mesh, max_dev=None) -> result``, the job's solve (method, surface,
        tolerance; ``max_dev`` overrides its deviation limit)
    policy : :class:`RecoveryPolicy`
    log : optional ``log(line)``
    """
    log = log or (lambda line: None)
    out = RecoveryOutcome(first)
    if first.converged:
        return out
    tried = []
    for i, (crude, mesh) in enumerate(candidates[1:1 + policy.alternates], 1):
        log(f"not reached from {(candidates[0][0].info or {}).get('ran')} (rp {100 * first.max_planarity:.3g}%): "
            f"trying {_label(crude)}")
        r = solve(mesh)
        tried.append((i, r))
        out.route.append(f"{_label(crude)}: {'reached' if r.converged else r.reason}")
        if r.converged:
            out.result, out.winner = r, i
            return out
    r = _widened(first, candidates[0][1], solve, policy, log)
    if r is not first:
        out.route.append(f"wider deviation: {'reached' if r.converged else r.reason}")
        if r.converged:
            out.result = r
            return out
    if policy.split_share <= 0:
        return out
    for i, r0 in [(0, first)] + tried:
        if i:
            log(f"splitting the quads of {_label(candidates[i][0])} instead")
        got = _split(r0, candidates[i][1], solve, policy, log)
        out.route.append(f"split quads of {_label(candidates[i][0])}: {'reached' if got else 'not reached'}")
        if got is not None:
            out.result, out.winner, out.split, out.warning = got[0], i, got[1], got[2]
            return out
    return out


def _widened(res, mesh, solve, policy, log):
    """Once more within ``policy.wide_deviation``, when the target was missed within the
    default deviation; the new result if it reaches the target (its reason says so), else
    ``res``."""
    wide = policy.wide_deviation
    if wide is None or res.planarity_reached or getattr(res, "max_deviation", None) is None:
        return res
    if not np.isfinite(res.max_deviation) or wide <= res.max_deviation:
        return res
    u = f" {policy.unit}" if policy.unit else ""
    log(f"not reached within {res.max_deviation:.3g}{u} of the surface: trying {wide:.3g}{u} "
        f"({100 * WIDE_DEVIATION:.3g} % of the panel)")
    r = solve(mesh, max_dev=wide)
    if not r.converged:
        return res
    r.reason = (f"{r.reason} (within {100 * WIDE_DEVIATION:.3g} % of the panel of the surface: the target was "
                f"missed within {res.max_deviation:.3g}{u}, rp {100 * res.max_planarity:.3g} %)")
    return r


def _split(res, mesh, solve, policy, log):
    """The most warped quads of ``mesh`` split and the rest solved again, each solve within
    the default deviation, then within ``policy.wide_deviation``; ``(result, split, warning)``
    if it reaches the target, else None."""
    wide = policy.wide_deviation if np.isfinite(getattr(res, "max_deviation", np.nan)) else None

    def again(F):
        m = Mesh(mesh.V, F, mesh.uv, mesh.info)
        r = solve(m)
        if not r.converged and wide is not None and wide > r.max_deviation:
            r = solve(m, max_dev=wide)
        return r

    log(f"not reached (rp {100 * res.max_planarity:.3g}%): splitting the most warped quads, up to "
        f"{100 * policy.split_share:.3g} % of them")
    got = split_warped(mesh.F, res, again, lambda V, F: planarity_values(V, F, policy.kind), policy.tolerance,
                       SplitOptions(share=policy.split_share), log=log)
    if got is None:
        log("not reached with the quads --split-quads allows split: the quad mesh stays")
        return None
    r, n, nq = got.result, len(got.split), int((face_sizes(mesh.F) == 4).sum())
    worst = float(np.nanmax(planarity_values(res.V, mesh.F, policy.kind)[got.split]))
    text = f"{100 * worst:.3g} %" if policy.kind == "relative" else f"{worst:.3g} {policy.unit}".rstrip()
    r.reason = f"{r.reason} ({n} of {nq} quads split into triangle pairs)"
    log(f"{n} quads split into triangle pairs: reached")
    warning = (f"{n} of {nq} quads split into triangle pairs, flat, where no flat quad lay near the surface "
               f"(the worst at {text} after the first solve); --split-quads 0 keeps quads only")
    return r, {"quads": n, "of": nq, "faces": got.split.tolist(), "worst_before": worst}, warning
