"""The certificates' shared branch-and-bound loop (certificates.box_bisection)."""

import numpy as np
from takegaki_control.certificates.box_bisection import bisect_boxes, branch_and_bound


def test_bisect_boxes_halves_the_chosen_axis():
    """Each box splits at the middle of its axis: lower halves first, then upper halves."""
    low, high = np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([[2.0, 4.0], [3.0, 3.0]])
    halves_low, halves_high = bisect_boxes(low, high, np.array([0, 1]))
    np.testing.assert_array_equal(halves_low, [[0, 0], [1, 1], [1, 0], [1, 2]])
    np.testing.assert_array_equal(halves_high, [[1, 4], [3, 2], [2, 4], [3, 3]])


def _interval_search(limit, **kwargs):
    """Split [0, 1] until boxes are narrower than 1/8, or the budget ends; record the widths."""
    seen = []

    def examine(low, high):
        seen.append((high - low)[:, 0].copy())
        index = np.flatnonzero((high - low)[:, 0] > 0.125)
        keys = np.concatenate([low[index, 0], low[index, 0]])
        return index, np.zeros(len(index), dtype=int), keys
    rest = branch_and_bound(np.array([[0.0]]), np.array([[1.0]]), examine, 2, limit, **kwargs)
    return rest, seen


def test_a_complete_search_examines_every_box_once():
    """With budget to spare the loop ends with nothing pending: 1 + 2 + 4 + 8 boxes examined."""
    (low, high, evaluated), seen = _interval_search(100)
    assert len(low) == 0 and len(high) == 0 and evaluated == 15
    assert sum(len(widths) for widths in seen) == 15
    assert max(len(widths) for widths in seen) <= 2


def test_the_budget_leaves_boxes_pending():
    """A budget of 4 examines exactly 4 boxes; the unexamined ones returned tile [0, 1]."""
    (low, high, evaluated), _ = _interval_search(4)
    # 1 box, then its 2 halves, then 1 of the 4 quarters (the budget): 3 quarters, 2 eighths.
    assert evaluated == 4 and len(low) == 5
    assert np.isclose(np.sum(high - low), 1.0)


def test_stop_ends_the_search_early():
    """stop() is asked before each batch: a stop after the first batch leaves its halves."""
    calls = []
    (low, _, evaluated), _ = _interval_search(100, stop=lambda: bool(calls.append(1)) or
                                              len(calls) > 1)
    assert evaluated == 1 and len(low) == 2


def test_keys_order_the_pending_boxes():
    """With stored keys the lowest key goes first; a priority function orders likewise."""
    order_by_keys, order_by_function = [], []

    def by_keys(low, high):
        order_by_keys.append(low[:, 0].copy())
        index = np.flatnonzero((high - low)[:, 0] > 0.25)
        keys = -np.concatenate([low[index, 0], high[index, 0]])
        return index, np.zeros(len(index), dtype=int), keys

    def by_function(low, high):
        order_by_function.append(low[:, 0].copy())
        index = np.flatnonzero((high - low)[:, 0] > 0.25)
        return index, np.zeros(len(index), dtype=int), None
    branch_and_bound(np.array([[0.0]]), np.array([[1.0]]), by_keys, 1, 100,
                     keys=np.zeros(1), sort_every_batch=True)
    branch_and_bound(np.array([[0.0]]), np.array([[1.0]]), by_function, 1, 100,
                     priority=lambda low, high: -high[:, 0])
    # Keys -low/-high of the parent: the upper half (key -high) goes first.
    assert [float(b[0]) for b in order_by_keys[:3]] == [0.0, 0.5, 0.75]
    assert [float(b[0]) for b in order_by_function[:3]] == [0.0, 0.5, 0.75]
