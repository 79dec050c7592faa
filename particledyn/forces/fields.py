"""Position-, velocity- and time-dependent force fields acting on every particle."""

from __future__ import annotations

import typing

import numpy as np
import warp as wp

from .. import validate
from ..errors import SceneError
from ..kernels.forces import fields as kernels
from ..kernels.modules import typed_launch
from ..fused import Param, Term
from .base import Force
from .drag import ViscousForce

__all__ = ["Field", "Wind", "Attractor", "Vortex"]


_F32 = (wp.vec3f, wp.float32)
_F64 = (wp.vec3d, wp.float64)


def _written_for(fn) -> tuple | None:
    """The (vec3, scalar) types a user field function was annotated with, or None if generic."""
    x_type = fn.input_types.get("x", next(iter(fn.input_types.values()), typing.Any))
    if x_type is typing.Any:
        return None
    if x_type in (wp.vec3f,):
        return _F32
    if x_type in (wp.vec3d,):
        return _F64
    raise SceneError(f"field function {fn.key!r} must take (x: vec3, v: vec3, t: float) or typing.Any "
                     f"arguments, got {x_type}")


_FIELD_TERMS: dict = {}


class Field(Force):
    """A user force field: ``fn`` is a ``@wp.func (x, v, t) -> vec3`` giving the force [N].

    Annotate the arguments with ``typing.Any`` for a field that runs in the system's precision
    (float32 or float64); a function annotated ``wp.vec3`` / ``float`` computes in float32, and in
    a float64 system its inputs and result are cast. Mixed annotations (``x: typing.Any, t: float``)
    are refused in a system whose precision they do not match (the time would be cut to float32).

    Example::

        @wp.func
        def swirl(x: wp.vec3, v: wp.vec3, t: float):
            return wp.vec3(-x[2], 0.0, x[0]) * wp.sin(t)

        b.add_force(pd.Field(swirl))
    """

    name = "field"
    reads_time = True  # (its function's t)

    def __init__(self, fn):
        if not isinstance(fn, wp.Function):
            raise SceneError(f"Field needs a @wp.func (x, v, t) -> vec3, got {fn!r}")
        if len(fn.input_types) != 3:
            raise SceneError(f"field function {fn.key!r} must take three arguments (x, v, t), "
                             f"it takes {len(fn.input_types)}")
        self.fn = fn
        self.name = f"field:{fn.key}"

    def _bind(self, system):
        written = _written_for(self.fn)
        cast = None if written is None or written[0] is system.precision.vec3 else written
        vec_t, scalar_t = written or (system.precision.vec3, system.precision.scalar)
        validate.argument_types(self.fn, [vec_t, vec_t, scalar_t], "field function", system.precision)
        returned = validate.returned_types(self.fn, [vec_t, vec_t, scalar_t])  # (a scalar: broadcast to 3)
        if returned is not None and not (len(returned) == 1 and getattr(returned[0], "_shape_", None) == (3,)):
            raise SceneError(f"field function {self.fn.key!r} must return a vec3 force [N], it returns "
                             f"{validate.type_names(returned)}")
        key = (self.fn, cast)
        if key not in _FIELD_TERMS:  # one term per (function, cast), for every Field of it
            _FIELD_TERMS[key] = kernels.make_field_term(self.fn, cast)
        self._term = _FIELD_TERMS[key]
        self._precision = system.precision

    def singularity(self, x, v=None, t: float = 0.0) -> str | None:
        """The function's force where it is not finite (NaN or inf: ``x / |x|`` at the origin) at the
        particle's last good position ``x`` [m], velocity ``v`` and time ``t`` (its force made the particle's
        state NaN there, which no dt avoids), or None."""
        prec = getattr(self, "_precision", None)
        if prec is None:
            return None
        v = np.zeros(3) if v is None else v
        with np.errstate(all="ignore"):
            xs = np.asarray([x], dtype=np.float64).astype(prec.np_dtype)
            vs = np.asarray([v], dtype=np.float64).astype(prec.np_dtype)
        force = wp.empty(1, dtype=prec.vec3, device="cpu")
        typed_launch(kernels.field_probe(self._term), dim=1,
                     inputs=[wp.array(xs, dtype=prec.vec3, device="cpu"), wp.array(vs, dtype=prec.vec3, device="cpu"),
                             prec.scalar(t)], outputs=[force], device="cpu")
        f = force.numpy()[0].astype(np.float64)
        if np.isfinite(f).all():
            return None
        at = ", ".join(f"{c:.6g}" for c in xs[0])
        return (f"{self.name} returned the force ({', '.join(f'{c:.6g}' for c in f)}) N at x = ({at}) m, t = {t:.6g} s: "
                f"a force that is not finite there makes the particle's state NaN, which no dt avoids; make the "
                f"field finite wherever particles can be (a softening, a guard at its singular points)")

    def particle_terms(self, system):
        return [Term(self._term)]


class Wind(ViscousForce):
    """Uniform wind: linear air drag relative to moving air, f = c (w - v).

    Args:
        velocity: Wind velocity w [m/s].
        coefficient: c [N s/m].
    """

    name = "wind"
    _coefficient_name = "coeff"  # linear air drag: the Jacobian of viscous drag with k = c

    def __init__(self, velocity, coefficient: float = 1.0):
        self.velocity = validate.vec3(velocity, "wind velocity")
        self.coefficient = validate.non_negative(coefficient, "wind coefficient")

    @property
    def _coefficient(self) -> float:
        return self.coefficient

    def _bind(self, system):
        p, dev = system.precision, system.device
        self._w = wp.array([self.velocity], dtype=p.vec3, device=dev)
        self._c = wp.array([self.coefficient], dtype=p.scalar, device=dev)

    def dissipates(self, system):
        """["wind"] for a coefficient c > 0 (the air takes energy, or gives it)."""
        return ["wind"] if self.coefficient > 0.0 else []

    def particle_terms(self, system):
        p = system.precision
        return [Term(kernels.wind_term, (Param("wind", wp.array(dtype=p.vec3), self._w),
                                         Param("coeff", wp.array(dtype=p.scalar), self._c)))]


def _singular(where: str, point, distance: float, name: str, law: str) -> str:
    """The watchdog's advice for a blow-up near a field's singular point or axis (softening 0)."""
    at = f"{where} {tuple(float(c) for c in point)}, where its field is singular (softening = 0: f ~ {law})"
    if distance == 0.0:
        return (f"the particle was on {at}: the force there is 0/0, which no dt avoids: give the {name} a "
                f"softening > 0")
    return (f"the particle was {distance:.3g} m from {at}: give the {name} a softening > 0, or reduce dt (see "
            f"system.max_stable_dt(solver))")


def _core_stiffness(field, system, power: int):
    """|s| / (2 eps^power) a particle: the stiffness bound of a softened field whose largest curvature (or
    Jacobian norm) is |s| / eps^power, halved as the system's 2 S_i / m_i doubles it; None for a field of
    strength 0 or softening 0 (singular: the watchdog names it when a particle meets it)."""
    s = abs(field.strength)
    if s == 0.0 or field.softening == 0.0:
        return None
    with np.errstate(over="ignore"):
        return np.full(system.particle_count, s / (2.0 * field.softening ** power))


def _core_damping_ratio(field):
    """0 for a softened field of some strength (its modes are undamped), None otherwise (no stiffness)."""
    return None if field.strength == 0.0 or field.softening == 0.0 else 0.0


class Attractor(Force):
    """A point attractor (softened inverse square): f = s (c - x) / (|c - x|^2 + eps^2)^(3/2).

    Args:
        center: Attracting point c [m].
        strength: s [N m^2]; negative repels.
        softening: eps [m], keeps the force finite at the center.
    """

    name = "attractor"

    def __init__(self, center, strength: float, softening: float = 0.05):
        self.center = validate.vec3(center, "attractor center")
        self.strength = validate.finite(strength, "attractor strength")
        self.softening = validate.non_negative(softening, "attractor softening")

    def _bind(self, system):
        p, dev = system.precision, system.device
        self._c = wp.array([self.center], dtype=p.vec3, device=dev)
        self._s = wp.array([self.strength], dtype=p.scalar, device=dev)
        self._eps = wp.array([self.softening], dtype=p.scalar, device=dev)

    def particle_terms(self, system):
        p = system.precision
        return [Term(kernels.attractor_term, (Param("center", wp.array(dtype=p.vec3), self._c),
                                              Param("strength", wp.array(dtype=p.scalar), self._s),
                                              Param("softening", wp.array(dtype=p.scalar), self._eps)))]

    def singularity(self, x, v=None, t: float = 0.0) -> str | None:
        """With softening 0, what a blow-up of a particle last at ``x`` [m] owes to the field's singular
        center (for the watchdog's message); None when softened."""
        if self.softening != 0.0:
            return None
        return _singular("the attractor's center", self.center, float(np.linalg.norm(np.subtract(x, self.center))),
                         "attractor", "1/r^2")

    def stiffness_bound(self, system):
        """|s| / (2 eps^3) a particle: the Hessian of the softened potential has no eigenvalue beyond |s| / eps^3 (its
        value at the center; the radial one, s (eps^2 - 2 r^2) / (r^2 + eps^2)^(5/2), and the tangential ones,
        s / (r^2 + eps^2)^(3/2), are smaller elsewhere), halved as the system's 2 S_i / m_i doubles it. Softening 0:
        None (no bound: the field is singular, which the watchdog names when a particle meets it)."""
        return _core_stiffness(self, system, 3)

    def stiffness_damping_ratio(self, system):
        """0: the field's modes are undamped (softened; an unsoftened one reports no stiffness)."""
        return _core_damping_ratio(self)

    def potential_energy(self, system, x):
        # E = -s / sqrt(|c - x|^2 + eps^2): the attractor is conservative
        e = system.scratch_scalars("energy", system.particle_count)
        typed_launch(kernels.attractor_energy, dim=system.particle_count,
                  inputs=[self._c, self._s, self._eps, system.free, x], outputs=[e], device=system.device)
        return system.sum(e)


class Vortex(Force):
    """A vortex about an axis through ``center``: f = s (a x r) / (|r_perp|^2 + eps^2), r = x - c.

    Args:
        center: A point on the axis [m].
        axis: Axis direction (normalized here).
        strength: s [N m].
        softening: eps [m].
    """

    name = "vortex"

    def __init__(self, center, axis=(0.0, 1.0, 0.0), strength: float = 1.0, softening: float = 0.05):
        self.center = validate.vec3(center, "vortex center")
        axis = validate.vec3(axis, "vortex axis", nonzero=True)
        with np.errstate(over="ignore", under="ignore"):  # (components near float64's limits: refused below)
            length = float(np.linalg.norm(axis))
        if not (np.isfinite(length) and length > 0.0):  # 1e-300 gave an inf axis, 1e300 a zero one (no force)
            raise SceneError(f"vortex axis must have a finite, non-zero length, got {tuple(float(c) for c in axis)}")
        self.axis = axis / length
        self.strength = validate.finite(strength, "vortex strength")
        self.softening = validate.non_negative(softening, "vortex softening")

    def _bind(self, system):
        p, dev = system.precision, system.device
        self._c = wp.array([self.center], dtype=p.vec3, device=dev)
        self._a = wp.array([self.axis], dtype=p.vec3, device=dev)
        self._s = wp.array([self.strength], dtype=p.scalar, device=dev)
        self._eps = wp.array([self.softening], dtype=p.scalar, device=dev)

    def singularity(self, x, v=None, t: float = 0.0) -> str | None:
        """With softening 0, what a blow-up of a particle last at ``x`` [m] owes to the field's singular
        axis (for the watchdog's message); None when softened."""
        if self.softening != 0.0:
            return None
        r = np.subtract(x, self.center)
        off_axis = float(np.linalg.norm(r - np.dot(r, self.axis) * self.axis))
        return _singular("the vortex's axis through", self.center, off_axis, "vortex", "1/r")

    def stiffness_bound(self, system):
        """|s| / (2 eps^2) a particle: the Jacobian of f = s (a x r) / (rho^2 + eps^2) (rho: the distance from the
        axis) is s [a x] / D - 2 s (a x r) r_perp^T / D^2, D = rho^2 + eps^2, whose singular values are |s| / D and
        |s (eps^2 - rho^2)| / D^2 <= |s| / D (and 0 along the axis): its norm is at most |s| / eps^2, on the axis,
        halved as the system's 2 S_i / m_i doubles it. Softening 0: None (no bound: the axis is singular, which the
        watchdog names when a particle meets it)."""
        return _core_stiffness(self, system, 2)

    def stiffness_damping_ratio(self, system):
        """0: the field's modes are undamped (softened; an unsoftened one reports no stiffness)."""
        return _core_damping_ratio(self)

    def particle_terms(self, system):
        p = system.precision
        return [Term(kernels.vortex_term, (Param("center", wp.array(dtype=p.vec3), self._c),
                                           Param("axis", wp.array(dtype=p.vec3), self._a),
                                           Param("strength", wp.array(dtype=p.scalar), self._s),
                                           Param("softening", wp.array(dtype=p.scalar), self._eps)))]
