"""Argument groups that many kernel functions share, each group's types written once.

A kernel function's arguments fall in groups (``# Model:``, ``# State in:``, ``# out:``), and many
functions share a group: every term of one kind takes that kind's state arguments (the protocol of
particledyn/fused.py), every walk over one spring layout its model arrays. :func:`signature` gives
a function the types of its arguments from such groups (name -> Warp type, in order), so a shared
group is written once; the function's ``def`` still names every argument, in the groups' order
(checked when it is decorated). Warp reads a function's argument types from its annotations: the
compiled code is the code of the same function with the types written in its ``def``.

    @wp.func
    @signature(model=CSR_SPRINGS, state=PRODUCT_STATE)
    def spring_jacobian_product(offsets, other, cls, ks, kd, rest, i, x, v, p, xi, vi, pi, kx, kv):
        ...

A family of kernels whose arguments recur by name (the fused solver kernels: ``x_in``, ``flag``,
``h``, ...) types them by name instead (:func:`named`, from the family's vocabulary: each name one
thing in every kernel that takes it); the ``def`` keeps its groups' comments and names, and the types
of a kernel's own arguments.
"""

from typing import Any

import warp as wp

__all__ = ["signature", "named", "PARTICLE_STATE", "PRODUCT_STATE", "DIAGONAL_STATE", "PRODUCT_DIAGONAL_STATE",
           "SCATTER_STATE", "SCATTER_OUT", "JACOBIAN_SCATTER_STATE", "JACOBIAN_SCATTER_OUT", "ENERGY_STATE",
           "ENERGY_OUT", "INCIDENT_SLOTS", "REFERENCE", "COLLIDERS", "CONTACT_STATE", "RESPOND_STATE"]


def signature(model: dict | None = None, state: dict | None = None, out: dict | None = None):
    """Annotates a function's arguments with the types of the groups ``model``, ``state``, ``out``
    (each name -> type, in order; the function's arguments are the groups' names in that order).

    Raises:
        TypeError: The function's argument names are not the groups' names, in order.
    """
    groups = [g for g in (model, state, out) if g]
    types = {name: t for g in groups for name, t in g.items()}

    def decorate(func):
        code = func.__code__
        names = code.co_varnames[:code.co_argcount]
        if names != tuple(types) or sum(len(g) for g in groups) != len(types):
            raise TypeError(f"{func.__qualname__} takes ({', '.join(names)}), its argument groups give "
                            f"({', '.join(n for g in groups for n in g)})")
        # (a copy of each array type per function, as each def writes its own)
        func.__annotations__ = {name: _copy(t) for name, t in types.items()}
        return func

    return decorate


def named(types: dict):
    """Annotates each argument that its ``def`` leaves untyped with the type its name has in ``types``:
    the vocabulary of a family of kernels (each name one thing in all of them: ``x_in`` the state's
    positions, ``flag`` the watchdog's flag, ...), so each name's type is written once for the family;
    an argument of one kernel alone keeps its type in its ``def``.

    Raises:
        TypeError: An untyped argument that ``types`` does not name.
    """

    def decorate(func):
        code = func.__code__
        names = code.co_varnames[:code.co_argcount]
        own = func.__annotations__
        missing = [n for n in names if n not in own and n not in types]
        if missing:
            raise TypeError(f"{func.__qualname__}: no type for {', '.join(missing)}")
        func.__annotations__ = {n: own[n] if n in own else _copy(types[n]) for n in names}
        return func

    return decorate


def _array():
    return wp.array(dtype=Any)


def _copy(t):
    """An array type's own copy (another type: itself)."""
    return wp.array(dtype=t.dtype, ndim=t.ndim) if isinstance(t, wp.array) else t


#: A "particle" term's state: particle i, the state arrays, its position, velocity, mass, the time.
PARTICLE_STATE = {"i": int, "x": _array(), "v": _array(), "xi": Any, "vi": Any, "m": Any, "t": Any}

#: A "jacobian_product" term's state: (kx df/dx + kv df/dv) p at particle i.
PRODUCT_STATE = {"i": int, "x": _array(), "v": _array(), "p": _array(), "xi": Any, "vi": Any, "pi": Any,
                 "kx": Any, "kv": Any}

#: A "jacobian_diagonal" term's state: the diagonal block of kx df/dx + kv df/dv at particle i.
DIAGONAL_STATE = {"i": int, "x": _array(), "v": _array(), "xi": Any, "vi": Any, "kx": Any, "kv": Any}

#: The state of a term giving the product (kx, kv) and the diagonal block (dkx, dkv) at once.
PRODUCT_DIAGONAL_STATE = {**PRODUCT_STATE, "dkx": Any, "dkv": Any}

#: A "scatter" term's state (CPU): element e, the state arrays, the time; it adds into SCATTER_OUT's f.
SCATTER_STATE = {"e": int, "x": _array(), "v": _array(), "t": Any}
SCATTER_OUT = {"f": _array()}

#: A Jacobian scatter term's state (CPU): element e's J (p_a - p_b) with (kx, kv), added into acc.
JACOBIAN_SCATTER_STATE = {"e": int, "x": _array(), "v": _array(), "p": _array(), "kx": Any, "kv": Any}
JACOBIAN_SCATTER_OUT = {"acc": _array()}

#: A potential-energy kernel's state and output (a force's ``potential_energy``): the positions, and
#: one energy [J] per element or particle.
ENERGY_STATE = {"x": _array()}
ENERGY_OUT = {"e_out": _array()}

#: An n-ary force's element slots incident to each particle (a CSR: particle i's slots are
#: slots[offsets[i] : offsets[i+1]], slot s of element s // arity), what its gathers walk.
INCIDENT_SLOTS = {"offsets": wp.array(dtype=wp.int32), "slots": wp.array(dtype=wp.int32)}


#: The reference path's vocabulary (for :func:`named`; the module-level kernels of
#: kernels/system.py, watchdog.py and the solvers' reference kernels, generic over precision): each name
#: one thing in every kernel that takes it. Per particle: the model's ``mass``, ``inv_mass``, ``free``
#: (1, or 0 where nailed); the state ``x``, ``v`` (``x0``, ``v0`` at a step's start, ``x_1``, ``v_1`` a
#: step before), the forces ``f``, a velocity change ``dv``, a direction ``p``, Jacobian diagonal blocks
#: ``diag``; a flat state ``y`` (``y0``, ``y1`` a step's ends) and an embedded pair's stages ``k`` (one row
#: a stage); ``*_out`` what a kernel writes. Scalars: ``h`` the step [s], ``beta`` BDF2's 2h/3, ``kv`` a
#: velocity update's factor, ``limit`` the watchdog's bound, ``atol``, ``rtol`` the error tolerances.
REFERENCE = {**{name: _array() for name in (
    "mass", "inv_mass", "free", "x", "v", "f", "dv", "p", "diag", "x0", "v0", "x_1", "v_1", "y", "y0", "y1",
    "f_out", "x_out", "v_out", "a_out", "a0_out", "xdot_out", "vdot_out", "q_out", "b_out", "w_out", "e_out",
    "pinv_out", "out")}, "k": wp.array2d(dtype=Any), **dict.fromkeys(("h", "beta", "kv", "limit", "atol", "rtol"), Any)}


#: The colliders' vocabulary (for :func:`named`; kernels/colliders.py and the shapes' kernels): the
#: reference path's names, the planes' model (per plane: a point ``points``, a unit normal ``normals``,
#: ``restitution``, ``friction``; the contact band ``eps`` [m] and ``eps_v`` [m/s], the response's
#: ``sweeps``), a shape's parameter struct ``s``, the state at a step's start ``x_start``, ``v_start``
#: and its applied acceleration ``a_start``; the step ``dt`` [s] and the time ``t`` [s].
COLLIDERS = {**REFERENCE, **{name: _array() for name in (
    "points", "normals", "restitution", "friction", "x_start", "v_start", "a_start")},
    **dict.fromkeys(("eps", "eps_v", "sweeps", "s", "dt", "t"), Any)}

#: A "contact" term's state (particledyn/fused.py: particle i at xi, vi under the applied force f, its
#: inverse mass inv_m; free 1 or 0 where nailed).
CONTACT_STATE = {"i": int, "xi": Any, "vi": Any, "f": Any, "inv_m": Any, "free": Any}

#: A "respond" term's state (particledyn/fused.py: after a step, from its start x0, v0 and applied
#: acceleration a0, the end of the step xi, vi before the response; free 1 or 0 where nailed; dt [s]).
RESPOND_STATE = {"i": int, "x0": Any, "v0": Any, "a0": Any, "xi": Any, "vi": Any, "free": Any, "dt": Any}
