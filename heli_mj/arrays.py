"""Argument checks shared by the models, plants and controllers."""

from __future__ import annotations

import numpy as np

from heli_mj.errors import InputError


def batch_array(name: str, value: object, width: int, n: int | None = None) -> np.ndarray:
    """Return ``value`` as a C-contiguous float64 array of shape ``(N, width)``.

    Raises:
      InputError: on a wrong shape, a batch size other than ``n`` or a NaN/inf entry.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be an array of numbers of shape (N, {width}), got {value!r:.80}") from None
    if arr.ndim != 2 or arr.shape[1] != width:
        raise InputError(f"{name} must have shape (N, {width}), got {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise InputError(f"{name} must have shape ({n}, {width}) for this batch, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise InputError(f"{name} holds a non-finite value at row {bad[0]}, column {bad[1]}")
    return np.ascontiguousarray(arr)
