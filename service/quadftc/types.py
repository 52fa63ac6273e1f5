"""The array type passed between the layers: a float64 numpy array of any shape.

The bottom of the package: it imports only numpy, so every layer may use it.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

# Shapes are not part of numpy's static types; each use says its shape in words, e.g. "(4,)".
FloatArray = npt.NDArray[np.float64]


def readonly_vector(value: npt.ArrayLike, n: int, name: str) -> FloatArray:
    """A read-only float copy of `value` with n elements: what the frozen samples hold, so that no
    holder of a sample can change it under another."""
    arr = np.array(value, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have {n} elements, got shape {np.shape(value)}")
    arr.flags.writeable = False
    return arr
