"""The ``njit`` decorator of the compiled kernels (numba), or a plain-Python stand-in.

numba is pinned in requirements.txt; kernels are compiled once and cached on
disk. Without numba the same kernel code runs as plain Python.
"""

from typing import Any

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a pinned dependency
    def njit(*args: Any, **kwargs: Any) -> Any:
        """Stand-in decorator: run the kernel as plain Python."""
        if args and callable(args[0]):
            return args[0]
        return lambda function: function

__all__ = ['njit']
