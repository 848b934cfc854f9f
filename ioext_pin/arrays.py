"""Array type aliases for annotations (numpy.typing), shared by the whole package."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["FloatArray"]

#: A numpy array of float64 (shape and units are stated where it is used).
FloatArray = NDArray[np.float64]
