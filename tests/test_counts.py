"""Panel counts of a quad patch layout by integer optimisation (:mod:`pqcad.topology.counts`):
the chains of a structured grid, the counts checked against a brute-force enumeration of
the definition (opposite sides equal, the +-30 % band, the relative miss, the fewest panels
on a tie), the band dropped where a chain cannot meet it, a T-junction's sum, anisotropic
targets, the user's largest edge, and bad input."""
import itertools

import numpy as np
import pytest

from pqcad.errors import InputError
from pqcad.topology.counts import TIE_WEIGHT, Counts, side_chains, solve_counts

BAND = 0.3


def _grid(nx, ny, xs, ys):
    """A structured ``nx x ny`` layout on a bent sheet: patch sides, side lengths (3D chords)
    and the two families (True: the sides along x)."""
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    P3 = np.stack([X * (1 + 0.08 * Y), Y, 0.3 * np.sin(X) * np.cos(Y)], axis=-1)
    h_id = {(i, j): k for k, (i, j) in enumerate(itertools.product(range(nx), range(ny + 1)))}
    v_id = {(i, j): len(h_id) + k for k, (i, j) in enumerate(itertools.product(range(nx + 1), range(ny)))}
    lengths = np.empty(len(h_id) + len(v_id))
    for (i, j), s in h_id.items():
        lengths[s] = np.linalg.norm(P3[i + 1, j] - P3[i, j])
    for (i, j), s in v_id.items():
        lengths[s] = np.linalg.norm(P3[i, j + 1] - P3[i, j])
    patches = np.array([[h_id[i, j], v_id[i + 1, j], h_id[i, j + 1], v_id[i, j]]
                        for i in range(nx) for j in range(ny)])
    along_x = np.arange(len(lengths)) < len(h_id)
    return patches, lengths, along_x, h_id, v_id


def _objective(per_side, lengths, targets):
    r = lengths / targets
    return np.sum(np.abs(per_side - r) / np.maximum(1.0, r), axis=-1)


def _in_band(per_side, lengths, targets, tol=1e-9):
    edge = lengths / per_side
    return (edge >= (1 - BAND) * targets * (1 - tol)) & (edge <= (1 + BAND) * targets * (1 + tol))


def _brute(chains, lengths, targets, top, sums=(), band=True):
    """Every choice of chain counts in ``1..top``: the least objective (with the tie weight)
    among those meeting the sums (and the band, when asked), and the choices reaching it."""
    n_chains = chains.max() + 1
    grids = np.meshgrid(*[np.arange(1, top + 1)] * n_chains, indexing="ij")
    choice = np.stack([g.ravel() for g in grids], axis=1)  # (k, n_chains)
    per_side = choice[:, chains]
    ok = np.ones(len(choice), bool)
    for side, parts in sums:
        ok &= per_side[:, side] == per_side[:, parts].sum(axis=1)
    if band:
        ok &= _in_band(per_side, lengths, targets).all(axis=1)
    f = _objective(per_side, lengths, targets) + TIE_WEIGHT * choice.sum(axis=1)
    f[~ok] = np.inf
    return f.min(), choice[f <= f.min() + 1e-12]


def _check_opposite(counts, patches):
    assert np.array_equal(counts.per_side[patches[:, 0]], counts.per_side[patches[:, 2]])
    assert np.array_equal(counts.per_side[patches[:, 1]], counts.per_side[patches[:, 3]])


def test_grid_chains_are_rows_and_columns_and_the_milp_is_optimal():
    """A 3 x 2 grid: 5 chains (the 3 columns' x-sides, the 2 rows' y-sides); opposite sides
    equal, every edge within 30 %, and no choice of counts in 1..10 per chain does better."""
    patches, lengths, along_x, h_id, v_id = _grid(3, 2, [0.0, 1.0, 2.3, 3.1], [0.0, 0.8, 1.9])
    targets = 0.35
    chains = side_chains(patches, len(lengths))
    assert chains.max() + 1 == 5 and chains[0] == 0
    for i in range(3):
        assert len({chains[h_id[i, j]] for j in range(3)}) == 1
    for j in range(2):
        assert len({chains[v_id[i, j]] for i in range(4)}) == 1
    assert len({chains[h_id[i, 0]] for i in range(3)} | {chains[v_id[0, j]] for j in range(2)}) == 5
    first = [int(np.flatnonzero(chains == c)[0]) for c in range(5)]
    assert first == sorted(first)  # numbered in order of their first side

    counts = solve_counts(patches, lengths, targets)
    assert isinstance(counts, Counts) and not counts.relaxed and len(counts.out_of_band) == 0
    assert np.array_equal(counts.chains, chains)
    assert np.array_equal(counts.per_side, counts.per_chain[chains])
    _check_opposite(counts, patches)
    assert _in_band(counts.per_side, lengths, targets).all()
    best, ties = _brute(chains, lengths, np.full(len(lengths), targets), top=10)
    got = _objective(counts.per_side, lengths, targets) + TIE_WEIGHT * counts.per_chain.sum()
    assert got <= best + 1e-9
    assert any(np.array_equal(counts.per_chain, t) for t in ties)


def test_a_tie_goes_to_the_fewest_panels():
    """Unit sides at target 0.4: ``L / h = 2.5``, as far from 2 as from 3: 2 edges each."""
    patches, lengths, *_ = _grid(1, 1, [0.0, 1.0], [0.0, 1.0])
    lengths = np.ones_like(lengths)
    counts = solve_counts(patches, lengths, 0.4)
    assert np.all(counts.per_side == 2)


def test_a_chain_three_times_longer_at_one_end_drops_the_band_there_only():
    """Two patches stacked: their x-sides 1, 2 and 3 long form one chain (3 > 1.86: no count
    keeps all three within 30 %); the y-sides' chains keep the band. ``out_of_band`` is
    exactly the sides whose ``L / n`` misses it, and the count is still the best one."""
    # sides 0, 1, 2: the x-sides bottom to top; 3, 4: left and right of patch 0; 5, 6: of patch 1
    patches = np.array([[0, 4, 1, 3], [1, 6, 2, 5]])
    lengths = np.array([1.0, 2.0, 3.0, 0.9, 1.1, 1.0, 1.2])
    targets = np.full(7, 0.25)
    counts = solve_counts(patches, lengths, targets)
    assert counts.relaxed
    _check_opposite(counts, patches)
    outside = np.flatnonzero(~_in_band(counts.per_side, lengths, targets))
    assert np.array_equal(np.sort(counts.out_of_band), outside)
    assert set(outside) <= {0, 1, 2} and len(outside) >= 1
    x_chain = counts.chains[0]
    _, ties = _brute(counts.chains, lengths, targets, top=16, band=False)
    assert any(t[x_chain] == counts.per_chain[x_chain] for t in ties)
    for c in set(range(counts.per_chain.size)) - {x_chain}:  # the y-chains: in the band
        assert _in_band(counts.per_side[counts.chains == c], lengths[counts.chains == c],
                        targets[counts.chains == c]).all()


def _t_junction():
    """One big patch (2 x 1) over two small ones (1 x 0.8): the big patch's bottom side 0 is
    the small patches' tops 4 and 5 together (the T-junction's vertex between them)."""
    # big: 0 bottom, 1 right, 2 top, 3 left; small: 9 / 10 bottoms, 6, 7, 8 their verticals
    patches = np.array([[0, 1, 2, 3], [9, 7, 4, 6], [10, 8, 5, 7]])
    lengths = np.array([2.0, 1.0, 2.0, 1.0, 1.0, 1.0, 0.8, 0.8, 0.8, 1.0, 1.0])
    return patches, lengths, [(0, [4, 5])]


def test_t_junction_counts_meet_the_sum_and_are_optimal():
    """Target 0.3: alone, the big side would take round(6.67) = 7 and each half round(3.33)
    = 3, 6 in all; with the sum held the counts agree, and enumeration finds nothing better."""
    patches, lengths, sums = _t_junction()
    targets = np.full(len(lengths), 0.3)
    free = solve_counts(patches, lengths, targets)
    assert free.per_side[0] != free.per_side[4] + free.per_side[5]  # the sum is binding
    counts = solve_counts(patches, lengths, targets, sums=sums)
    assert counts.per_side[0] == counts.per_side[4] + counts.per_side[5]
    _check_opposite(counts, patches)
    assert counts.per_chain.size == 5
    best, ties = _brute(counts.chains, lengths, targets, top=10, sums=sums,
                        band=not counts.relaxed)
    got = _objective(counts.per_side, lengths, targets) + TIE_WEIGHT * counts.per_chain.sum()
    assert got <= best + 1e-9
    assert any(np.array_equal(counts.per_chain, t) for t in ties)


def test_a_sum_whose_side_shares_the_chain_of_its_part_has_no_solution():
    """``count(0) == count(2) + count(4)`` with 0 and 2 opposite: no count >= 1 holds it."""
    patches, lengths, _ = _t_junction()
    with pytest.raises(InputError, match="no integer solution"):
        solve_counts(patches, lengths, 0.3, sums=[(0, [2, 4])])


def test_anisotropic_targets_are_followed_by_each_family():
    """A 2 x 2 grid of unit squares, targets 0.12 along x and 0.45 along y: every chain's
    sides are 1 long, so each count is the nearest integer to 1 / h (8 and 2)."""
    patches, _, along_x, *_ = _grid(2, 2, [0.0, 1.0, 2.0], [0.0, 1.0, 2.0])
    lengths = np.ones(along_x.size)
    targets = np.where(along_x, 0.12, 0.45)
    counts = solve_counts(patches, lengths, targets)
    assert np.array_equal(counts.per_side, np.rint(lengths / targets).astype(int))
    assert np.all(counts.per_side[along_x] > counts.per_side[~along_x])
    _check_opposite(counts, patches)


def test_max_edge_is_never_exceeded():
    """The grid at target 0.4 with edges at most 0.33: every ``L / n <= 0.33``, where the
    target alone leaves some longer; the cap stays hard when the band ([0.28, 0.52] cut to
    [0.28, 0.33]) has to be dropped. Then a cap of 0.25 on every other side only."""
    patches, lengths, *_ = _grid(3, 2, [0.0, 1.0, 2.3, 3.1], [0.0, 0.8, 1.9])
    free = solve_counts(patches, lengths, 0.4)
    assert np.any(lengths / free.per_side > 0.33)
    counts = solve_counts(patches, lengths, 0.4, max_edge=0.33)
    assert np.all(lengths / counts.per_side <= 0.33 * (1 + 1e-12))
    _check_opposite(counts, patches)
    per_side_cap = np.where(np.arange(len(lengths)) % 2 == 0, 0.25, np.inf)
    capped = solve_counts(patches, lengths, 0.4, max_edge=per_side_cap)
    assert np.all(lengths / capped.per_side <= per_side_cap * (1 + 1e-12))


@pytest.mark.parametrize("change, message", [
    (dict(lengths=[1.0, 0.0, 1.0, 1.0]), "lengths must be finite and > 0, side 1"),
    (dict(targets=-0.2), "targets must be finite and > 0"),
    (dict(patch_sides=[[0, 1, 2, 4]]), "id 4, out of range"),
    (dict(patch_sides=[[0, 1, 2]]), r"must be \(m, 4\)"),
    (dict(sums=[(0, [7])]), "names side 7, out of range"),
    (dict(max_edge=0.0), "max_edge must be > 0"),
    (dict(targets=[0.2, 0.3]), "targets must be a scalar or"),
])
def test_bad_input_raises_input_error(change, message):
    args = dict(patch_sides=[[0, 1, 2, 3]], lengths=[1.0, 1.0, 1.0, 1.0], targets=0.2)
    args.update(change)
    with pytest.raises(InputError, match=message):
        solve_counts(**args)
