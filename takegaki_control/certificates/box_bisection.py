"""The certificates' branch-and-bound: boxes examined in batches, the undecided ones halved.

One loop serves the (3-40) certificate (:mod:`pd_certificate`: prove W + d2V/dx2
> 0 box by box) and the §3.5 region (:mod:`region_of_attraction`: bound min V0
on the box faces); each supplies what examining a box means.
"""

import numpy as np


def bisect_boxes(low, high, axis):
    """Split each box [low_i, high_i] at the middle of its ``axis[i]``.

    Args:
        low, high: (k, n) lower and upper corners.
        axis: (k,) axis to split per box.

    Returns:
        tuple: (halves_low, halves_high), (2k, n): the k lower halves, then
        the k upper halves, in the order of the input boxes.
    """
    rows = np.arange(len(low))
    middle = 0.5 * (low[rows, axis] + high[rows, axis])
    lower_high = high.copy()
    lower_high[rows, axis] = middle
    upper_low = low.copy()
    upper_low[rows, axis] = middle
    return np.concatenate([low, upper_low]), np.concatenate([lower_high, high])


def branch_and_bound(low, high, examine, batch, max_boxes, priority=None, keys=None,
                     sort_every_batch=False, stop=None):
    """Examine boxes in batches of at most ``batch``, halving those ``examine`` leaves open.

    The pending boxes are taken first in, first out, or lowest key first:
    keys come from ``priority`` (a function of the boxes) or are stored per
    box (``keys`` for the initial boxes, ``examine``'s third result for the
    halves of the boxes it splits).

    Args:
        low, high: (k, n) corners of the initial boxes.
        examine: ``examine(batch_low, batch_high) -> (index, axis, child_keys)``:
            the rows of the batch to bisect, the axis to halve for each of them,
            and (stored keys only) the keys of their halves, lower halves first
            (``2 len(index)``); it records whatever it decided about the others.
        batch: Largest number of boxes per call of ``examine``.
        max_boxes: Budget: the search stops once this many boxes were examined.
        priority: ``priority(low, high) -> keys`` of pending boxes, or None.
        keys: (k,) stored keys of the initial boxes, or None.
        sort_every_batch: Sort the pending boxes before every batch; else only
            when they do not all fit in it.
        stop: ``stop() -> bool``, asked before each batch: end the search early.

    Returns:
        tuple: (pending_low, pending_high, evaluated): the boxes left
        unexamined (empty when the search completed) and how many were examined.
    """
    evaluated = 0
    while len(low):
        take = min(batch, max_boxes - evaluated, len(low))
        if take <= 0 or (stop is not None and stop()):
            break
        ordered = priority is not None or keys is not None
        if ordered and (sort_every_batch or take < len(low)):
            order = np.argsort(priority(low, high) if keys is None else keys, kind='stable')
            low, high = low[order], high[order]
            keys = None if keys is None else keys[order]
        batch_low, batch_high = low[:take], high[:take]
        low, high = low[take:], high[take:]
        keys = None if keys is None else keys[take:]
        evaluated += take
        index, axis, child_keys = examine(batch_low, batch_high)
        if len(index):
            halves_low, halves_high = bisect_boxes(batch_low[index], batch_high[index], axis)
            low = np.concatenate([low, halves_low])
            high = np.concatenate([high, halves_high])
            if keys is not None:
                keys = np.concatenate([keys, child_keys])
    return low, high, evaluated
