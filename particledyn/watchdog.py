"""The watchdog: a blow-up found and reported the same way on both paths.

A blow-up is a free particle's state component that is NaN, infinite or beyond the system's
``blowup_limit`` (kernels/watchdog.py holds the criterion). The reference path checks the state
between steps (``system.check_finite``, through :func:`first_blown_up`); the fast path's step
kernels check each particle as they write it and raise a device flag that the stepper reads once
per run. Either way the error is :func:`blowup_error`'s, and the system is left at the last good
state (:class:`GoodState` on the reference path; the stepper's other buffer on the fast path).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import warp as wp

from .errors import InstabilityError
from .kernels import watchdog as kernels
from .kernels.modules import typed_launch

__all__ = ["NO_BLOWUP", "GoodState", "beyond_at_start", "blown_up_component", "blowup_error", "first_blown_up",
           "singular_field"]

#: The watchdog flag's value while nothing blew up.
NO_BLOWUP = kernels.NO_BLOWUP


@dataclass
class GoodState:
    """The state the watchdog last found good (the reference path's restore point).

    Attributes:
        y: A copy of the phase-space state, shape [dim].
        time: Its time [s].
        step: Its step count.
        key: The system's (state_version, step_count, time) when it was taken: equal while the
            system's state is still this one.
    """

    y: wp.array
    time: float = 0.0
    step: int = 0
    key: tuple | None = None


def first_blown_up(free: wp.array, x: wp.array, v: wp.array, limit, scratch: wp.array) -> int | None:
    """The smallest free particle whose position or velocity blew up, or None (synchronizes).

    Args:
        free: 1 for a free particle, 0 for a nailed one, shape [particle_count].
        x, v: Positions [m] and velocities [m/s], vec3 arrays of shape [particle_count].
        limit: The blow-up limit, as the system's scalar type.
        scratch: An int32 device array of shape [1] (overwritten).
    """
    scratch.fill_(NO_BLOWUP)
    typed_launch(kernels.find_blown_up, dim=x.shape[0], inputs=[free, x, v, limit], outputs=[scratch],
              device=x.device)
    particle = int(scratch.numpy()[0])
    return None if particle == NO_BLOWUP else particle


def blown_up_component(x: wp.array, v: wp.array, particle: int, limit: float) -> tuple[str, float]:
    """("position" or "velocity", the value) of particle's first component that is NaN, infinite or
    beyond ``limit`` (for :func:`blowup_error`)."""
    xs = x[particle : particle + 1].numpy()[0]
    vs = v[particle : particle + 1].numpy()[0]
    return next(((what, float(c)) for what, vec in (("position", xs), ("velocity", vs)) for c in vec
                 if not abs(c) <= limit), ("position", float(xs[0])))


def beyond_at_start(x: wp.array, v: wp.array, particle: int, limit: float) -> tuple[str, float] | None:
    """("position" or "velocity", the value) of particle's first component that is finite but beyond
    ``limit`` in the state ``x``, ``v`` (the one a step started from), or None: a start that the
    watchdog's criterion takes for a blow-up whatever the step."""
    what, value = blown_up_component(x, v, particle, limit)
    return (what, value) if math.isfinite(value) and not abs(value) <= limit else None


def singular_field(forces, x: wp.array, particle: int, colliders=(), v: wp.array | None = None,
                   t: float = 0.0, dt: float = 0.0) -> str | None:
    """What the first force singular near ``particle``'s position in ``x`` (its last good state, with the
    velocity in ``v`` at time ``t``) says of it (a field with softening 0, a user field not finite there:
    ``Force.singularity``), else the first collider that has no contact
    plane on the step from there (a user SDF without a normal: ``Collider.singularity``, given the
    velocity in ``v``, the time ``t`` [s] and step ``dt`` [s]), or None."""
    position = [float(c) for c in x[particle : particle + 1].numpy()[0]]
    velocity = [0.0] * 3 if v is None else [float(c) for c in v[particle : particle + 1].numpy()[0]]
    for force in forces:
        said = force.singularity(position, velocity, float(t))
        if said is not None:
            return said
    for collider in colliders:
        said = collider.singularity(position, velocity, float(t), float(dt))
        if said is not None:
            return said
    return None


def blowup_error(component: tuple[str, float], particle: int, *, step: int, time: float,
                 good: str, start: tuple[str, float] | None = None, limit: float | None = None,
                 singular: str | None = None) -> InstabilityError:
    """The error of a blow-up found after step ``step`` at ``time`` [s] in particle ``particle``.

    Args:
        component: :func:`blown_up_component` of the blown-up state.
        good: The last good state the system now holds, in words ("step k, t = ... s").
        start: :func:`beyond_at_start` of that state: the particle was beyond ``limit`` (the
            system's ``blowup_limit``) before the step, so a smaller dt cannot help.
        singular: :func:`singular_field` at the particle's last good position: a field singular there.
    """
    what, value = component
    if start is not None:
        advice = (f"its {start[0]} was already {start[1]!r} before the step, beyond system.blowup_limit = "
                  f"{limit:g} (a state beyond it counts as a blow-up): start the particle within it, use other "
                  f"units, or raise system.blowup_limit")
    elif singular is not None:
        advice = singular
    else:
        advice = "reduce dt (see system.max_stable_dt(solver)) or use a more stable solver"
    return InstabilityError(
        f"simulation blew up at step {step} (t = {time:.6g} s): particle {particle} has {what} component "
        f"{value!r}; the system holds the last good state ({good}); {advice}",
        step=step, time=time, particle=particle)
