"""Input checks: the one validation layer of particledyn.

Every check of user input lives here, raises :class:`~particledyn.SceneError` (a ``ValueError``)
naming the item and its value, and is vectorized (NumPy over whole arrays, no Python loop over
particles or springs). ``what`` names the item in the message: ``"drag coefficient"`` gives
``drag coefficient must be finite and >= 0, got -1.0``.

Types are strict, never coerced: an index or a count is an integer (a float, even ``2.0``, a bool
or a string is refused: ``nail(1.5)`` must not nail particle 1, ``nail(True)`` not particle 1); a
flag is ``True`` or ``False`` (the string ``"false"`` is not); a number is an ``int`` or a
``float`` (Python or NumPy), never a bool or a string; integers beyond int64 are refused (TOML
and Python integers are unbounded).

Which layer checks what (so that no message is written twice):

- **Builder, at add time** (``add_particles``, ``add_springs``, ``add_cloth_grid``, ``nail``,
  ``add_plane``, ...): every argument's type and shape, index ranges against the particles added
  so far, parameters that need no other part of the scene (stiffness >= 0, spacing > 0), and the
  memory a requested size needs (:func:`memory`), before anything is allocated.
- **Builder, at build**: what only the whole scene or the precision knows: masses against nails,
  finite positions and velocities (named by global particle index), every value within the
  precision's range (:func:`in_range`: 1e39 does not fit float32), coordinates that the precision
  resolves at the scene's shortest spring (:func:`resolution`), the total memory.
- **Force and collider constructors** (``Gravity(g)``, ``Drag(k)``, ``Planes.add``, ...): their own
  parameters, since a force is an object in its own right and is made before any builder sees it.
- **``Force.validate(particle_count)``**: only what a hand-built force needs and its constructor
  cannot know, the particles it refers to (``Springs(ends, ...)`` made without a builder); for
  forces the builder made, these checks pass by construction.
- **Scene files** (``scenefile.py``): the TOML's structure, key names and value types (a TOML
  integer where a count goes, a boolean where a flag goes), mapping each key to a builder call,
  whose checks give the values' messages (prefixed with the file and the table).
- **The system between steps** (``nail``, ``unnail``, ``set_state``): the same functions.
"""

from __future__ import annotations

import difflib
import functools
import inspect
import math
import os
import re

import numpy as np

from .errors import SceneError

__all__ = ["short", "is_number", "is_integer", "number", "finite", "scalar", "non_negative", "positive", "boolean",
           "count", "vec3", "vec3s", "reals", "element_table", "each", "indices", "elements", "in_range", "item_error",
           "resolution", "step_resolution", "clock_resolution", "RESOLUTION", "counts", "world_counts",
           "MAX_PARTICLES", "MAX_SPRINGS", "MAX_SLOTS", "memory", "physical_memory", "PARTICLE_BYTES", "SPRING_BYTES",
           "DEVICE_PARTICLE_SCALARS", "DEVICE_SPRING_BYTES", "finite_state", "time_step", "step_in_range",
           "steps_in_range", "instance", "solver", "system", "collider", "entity_name", "path", "state_values",
           "argument_types", "keywords"]

_INT64 = np.iinfo(np.int64)


def _keyword_names(fn) -> list[str]:
    return [p.name for p in inspect.signature(fn).parameters.values()
            if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name != "self"]


def keywords(passes_to=None):
    """Decorator: a keyword argument the function does not take is a SceneError naming the function,
    the keyword (with a near miss) and the accepted ones (was Python's TypeError, naming whichever
    ``__init__`` the ``**options`` reached). ``passes_to``: a callable returning the function that the
    decorated one's ``**options`` go on to (looked up at the first call: no import cycle)."""
    def wrap(fn):
        name = fn.__qualname__.removesuffix(".__init__")
        accepted = None

        @functools.wraps(fn)
        def checked(*args, **kwargs):
            nonlocal accepted
            if accepted is None:
                names = _keyword_names(fn) + (_keyword_names(passes_to()) if passes_to else [])
                accepted = list(dict.fromkeys(names))
            unknown = [k for k in kwargs if k not in accepted]
            if unknown:
                near = difflib.get_close_matches(unknown[0], accepted, n=1)
                hint = f" (did you mean {near[0]!r}?)" if near else ""
                # an inherited __init__ is named by the class called (RK45, not AdaptiveRungeKutta)
                called = type(args[0]).__name__ if fn.__name__ == "__init__" and args else name
                raise SceneError(f"{called}: unknown keyword argument {unknown[0]!r}{hint}; "
                                 f"accepted: {', '.join(accepted) or 'none'}")
            return fn(*args, **kwargs)
        return checked
    return wrap


def short(value) -> str:
    """``value``'s repr, at most 60 characters; a NumPy scalar as its Python value (``0.0``, not ``np.float64(0.0)``)."""
    text = repr(_plain(value))
    return text if len(text) <= 60 else text[:57] + "..."


def _fail(what: str, message: str):
    raise SceneError(f"{what} {message}")


def _is_bool(value) -> bool:
    return isinstance(value, (bool, np.bool_))


def is_number(value) -> bool:
    """An int or float, Python or NumPy; bools refused, and ``np.timedelta64`` (an ``np.signedinteger``
    to NumPy: a duration taken as a count, in silence, or a TypeError from ``float()``)."""
    return (isinstance(value, (int, float, np.integer, np.floating)) and not _is_bool(value)
            and not isinstance(value, np.timedelta64))


def is_integer(value) -> bool:
    """An int, Python or NumPy (bools and ``np.timedelta64`` refused, see :func:`is_number`)."""
    return isinstance(value, (int, np.integer)) and is_number(value)


def _plain(value):
    """A NumPy scalar as its Python value (for messages)."""
    return value.item() if isinstance(value, np.generic) else value


def _item(value):
    """A 0-d array's element; anything else unchanged."""
    return value[()] if isinstance(value, np.ndarray) and value.ndim == 0 else value


# --- scalars ------------------------------------------------------------------------------------

def number(value, what: str) -> float:
    """``value`` as a float: an int or float (Python or NumPy); bools, strings and None refused."""
    value = _item(value)
    if not is_number(value):
        _fail(what, f"must be a number, got {short(value)}")
    try:
        with np.errstate(over="ignore"):
            x = float(value)
    except OverflowError:
        _fail(what, f"must be a finite number, got {short(value)}")
    if math.isinf(x) and isinstance(value, np.floating) and np.isfinite(value):  # (a long double beyond float64)
        _fail(what, f"must be a finite number in float64's range, got {short(value)}")
    return x


def finite(value, what: str) -> float:
    """A finite number (see :func:`number`)."""
    x = number(value, what)
    if not math.isfinite(x):
        _fail(what, f"must be finite, got {short(value)}")
    return x


def scalar(value, what: str, minimum: float | None = None, maximum: float | None = None) -> float:
    """A finite number within [minimum, maximum] (either bound optional)."""
    x = finite(value, what)
    if minimum is not None and x < minimum:
        _fail(what, f"must be >= {minimum:g}, got {short(value)}")
    if maximum is not None and x > maximum:
        _fail(what, f"must be <= {maximum:g}, got {short(value)}")
    return x


def non_negative(value, what: str) -> float:
    """A finite number >= 0."""
    return scalar(value, what, minimum=0.0)


def positive(value, what: str) -> float:
    """A finite number > 0."""
    x = finite(value, what)
    if x <= 0.0:
        _fail(what, f"must be > 0, got {short(value)}")
    return x


def boolean(value, what: str) -> bool:
    """``True`` or ``False`` (Python or NumPy); ``"false"``, ``0`` and ``None`` refused."""
    value = _item(value)
    if not _is_bool(value):
        _fail(what, f"must be true or false, got {short(value)}")
    return bool(value)


def count(value, what: str, minimum: int = 0, maximum: int | None = None) -> int:
    """An integer count (Python or NumPy int, within int64) >= ``minimum``; floats and bools refused."""
    value = _item(value)
    if not is_integer(value):
        _fail(what, f"must be an integer, got {short(value)}")
    n = int(value)
    if not _INT64.min <= n <= _INT64.max:
        _fail(what, f"is beyond the 64-bit integer range, got {short(n)}")
    if n < minimum:
        _fail(what, f"must be >= {minimum}, got {n}")
    if maximum is not None and n > maximum:
        _fail(what, f"must be <= {maximum}, got {n}")
    return n


def time_step(value, what: str = "time step dt") -> float:
    """A time step [s]: a finite number > 0 (a string, None or a bool is refused, never parsed)."""
    x = number(value, what)
    if not math.isfinite(x) or x <= 0.0:
        _fail(what, f"must be finite and > 0, got {short(value)}")
    return x


def step_in_range(dt: float, precision, what: str = "time step dt") -> None:
    """Refuses a time step [s] the precision cannot hold: below its smallest normal number (the step is lost to
    rounding: the state stays while the clock, a float64, moves on) or beyond its range (an infinite step)."""
    info = np.finfo(precision.np_dtype)
    if dt < float(info.tiny):
        _fail(what, f"{dt:.3g} s is below the smallest normal {precision.name} number ({float(info.tiny):.3g}): "
                    f"the step would be lost to rounding")
    if dt > float(info.max):
        _fail(what, f"{dt:.3g} s is beyond the {precision.name} range ({float(info.max):.3g})")


def steps_in_range(dts, precision, what: str, first: int = 0) -> None:
    """:func:`step_in_range` for a step per world (an array), naming the first world out of range as
    ``"<what>: world <first + w>:"`` (``first``: the index of the array's world 0; one pass over the
    array: no loop over the worlds)."""
    info = np.finfo(precision.np_dtype)
    dts = np.asarray(dts, dtype=np.float64)
    lost = np.flatnonzero((dts < float(info.tiny)) | (dts > float(info.max)))
    if lost.size:
        step_in_range(float(dts[lost[0]]), precision, f"{what}: world {first + int(lost[0])}:")


# --- objects ------------------------------------------------------------------------------------

def instance(value, kind: type, what: str, example: str):
    """``value`` itself if it is a ``kind``; else SceneError naming ``what``, an ``example`` of
    what goes there and the value given."""
    if not isinstance(value, kind):
        _fail(what, f"must be {example}, got {short(value)}")
    return value


def solver(value, what: str):
    """A solver object (:class:`~particledyn.Solver`: its ``step``, ``max_stable_dt`` and
    ``fused_step``); a solver's name is refused with the call that makes one (``pd.make_solver(name)``).
    Checked by its interface, as :func:`system` is (the solvers import this module: no import back)."""
    if isinstance(value, str):
        _fail(what, f"must be a solver object such as pd.RK4() or pd.make_solver({value[:40]!r}), got {short(value)}")
    if isinstance(value, type) or not all(callable(getattr(value, name, None))
                                          for name in ("step", "max_stable_dt", "fused_step")):
        _fail(what, f"must be a solver object such as pd.RK4(), got {short(value)}")
    return value


def system(value, what: str):
    """A system with Witkin's solver interface (``dim``, ``get_state``, ``set_state``,
    ``deriv_eval``), such as a :class:`~particledyn.ParticleSystem` from ``Builder.build()``."""
    if not all(hasattr(value, name) for name in ("dim", "get_state", "set_state", "deriv_eval")):
        _fail(what, f"must be a ParticleSystem (from Builder.build()), got {short(value)}")
    return value


def collider(value, what: str):
    """A collider object (:class:`~particledyn.Collider`, e.g. ``pd.Planes()``: its ``bind``,
    ``apply_contact``, ``respond`` and ``fused_terms``), checked by its interface (the colliders import
    this module: no import back)."""
    if isinstance(value, type) or not all(callable(getattr(value, name, None))
                                          for name in ("bind", "apply_contact", "respond", "fused_terms")):
        _fail(what, f"must be a collider object such as pd.Planes(), got {short(value)}")
    return value


def entity_name(value, what: str) -> str:
    """A name a recording puts an entity under (``/world/<name>/``): one Rerun path part of letters, digits,
    ``_``, ``-`` and ``.``, not ``.`` or ``..`` (``""`` was recorded as "body", ``".."`` as an entity named
    ``..``, ``"a b"`` and ``"a\\b"`` rewritten by Rerun with a warning, ``"a/b"`` nested)."""
    if not isinstance(value, str):
        _fail(what, f"must be a name (a string), got {short(value)}")
    if value in (".", "..") or not re.fullmatch(r"[\w.-]+", value):
        _fail(what, f"must be a name of letters, digits, '_', '-' and '.' (not '.' or '..'), got {short(value)}")
    return value


def path(value, what: str) -> str:
    """A file name: a non-empty ``str`` or ``os.PathLike`` (a number, bytes or None is refused,
    never turned into a file named ``123``)."""
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if not isinstance(value, str):
        _fail(what, f"must be a file name (a str or a path), got {short(value)}")
    if not value:
        _fail(what, "is empty (give a file name)")
    if "\0" in value:
        _fail(what, f"must be a file name without NUL characters, got {short(value)}")
    return value


# --- arrays -------------------------------------------------------------------------------------

def _has_bools(values) -> bool:
    """True if a Python list or tuple holds a bool anywhere (NumPy would promote it to 1 or 1.0)."""
    if not isinstance(values, (list, tuple)):
        return False
    objects = np.asarray(values, dtype=object)
    return bool(np.frompyfunc(_is_bool, 1, 1)(objects).astype(bool).any())


def _unmasked(values, what: str) -> None:
    """Refuses a NumPy masked array with masked entries (``np.asarray`` drops the mask: the values
    under it were used, in silence)."""
    if isinstance(values, np.ma.MaskedArray) and np.ma.is_masked(values):
        _fail(what, f"has masked entries ({int(np.ma.count_masked(values))} of {values.size}): fill them first "
                    f"(a.filled(value)) or give a plain array")


def _array(values, what: str, words: str) -> np.ndarray:
    """``values`` as an array of ints or floats; bools, strings, objects and ragged lists refused."""
    _unmasked(values, what)
    try:
        a = np.asarray(values)
    except (TypeError, ValueError):  # ragged nesting
        _fail(what, f"must be {words}, got {short(values)}")
    if a.dtype.kind not in "iuf" or _has_bools(values):
        _fail(what, f"must be {words}, got {short(values)}")
    if a.dtype.kind == "f" and a.dtype.itemsize > 8:  # long doubles: finite as given, inf once cast
        with np.errstate(over="ignore"):
            lost = np.isinf(a.astype(np.float64)) & np.isfinite(a)
        if lost.any():
            _fail(what, f"has {a.reshape(-1)[int(np.argmax(lost.reshape(-1)))]!r}, beyond float64's range "
                        f"(the largest is {np.finfo(np.float64).max:.4g})")
    return a


def state_values(values, what: str, words: str = "an array of numbers") -> np.ndarray:
    """A state given as numbers (any shape; the caller checks the size) as float64; ``words``: what they
    must be, in the message refusing others."""
    return _array(values, what, words).astype(np.float64)


def vec3(value, what: str, *, nonzero: bool = False) -> np.ndarray:
    """A finite 3-vector [x, y, z] as float64, shape [3] (``nonzero``: not all zeros)."""
    a = _array(value, what, "a 3-vector [x, y, z]")
    if a.shape != (3,):
        _fail(what, f"must be a 3-vector [x, y, z], got {short(value)}")
    if not np.isfinite(a).all():
        _fail(what, f"must be finite, got {short(value)}")
    if nonzero and not a.any():
        _fail(what, f"must be non-zero, got {short(value)}")
    return a.astype(np.float64)


def vec3s(values, count: int | None, what: str, *, finite: bool = True) -> np.ndarray:
    """3-vectors as float64, shape [count, 3] (any count if None; one vector is broadcast to
    ``count``). ``finite=False`` leaves finiteness to the caller (the builder names the particle)."""
    want = f"({count}, 3)" if count is not None else "(n, 3)"
    a = _array(values, what, f"an array of 3-vectors of shape {want}")
    if a.shape == (3,) and count is not None:
        a = np.broadcast_to(a, (count, 3))
    if a.ndim != 2 or a.shape[1] != 3 or (count is not None and a.shape[0] != count):
        _fail(what, f"must have shape {want}, got {np.shape(values)}")
    if finite and not np.isfinite(a).all():
        k = int(np.argmax(~np.isfinite(a).all(axis=1)))
        _fail(what, f"must be finite, got {tuple(float(c) for c in a[k])} at row {k}")
    return np.array(a, dtype=np.float64)


def reals(values, count: int | None, what: str) -> np.ndarray:
    """A number or ``count`` numbers as float64, shape [count] (values checked by :func:`each`);
    with ``count`` None, a number or a list of any length, shape [n]."""
    a = _array(values, what, "a number or a list of numbers" if count is None else f"a number or {count} numbers")
    if a.ndim > 1 or (count is not None and a.size not in (1, count)):
        _fail(what, f"must be a number or have {count} values, got shape {a.shape}" if count is not None else
              f"must be a number or a list of numbers, got {short(values)}")
    a = a.astype(np.float64).reshape(-1)
    return np.array(a if count is None else np.broadcast_to(a, (count,)))


def element_table(what: str, name: str, elems, arity: int, **columns) -> tuple:
    """The elements of a force over particle tuples (springs: pairs; angle springs: triples) and
    their per-element parameters: (elements as int32, shape [m, arity], then each column of
    ``columns`` as m float64 numbers, in order), checked by :func:`indices` and :func:`reals`
    under ``"<what>: <name>"``."""
    e = indices(elems, f"{what}: {name}", shape=(-1, arity))
    counts(f"{what}: {name}", 0, elements=((len(e), arity, what),))
    e = e.astype(np.int32)
    return (e, *(reals(values, len(e), f"{what}: {key}") for key, values in columns.items()))


def each(values: np.ndarray, item: str, name: str, *, first: int = 0, minimum: float = 0.0,
         strict: bool = False, maximum: float | None = None) -> None:
    """Raises SceneError naming the first element of ``values`` that is not finite and >= minimum
    (> with ``strict``; <= ``maximum`` if given): ``spring 17 has stiffness -5.0 (must be ...)``.
    ``first`` is the index of the first element (items are numbered across calls)."""
    v = np.asarray(values, dtype=np.float64)
    bad = ~np.isfinite(v) | ((v <= minimum) if strict else (v < minimum))
    if maximum is not None:
        bad |= v > maximum
    if bad.any():
        k = int(np.argmax(bad))
        rule = f"{'>' if strict else '>='} {minimum:g}" + (f" and <= {maximum:g}" if maximum is not None else "")
        raise SceneError(f"{item} {first + k} has {name} {float(v[k])!r} (must be finite and {rule})")


def indices(values, what: str, count: int | None = None, *, item: str = "particle",
            shape: tuple | None = None) -> np.ndarray:
    """Indices as a flat int64 array, shape [n] (or ``shape``, e.g. ``(-1, 2)`` for pairs); with
    ``count``, each in [0, count).

    Only integers (Python or NumPy, within int64) pass: floats (even whole ones), bools and
    strings are refused. An out-of-range index gives ``<what>: particle 9 does not exist
    (particle_count = 3)``.
    """
    _unmasked(values, what)
    try:
        a = np.asarray(values)
    except (TypeError, ValueError):  # ragged nesting
        _fail(what, f"must be integers, got {short(values)}")
    flat = a.reshape(-1)
    if a.dtype.kind == "f" and flat.size and isinstance(values, (list, tuple)):
        # signed NumPy integers with np.uint64 items: NumPy has no integer type for both and made floats
        objects = np.asarray(values, dtype=object).reshape(-1)
        whole = np.frompyfunc(is_integer, 1, 1)(objects).astype(bool)
        if not whole.all():  # (name the float given, not the first item as NumPy's float)
            _fail(what, f"must be integers, got {short(_plain(objects[int(np.argmax(~whole))]))}")
        ints = np.frompyfunc(int, 1, 1)(objects)
        if ints.max() > _INT64.max or ints.min() < _INT64.min:
            _fail(what, f"are beyond the 64-bit integer range, got {int(ints.max())}")
        a = ints.astype(np.int64).reshape(a.shape)
        flat = a.reshape(-1)
    if a.dtype.kind == "O" and flat.size and all(type(v) is int for v in flat):  # (error path only)
        _fail(what, f"are beyond the 64-bit integer range, got {short(values)}")
    if a.dtype.kind not in "iu" and flat.size:
        _fail(what, f"must be integers, got {short(flat[0].item() if isinstance(flat[0], np.generic) else flat[0])}")
    if _has_bools(values):
        mask = np.frompyfunc(_is_bool, 1, 1)(np.asarray(values, dtype=object)).astype(bool).reshape(-1)
        _fail(what, f"must be integers, got {flat[int(np.argmax(mask))].item() != 0}")
    if a.dtype.kind == "u" and flat.size and a.max() > _INT64.max:
        _fail(what, f"are beyond the 64-bit integer range, got {int(a.max())}")
    idx = flat.astype(np.int64)
    if shape is not None:
        if a.ndim != len(shape) or any(s not in (-1, d) for s, d in zip(shape, a.shape)):
            _fail(what, f"must have shape ({', '.join('n' if s == -1 else str(s) for s in shape)}), got {a.shape}")
        idx = idx.reshape(a.shape)
    if count is not None:
        out = (idx < 0) | (idx >= count)
        if out.any():
            bad = int(idx.reshape(-1)[int(np.argmax(out))])  # (a flat position: idx may be a table)
            raise SceneError(f"{what}: {item} {bad} does not exist ({item}_count = {count})")
    return idx


def elements(elems: np.ndarray, particle_count: int, item: str, *, first: int = 0) -> None:
    """Refuses elements (springs: shape [m, 2]; angle springs: [m, 3]) that use a particle that does
    not exist or one particle twice, naming the element: ``spring 17 joins particle 3 to particle 3``.
    ``first`` is the index of the first element."""
    e = np.asarray(elems)
    if e.size == 0:  # no elements (add_springs([], [], k)): nothing to refuse
        return
    e = e.reshape(len(e), -1)

    def name(k: int) -> str:
        if e.shape[1] == 2:
            return f"{item} {first + k} joins particle {e[k, 0]} to particle {e[k, 1]}"
        return f"{item} {first + k} uses particles {tuple(int(q) for q in e[k])}"

    out = ((e < 0) | (e >= particle_count)).any(axis=1)
    if out.any():
        raise SceneError(f"{name(int(np.argmax(out)))}, but there are only {particle_count} particles")
    same = np.zeros(len(e), dtype=bool)
    for p in range(e.shape[1]):  # over the element's arity (2 or 3), not over elements
        for q in range(p + 1, e.shape[1]):
            same |= e[:, p] == e[:, q]
    if same.any():
        raise SceneError(f"{name(int(np.argmax(same)))}: they must be distinct")


# --- the precision ------------------------------------------------------------------------------

def in_range(values, precision, item: str | None, name: str) -> None:
    """Refuses magnitudes beyond the precision's largest finite value (they would become inf).

    Names ``<item> <k> has <name> <value>`` (k the first index along axis 0) or, without an item,
    ``<name> <value>``.
    """
    big = float(np.finfo(precision.np_dtype).max)
    a = np.asarray(values, dtype=np.float64)
    bad = np.abs(a) > big
    if bad.any():
        flat = int(np.argmax(bad.reshape(-1)))
        value = float(a.reshape(-1)[flat])
        index = int(np.unravel_index(flat, a.shape)[0]) if item and a.ndim else None
        where = f"{item} {index} has {name}" if index is not None else name
        advice = "other units" if precision.np_dtype == np.float64 else "precision='float64' or other units"
        raise item_error(f"{where} {value!r}, beyond {precision.name}'s range (|value| <= {big:.3g}): use {advice}",
                         item, index)


def item_error(message: str, item: str | None = None, index: int | None = None, part=None) -> SceneError:
    """A SceneError that also tells which item it names, for a caller that knows where the item came from
    (a scene file names its table): ``item`` ("particle", "spring", "angle spring") and ``index``, or
    ``part`` (the force or collider object)."""
    error = SceneError(message)
    error.item = (item, index) if item is not None and index is not None else None
    error.part = part
    return error


#: Coordinates must resolve this fraction of the shortest spring: the precision's spacing at the
#: particle furthest from the origin must be <= RESOLUTION * the shortest rest length.
RESOLUTION = 1.0e-3


def resolution(positions: np.ndarray, length: float, precision) -> None:
    """Refuses a scene placed so far from the origin that the precision cannot resolve its springs.

    Criterion: ``spacing(max_i |x_i|_inf) <= RESOLUTION * length``, where ``spacing`` is the
    distance between adjacent numbers of the precision there (``np.spacing``: 1 m at 1e7 m in
    float32) and ``length`` the scene's shortest positive spring rest length [m]. float32 at 1e7 m
    with 0.1 m springs fails (1 m > 1e-4 m); at 10 m it passes (9.5e-7 m).

    Args:
        positions: Particle positions [m], shape [n, 3].
        length: The shortest length the scene must resolve [m] (no check if not > 0).
        precision: The :class:`~particledyn.precision.Precision`.
    """
    if not length > 0.0 or positions.size == 0:
        return
    far = np.abs(positions).max(axis=1)
    k = int(np.argmax(far))
    step = float(np.spacing(precision.np_dtype(far[k])))
    if step > RESOLUTION * length:
        raise item_error(
            f"particle {k} is {float(far[k]):.3g} m from the origin, where {precision.name} resolves only "
            f"{step:.3g} m, more than {RESOLUTION:g} of the shortest spring ({length:.3g} m): "
            f"use precision='float64' or move the origin closer to the scene", "particle", k)


def step_resolution(positions: np.ndarray, velocities: np.ndarray, free: np.ndarray, dt, precision,
                    accel=None, *, opt_out: str | None = "set system.check_stability = False") -> None:
    """Refuses a step ``dt`` [s] that moves a free particle by less than the precision resolves at its
    place, though it would move it near the origin: a particle so far out that its motion is lost
    (float32 at x = 1e7 m, where numbers are 1 m apart, at 1 m/s along x with dt = 1e-3 s: x + v dt
    rounds back to x, and it never moves).

    Criterion, the counterpart of :func:`resolution` for what moves, along each axis a: a free
    particle's step there, ``s = |v_a| dt`` (from its velocity at the start), is refused where
    ``s < spacing(|x_a|)`` (the step moves it by nothing or by a whole spacing: its motion is not
    represented) while ``RESOLUTION * s >= spacing(1 m)`` (the same step would be resolved to RESOLUTION
    at 1 m from the origin: the distance from the origin is the cause; in float32, steps from 0.12 mm,
    lost beyond about 1000 m). Slower motion (a settled cloth's rounding noise, a particle at 2 m
    creeping at 20 um/s) passes; so does a particle far along x that moves along y. With ``accel``
    (the scene's constant acceleration, gravity), the step is also taken from the velocity after one
    step, ``|v_a + accel_a dt| dt``, the larger of the two: a particle at rest there under gravity,
    whose first steps (``g dt^2``) are lost, is refused as well.

    Args:
        positions, velocities: [m], [m/s], shape [n, 3]. free: Shape [n], True for free particles.
        dt: The step [s], or a step per particle, shape [n] (a batch's worlds).
        precision: The :class:`~particledyn.precision.Precision`.
        accel: A constant acceleration [m/s^2] on every free particle, shape [3] or [n, 3] (None: none).
        opt_out: How to run anyway, named in the message (None: nothing named).
    """
    dtype = precision.np_dtype
    h = np.broadcast_to(np.asarray(dt, dtype=np.float64), (len(positions),))[:, None]  # [n, 1] [s]
    with np.errstate(all="ignore"):
        step = np.abs(velocities) * h  # [n, 3] [m]
        later = np.zeros(step.shape, dtype=bool)
        if accel is not None:  # (the velocity after a step of constant acceleration: exact)
            v1 = velocities + np.asarray(accel, dtype=np.float64) * h
            later = np.abs(v1) * h > step
            velocities = np.where(later, v1, velocities)
            step = np.where(later, np.abs(v1) * h, step)
        place = np.spacing(np.abs(positions).astype(dtype)).astype(np.float64)
    near = float(np.spacing(dtype(1.0))) / RESOLUTION  # (a step resolved to RESOLUTION at 1 m: 1.19e-4 m in float32)
    bad = free[:, None] & (step >= near) & (step < place)
    if bad.any():
        k, a = (int(i) for i in np.argwhere(bad)[0])
        axis = "xyz"[a]
        raise item_error(
            f"particle {k} is at {axis} = {float(positions[k, a]):.3g} m, where {precision.name} resolves only "
            f"{place[k, a]:.3g} m, more than a step moves it along {axis} ({step[k, a]:.3g} m: v_{axis} = "
            f"{float(velocities[k, a]):.3g} m/s{' after one step of gravity' if later[k, a] else ''}, "
            f"dt = {float(h[k, 0]):g} s): x + v dt rounds to x or to its neighbour, not moved as its velocity says; "
            f"use precision='float64', move the origin closer to the scene, or a larger dt"
            + (f" (or {opt_out} to run anyway)" if opt_out else ""), "particle", k)


def clock_resolution(end: float, dt: float, precision, what: str, readers: list) -> None:
    """Refuses a run whose clock, as its kernels get it in ``precision``, cannot advance by a step ``dt``
    [s] by its end time ``end`` [s]: ``spacing(|end|) > dt`` (float32 at t = 8389 s with dt = 1e-3 s: a
    field's or a moving shape's time stands still for steps, then jumps), where ``readers`` (the names
    of the forces and colliders that read the time) is not empty. The host's clock is float64."""
    if not readers:
        return
    step = float(np.spacing(precision.np_dtype(abs(end))))
    if step > dt:
        raise SceneError(
            f"{what}: the run ends at t = {end:.6g} s, where {precision.name} resolves only {step:.3g} s, more than "
            f"a step (dt = {dt:g} s): the time that {', '.join(readers)} read{'s' if len(readers) == 1 else ''} "
            f"would stand still, then jump; use precision='float64', a larger dt, or set system.time back")


# --- sizes --------------------------------------------------------------------------------------

#: Host memory a particle takes while its scene is built and simulated [bytes] (positions,
#: velocities and masses in float64 in the builder and their concatenation, the state and its
#: derivative, solver scratch states): an estimate from below (measured: ~300 B on this CPU).
PARTICLE_BYTES = 256
#: Host memory a spring takes while built [bytes] (ends, ks, kd, rest in the builder and their
#: concatenation, the CSR adjacency and its sort, the simulation's copies): an estimate from below
#: (measured: ~210 B).
SPRING_BYTES = 160
#: Device memory of a particle, in scalars of the precision (state, derivative, force
#: accumulator, masses, two solver scratch states), and of a spring [bytes] (ends, class and two
#: CSR slots): estimates from below for :func:`memory` against a GPU's memory.
DEVICE_PARTICLE_SCALARS = 30
DEVICE_SPRING_BYTES = 24


def physical_memory() -> int | None:
    """This machine's physical memory [bytes], or None where the system does not say."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


#: The most particles and springs a system holds: Warp's array shapes and the kernels' indices are int32
#: (below 2^31), and a system's state and its derivative are 6 scalars a particle, a spring's lists 2 end slots.
MAX_PARTICLES = (2**31 - 1) // 6
MAX_SPRINGS = (2**31 - 1) // 2
MAX_SLOTS = 2**31 - 1  # an n-ary element table's index slots (count x arity)


def counts(what: str, particles: int, springs: int = 0, elements=()) -> None:
    """Refuses, before allocation, more particles or springs than int32 array shapes and indices hold;
    ``elements``: (count, arity, name) of n-ary elements (angle springs: 3 index slots each)."""
    for count, limit, name, why in ((int(particles), MAX_PARTICLES, "particles", "6 state scalars a particle"),
                                    (int(springs), MAX_SPRINGS, "springs", "2 end slots a spring"),
                                    *((int(m), MAX_SLOTS // arity, name, f"{arity} index slots an element")
                                      for m, arity, name in elements)):
        if count > limit:
            raise SceneError(f"{what}: {count:,} {name}, more than the {limit:,} a system holds (Warp's array "
                             f"shapes and the kernels' indices are 32-bit: {why} below 2^31)")


def world_counts(what: str, worlds: int, particles: int, springs: int = 0) -> None:
    """Refuses, before allocation, a batch whose totals over its worlds exceed the 32-bit indices that
    its kernels and Warp's launches use: ``worlds * particles`` (a world's particle w n + i, the
    threads a step launches) or ``worlds * springs`` (a world's spring slots) above :data:`MAX_SLOTS`."""
    for count, name in ((int(particles), "particles"), (int(springs), "springs")):
        total = int(worlds) * count
        if total > MAX_SLOTS:
            raise SceneError(f"{what}: {int(worlds):,} worlds x {count:,} {name} = {total:,} {name} in all, more than "
                             f"the {MAX_SLOTS:,} a batch holds (its kernels index a world's {name[:-1]} by a 32-bit "
                             f"w x {name} + i): use fewer worlds, or split them over devices=[...] or several batches")


def memory(what: str, particles: int, springs: int = 0, *, limit: int | None = None,
           particle_bytes: int = PARTICLE_BYTES, spring_bytes: int = SPRING_BYTES, where: str = "memory",
           check_counts: bool = True) -> None:
    """Refuses, before allocation, a size whose memory estimate exceeds ``limit`` [bytes], then (unless
    ``check_counts`` is false) one beyond :func:`counts`.

    The estimate is ``particles * particle_bytes + springs * spring_bytes`` in Python integers
    (exact at any size).

    Args:
        what: The item requested, e.g. ``"cloth grid 1000000 x 1000000"``.
        particles, springs: The scene's counts with the item added.
        limit: Bytes available; the machine's physical memory if None (no check if unknown).
        where: What the limit is, in the message (``"memory"``, ``"GPU memory"``).
    """
    limit = physical_memory() if limit is None else int(limit)
    need = int(particles) * particle_bytes + int(springs) * spring_bytes
    if limit is not None and need > limit:
        raise SceneError(f"{what}: {int(particles):,} particles and {int(springs):,} springs need about "
                         f"{need / 1e9:.3g} GB, more than the {limit / 1e9:.3g} GB of {where} available")
    if check_counts:
        counts(what, particles, springs)


# --- states -------------------------------------------------------------------------------------

def finite_state(state, what: str, particle_count: int, precision=None) -> None:
    """Refuses a phase-space state [x, v] (NumPy or Warp array) with a NaN or an infinity (or,
    given the ``precision``, a value beyond its range), naming the component and its particle. A
    Warp array of scalars is checked on its device (one small kernel and a 4-byte read back)."""
    import warp as wp

    if isinstance(state, wp.array) and state.dtype in (wp.float32, wp.float64):
        from .kernels import system as kernels
        from .kernels.modules import typed_launch

        flat = state.flatten() if state.ndim > 1 else state
        bad = wp.full(1, 2**31 - 1, dtype=wp.int32, device=flat.device)
        big = flat.dtype(float(np.finfo(np.float32 if flat.dtype is wp.float32 else np.float64).max))
        typed_launch(kernels.find_nonfinite, dim=flat.size, inputs=[big, flat], outputs=[bad], device=flat.device)
        k = int(bad.numpy()[0])
        if k == 2**31 - 1:
            return
        value = float(flat[k : k + 1].numpy()[0])
    else:
        a = np.asarray(state.numpy() if isinstance(state, wp.array) else state, dtype=np.float64).reshape(-1)
        big = np.inf if precision is None else float(np.finfo(precision.np_dtype).max)
        ok = np.abs(a) <= big
        if ok.all():
            return
        k = int(np.argmax(~ok))
        value = float(a[k])
    n3 = 3 * particle_count
    beyond = "" if not math.isfinite(value) else f" in {precision.name}" if precision is not None else ""
    raise SceneError(f"{what}: component {k} (the {'position' if k < n3 else 'velocity'} of particle "
                     f"{(k % n3) // 3}) is not finite{beyond}, got {value!r}")


_RETURNED: dict = {}


def returned_types(fn, arg_types: list) -> list | None:
    """The types a user ``@wp.func`` returns for ``arg_types`` (Warp's own inference, on the copy of
    the function those arguments make, once per function and types), or None where it cannot tell
    before a kernel is built."""
    key = (fn, tuple(arg_types))
    if key not in _RETURNED:
        _RETURNED[key] = _infer_returned(fn, list(arg_types))
    return _RETURNED[key]


def _infer_returned(fn, arg_types: list) -> list | None:
    try:
        overload = fn.get_overload(arg_types, {})
        if overload is None:
            return None
        overload.adj.build(None)
        ret = overload.adj.return_var
        return None if ret is None else [v.type for v in ret]
    except Exception:  # (an error of the function's own: the kernel's build reports it)
        return None


def argument_types(fn, given: list, what: str, precision,
                   advice: str = "annotate every argument typing.Any (the system's precision), or all with one "
                                 "precision's types (wp.vec3 and float: float32, cast)") -> None:
    """Refuses a user ``@wp.func`` whose annotated arguments are not the types it is given (``given``, in
    order: the system's precision, or the one its ``x`` annotation names): ``x: typing.Any, t: float`` in
    a float64 system (its time would be cut to float32; it was Warp's code-generation traceback)."""
    import typing

    import warp as wp

    for (name, declared), type_ in zip(fn.input_types.items(), given):
        declared = {float: wp.float32, int: wp.int32}.get(declared, declared)  # (Warp's own reading of them)
        if declared is not typing.Any and declared is not type_:
            raise SceneError(
                f"{what} {fn.key!r} takes {name}: {type_names([declared])}, but in this {precision.name} system it is "
                f"given {type_names([type_])}: {advice}")


def type_names(types: list) -> str:
    """``float32, vec3f``: the names of returned types (or "nothing")."""
    return ", ".join(getattr(t, "__name__", str(t)) for t in types) or "nothing"
