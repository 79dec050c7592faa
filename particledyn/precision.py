"""Precision handling: the scalar, vector and matrix Warp types of a system."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from .errors import SceneError

__all__ = ["Precision", "resolve_precision", "resolve_device"]


@dataclass(frozen=True)
class Precision:
    """The types that go with one floating-point precision."""

    name: str
    scalar: type
    vec3: type
    mat33: type
    sym33: type  # a symmetric 3x3 matrix as its upper triangle (xx, xy, xz, yy, yz, zz)
    np_dtype: type
    eps: float  # machine epsilon


_PRECISIONS = {
    "float32": Precision("float32", wp.float32, wp.vec3f, wp.mat33f, wp.types.vector(6, wp.float32), np.float32,
                         float(np.finfo(np.float32).eps)),
    "float64": Precision("float64", wp.float64, wp.vec3d, wp.mat33d, wp.types.vector(6, wp.float64), np.float64,
                         float(np.finfo(np.float64).eps)),
}


def resolve_precision(precision: str | Precision) -> Precision:
    """Returns the :class:`Precision` named ``"float32"`` or ``"float64"``."""
    if isinstance(precision, Precision):
        return precision
    try:
        return _PRECISIONS[str(precision)]
    except KeyError:
        raise SceneError(f"unknown precision {precision!r} (choose float32 or float64)") from None


def resolve_device(device) -> wp.Device:
    """Returns the Warp device for ``"cpu"``, ``"cuda"`` or ``"cuda:N"``, or raises SceneError.
    Starts Warp quietly if nothing has started it yet (see :mod:`particledyn.quiet`)."""
    from .quiet import start_quietly

    start_quietly()
    try:
        return wp.get_device(device)
    except Exception:
        names = ", ".join(d.alias for d in wp.get_devices())
        raise SceneError(f"device {device!r} is not available (available: {names})") from None
