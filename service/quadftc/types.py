"""The array type passed between the layers: a float64 numpy array of any shape.

The bottom of the package: it imports only numpy, so every layer may use it.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

# Shapes are not part of numpy's static types; each use says its shape in words, e.g. "(4,)".
FloatArray = npt.NDArray[np.float64]
