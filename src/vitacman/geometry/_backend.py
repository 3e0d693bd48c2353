"""numpy <-> torch at the boundary of the geometry functions.

The math is written once, in torch. A function decorated with `numpy_io` accepts numpy arrays
(and lists, scalars) as well: numpy arrays are wrapped as tensors (zero-copy, dtype kept) and,
unless some input was a tensor, every tensor in the result (also inside tuples and
NamedTuples) is handed back as a numpy array. Torch in, torch out; anything else, numpy out.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import torch


def as_tensor(x: Any, dtype: torch.dtype | None = None) -> torch.Tensor:
    """A tensor view of `x` (numpy array, tensor, nested list or scalar)."""
    if isinstance(x, torch.Tensor):
        return x if dtype is None else x.to(dtype)
    array = np.asarray(x)
    if not (array.flags.writeable and array.flags.c_contiguous):
        array = np.array(array, order="C")  # (np.ascontiguousarray would turn 0-d into 1-d)
    tensor = torch.from_numpy(array)
    return tensor if dtype is None else tensor.to(dtype)


def float_dtype(*tensors: torch.Tensor) -> torch.dtype:
    """The floating dtype to compute in: float64 unless every input is float32 or lower."""
    for t in tensors:
        if t is not None and t.dtype == torch.float64:
            return torch.float64
    if all(t is None or t.dtype in (torch.float32, torch.float16, torch.bfloat16) for t in tensors):
        return torch.float32
    return torch.float64


def _to_numpy(value: Any) -> Any:
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().numpy()
    if isinstance(value, tuple) and hasattr(value, "_fields"):
        return type(value)(*(_to_numpy(v) for v in value))
    if isinstance(value, tuple):
        return tuple(_to_numpy(v) for v in value)
    return value


def _to_torch(value: Any) -> Any:
    return as_tensor(value) if isinstance(value, np.ndarray) else value


def numpy_io(fn):
    """Let a torch function take numpy arrays: numpy in, numpy out."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        out = fn(*(_to_torch(a) for a in args), **{k: _to_torch(v) for k, v in kwargs.items()})
        if any(isinstance(a, torch.Tensor) for a in (*args, *kwargs.values())):
            return out
        return _to_numpy(out)

    return wrapper
