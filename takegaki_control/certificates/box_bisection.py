"""Halving boxes along one axis each, the step of the certificates' branch-and-bound."""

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
