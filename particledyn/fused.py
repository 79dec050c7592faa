"""The fast path's building blocks: force and collider terms that generated kernels compose.

A force (or collider) supplies its physics once, as ``@wp.func`` terms; its own reference kernel
(the Witkin loop's "accumulate" phase) and the fused kernels generated per (force set, solver,
precision) both call the same functions, so no force law exists twice.

A :class:`Term` is one such function with the model parameters it needs. The generated code
calls ``term.func(<params in order>, <the kind's state arguments>)``; the state arguments of each
kind are fixed:

- ``"particle"``: ``(i: int, x: array(vec3), v: array(vec3), xi: vec3, vi: vec3, m: scalar, t: scalar)``
  returns the force [N] on particle ``i`` (``x``, ``v`` are the whole state being evaluated,
  ``xi``, ``vi`` its own entries, ``m`` its mass, ``t`` the time).
- ``"contact"``: ``(i: int, xi: vec3, vi: vec3, f: vec3, inv_m: scalar, free: scalar)`` returns the
  force after the collider's contact forces (Witkin's F' = F_T, friction).
- ``"respond"``: ``(i: int, x0: vec3, v0: vec3, a0: vec3, xi: vec3, vi: vec3, free: scalar, dt: scalar)``
  returns ``(x, v)`` after the collider's response to a step of ``dt`` that started at ``(x0, v0)``
  with applied (non-contact) acceleration ``a0``.
- ``"scatter"`` (CPU kernels, whose launches run on one thread): ``(e: int, x: array(vec3),
  v: array(vec3), t: scalar, f: array(vec3))`` adds element ``e``'s forces into ``f``; ``count``
  elements. A force with a scatter term computes each element once there, where a per-particle
  gather computes each pair twice.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Param", "Term"]


@dataclass(frozen=True)
class Param:
    """One model parameter of a term: a name, the Warp type of the generated argument, a value.

    Args:
        name: An identifier, unique within its term.
        dtype: The Warp type of the argument: an array type (``wp.array(dtype=wp.int32)``), a
            scalar (``wp.float32``) or a vector type (``wp.vec3f``).
        value: The device array or the value passed.
    """

    name: str
    dtype: object
    value: object


@dataclass(frozen=True)
class Term:
    """A ``@wp.func`` of one of the kinds above and the parameters it takes first."""

    func: object
    params: tuple = field(default_factory=tuple)
    kind: str = "particle"
    count: int = 0
