"""The 2-D interactive simulator of Witkin's last slide, "Basic 2-D Interaction": Create, Attach,
Drag, Nail, while the simulation runs.

A :class:`Sandbox` owns a scene in the z = 0 plane (y up) under gravity and drag, with an optional
floor, and a system and solver stepping at a fixed dt. Edits arrive between frames:

- ``create`` / ``create_many`` and ``attach`` / ``attach_many`` grow the scene: the
  :class:`ParticleSystem` is rebuilt from the accumulated arrays (vectorized) with the current
  positions, velocities, nails and time carried over bit for bit; the solver object stays the
  same; an edit that fails leaves the scene as it was;
- ``nail`` / ``unnail`` flip a particle's free flag in place (``ParticleSystem.nail``);
- ``drag`` / ``release`` move a :class:`~particledyn.forces.mouse.MouseSpring` whose particle and
  cursor live in device arrays: no rebuild.

    sb = Sandbox()
    a = sb.create(0.0, 2.0); sb.nail(a)
    b = sb.create(0.5, 2.0); sb.attach(a, b)
    sb.create_many([[1.0, 2.0], [1.5, 2.0]])   # many particles, one rebuild
    sb.step_frame()                     # 1/60 s: system.run(solver, dt, substeps)
    sb.drag(b, 1.0, 1.0); sb.step_frame(); sb.release()

The web front end is :mod:`particledyn.webapp` (``particledyn interact``).
"""

from __future__ import annotations


import numpy as np

from . import validate
from .builder import Builder
from .errors import InstabilityError, SceneError
from .forces import Drag, Gravity
from .forces.mouse import MouseSpring
from .precision import resolve_precision
from .solvers import Solver, make_solver

__all__ = ["Sandbox"]


# Local input checks (to be replaced by particledyn.validate once it lands).


def _finite(value, what: str) -> float:
    f = validate.finite(value, what)  # an int or a float: no bools, strings or bytes
    return f


def _positive(value, what: str) -> float:
    f = _finite(value, what)
    if f <= 0.0:
        raise SceneError(f"{what} must be > 0, got {validate.short(value)}")
    return f


def _non_negative(value, what: str) -> float:
    f = _finite(value, what)
    if f < 0.0:
        raise SceneError(f"{what} must be >= 0, got {validate.short(value)}")
    return f


def _finite_array(value, what: str, shape: tuple) -> np.ndarray:
    """``value`` as a float64 array of ``shape`` (-1: any length), finite numbers only (no bools or strings)."""
    try:
        a = np.asarray(value)
    except ValueError:  # ragged nested lists
        a = np.asarray(value, dtype=object)
    if a.size == 0 and shape and shape[0] == -1:
        a = np.zeros((0,) + tuple(shape[1:]))
    if a.dtype.kind not in "iuf":
        raise SceneError(f"{what} must be numbers, got {value!r:.60}")
    a = a.astype(np.float64)
    if a.ndim != len(shape) or any(want not in (-1, got) for want, got in zip(shape, a.shape)):
        want = " x ".join("n" if d == -1 else str(d) for d in shape) or "()"
        raise SceneError(f"{what} must have shape {want}, got {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        k = np.unravel_index(int(np.argmax(bad)), a.shape)
        raise SceneError(f"{what}: item {k[0] if k else 0} is not finite ({validate.short(a[k])})")
    return a


def _representable(a: np.ndarray, dtype, what: str) -> np.ndarray:
    """``a`` unchanged if every value stays finite in ``dtype`` (float32 overflows beyond ~3.4e38)."""
    with np.errstate(over="ignore"):
        bad = ~np.isfinite(a.astype(dtype))
    if bad.any():
        k = np.unravel_index(int(np.argmax(bad)), a.shape)
        raise SceneError(f"{what}: item {k[0] if k else 0} is beyond {np.dtype(dtype).name}'s range ({validate.short(a[k])})")
    return a


class Sandbox:
    """A live 2-D mass-spring scene with Witkin's interactive operations.

    Args:
        gravity: Acceleration of gravity [m/s^2] along -y (0 for none).
        drag: Viscous drag coefficient k [N s/m] on every particle (f = -k v).
        floor: Height [m] of a floor plane (y = floor, normal +y), or None for no floor.
        restitution, friction: The floor's k_r and mu.
        mass: Mass [kg] of created particles.
        stiffness, damping: Default ks [N/m] and kd [N s/m] of attached springs.
        mouse_stiffness, mouse_damping: The mouse spring's ks [N/m] and kd [N s/m].
        frame_dt: Simulated time per frame [s]. substeps: Solver steps per frame (dt = frame_dt / substeps).
        solver: A Solver or CLI solver name (default symplectic Euler).
        device, precision: Where and how the system is built.
    """

    def __init__(self, *, gravity: float = 9.81, drag: float = 0.05, floor: float | None = 0.0,
                 restitution: float = 0.5, friction: float = 0.2, mass: float = 1.0, stiffness: float = 60.0,
                 damping: float = 0.5, mouse_stiffness: float = 40.0, mouse_damping: float = 4.0,
                 frame_dt: float = 1.0 / 60.0, substeps: int = 10, solver: Solver | str = "symplectic-euler",
                 device="cpu", precision="float32"):
        self.gravity = _finite(gravity, "gravity")
        self.drag_k = _finite(drag, "drag")
        self.floor = None if floor is None else _finite(floor, "floor")
        self.restitution, self.friction = _finite(restitution, "restitution"), _finite(friction, "friction")
        self.mass = _positive(mass, "mass")
        self.stiffness = _positive(stiffness, "stiffness")
        self.damping = _non_negative(damping, "damping")
        self.frame_dt = _positive(frame_dt, "frame_dt")
        if not validate.is_integer(substeps) or substeps < 1:
            raise SceneError(f"substeps must be an integer >= 1, got {substeps!r}")
        self.substeps = int(substeps)
        #: Solver step [s].
        self.dt = self.frame_dt / self.substeps
        self.solver = make_solver(solver) if isinstance(solver, str) else validate.solver(solver, "sandbox: solver")
        self.device, self.precision = device, precision
        self._dtype = resolve_precision(precision).np_dtype
        self._mouse_proto = MouseSpring(mouse_stiffness, mouse_damping)
        # Validate the floor and force parameters once, up front.
        Builder().add_plane((0, 0, 0), (0, 1, 0), self.restitution, self.friction)
        Drag(self.drag_k)
        self.clear()

    # --- the scene -----------------------------------------------------------------------------

    def clear(self) -> None:
        """Removes every particle and spring (time starts again at 0)."""
        self.system = None
        self.frame = 0
        self._mass = np.zeros(0)
        self._ends = np.zeros((0, 2), dtype=np.int64)
        self._ks, self._kd, self._rest = np.zeros(0), np.zeros(0), np.zeros(0)
        self._x = np.zeros((0, 3))  # positions, velocities and nails while there is no system
        self._v = np.zeros((0, 3))
        self._nailed = np.zeros(0, dtype=bool)
        self._time, self._steps = 0.0, 0
        self._mouse = self._mouse_proto
        self._mouse.particle = -1

    @property
    def particle_count(self) -> int:
        return len(self._mass)

    @property
    def spring_count(self) -> int:
        return len(self._ends)

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return self.system.time if self.system is not None else self._time

    @property
    def mouse(self) -> MouseSpring:
        """The mouse spring (the system's bound copy once there is a system)."""
        return self._mouse

    def _check_particles(self, idx, what: str) -> np.ndarray:
        """Particle indices (an int or an integer array) as int64, each one existing."""
        a = np.asarray(idx)
        if a.dtype.kind not in "iu" and not (a.size == 0 and a.dtype.kind == "f"):
            raise SceneError(f"{what}: particle index must be an integer, got {idx!r}")
        bad = (a < 0) | (a >= self.particle_count)  # before the cast (uint64 2**64 - 1 wrapped to -1: named as -1)
        if bad.any():
            k = int(a.reshape(-1)[np.argmax(bad.reshape(-1))])
            raise SceneError(f"{what}: particle {k} does not exist (particle_count = {self.particle_count})")
        return a.astype(np.int64)

    def _check_particle(self, i, what: str) -> int:
        if not validate.is_integer(i):
            raise SceneError(f"{what}: particle index must be an integer, got {i!r}")
        if not 0 <= i < self.particle_count:
            raise SceneError(f"{what}: particle {i} does not exist (particle_count = {self.particle_count})")
        return int(i)

    def _current(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities (in the system's precision) and the nailed mask, now."""
        if self.system is None:
            return self._x, self._v, self._nailed
        y = self.system.get_state().numpy().reshape(2, -1, 3)
        return y[0], y[1], self.system.nailed

    def _rebuild(self, x: np.ndarray, v: np.ndarray, nailed: np.ndarray, mass: np.ndarray, ends: np.ndarray,
                 ks: np.ndarray, kd: np.ndarray, rest: np.ndarray) -> None:
        """Builds a new system from these arrays, with the time kept; commits them only if it builds."""
        b = Builder()
        b.add_particles(x, v, mass)
        if nailed.any():
            b.nail(np.flatnonzero(nailed))
        if len(ends):
            b.add_springs(ends[:, 0], ends[:, 1], ks, kd, rest)
        if self.gravity:
            b.add_force(Gravity((0.0, -self.gravity, 0.0)))
        if self.drag_k:
            b.add_force(Drag(self.drag_k))
        b.add_force(self._mouse)  # bound again: its grabbed particle and cursor carry over
        if self.floor is not None:
            b.add_plane((0.0, self.floor, 0.0), (0.0, 1.0, 0.0), self.restitution, self.friction)
        old = self.system  # kept alive until the new one exists
        system = b.build(device=self.device, precision=self.precision)  # raises SceneError: nothing changed
        system.check_stability = False  # interactive edits can make any dt unstable: the watchdog pauses it
        if old is not None:
            system.time, system.step_count = old.time, old.step_count
            # the watchdog's settings carry over (a raised blowup_limit went back to 1e12 at the next edit,
            # and a cursor held within it was then a blow-up advising a smaller dt)
            system.blowup_limit, system.watchdog_every = old.blowup_limit, old.watchdog_every
        else:
            system.time, system.step_count = self._time, self._steps
        self.system = system
        self._mass, self._ends, self._ks, self._kd, self._rest = mass, ends, ks, kd, rest
        self._mouse = next(f for f in system.forces if isinstance(f, MouseSpring))
        del old

    # --- Witkin's operations ------------------------------------------------------------------------

    def create(self, x: float, y: float, vx: float = 0.0, vy: float = 0.0, mass: float | None = None) -> int:
        """Create: adds a particle at (x, y) [m] with velocity (vx, vy) [m/s]; returns its index."""
        p = [[_finite(x, "create: x"), _finite(y, "create: y")]]
        u = [[_finite(vx, "create: vx"), _finite(vy, "create: vy")]]
        m = None if mass is None else _positive(mass, "create: mass")
        return int(self.create_many(p, u, m)[0])

    def create_many(self, points, velocities=None, masses=None) -> np.ndarray:
        """Create, many at once (one rebuild): particles at ``points`` [m], shape [n, 2].

        Args:
            points: (x, y) positions [m], shape [n, 2].
            velocities: (vx, vy) [m/s], shape [n, 2], or None for rest.
            masses: [kg], a scalar or shape [n]; the sandbox's ``mass`` if None.

        Returns:
            The new particles' indices, shape [n].
        """
        p = _representable(_finite_array(points, "create: points", (-1, 2)), self._dtype, "create: points")
        n = len(p)
        u = np.zeros((n, 2)) if velocities is None else _representable(
            _finite_array(velocities, "create: velocities", (n, 2)), self._dtype, "create: velocities")
        if masses is None:
            m = np.full(n, self.mass)
        else:
            m = np.broadcast_to(_finite_array(masses, "create: masses", (n,) if np.ndim(masses) else ()), (n,)).copy()
            if (m <= 0.0).any():
                k = int(np.argmax(m <= 0.0))
                raise SceneError(f"create: mass of particle {k} must be > 0, got {validate.short(m[k])}")
            _representable(m, self._dtype, "create: masses")
        start = self.particle_count
        if n:
            xs, vs, nailed = self._current()
            pad = np.zeros((n, 1))
            # (its stability check is off: a particle so far out that its step rounds away is refused here)
            everything = np.concatenate([xs, np.hstack([p, pad])])
            new = np.concatenate([np.zeros(len(xs), dtype=bool), np.ones(n, dtype=bool)])
            try:
                validate.step_resolution(everything, np.concatenate([vs, np.hstack([u, pad])]), new, self.dt,
                                         resolve_precision(self.precision), (0.0, -self.gravity, 0.0), opt_out=None)
            except SceneError as e:
                raise SceneError(f"create: {e}") from None
            self._rebuild(np.concatenate([xs, np.hstack([p, pad])]), np.concatenate([vs, np.hstack([u, pad])]),
                          np.concatenate([nailed, np.zeros(n, dtype=bool)]), np.concatenate([self._mass, m]),
                          self._ends, self._ks, self._kd, self._rest)
        return np.arange(start, start + n, dtype=np.int64)

    def attach(self, i: int, j: int, stiffness: float | None = None, damping: float | None = None) -> int:
        """Attach: joins particles i and j with a damped spring resting at their current distance.

        Returns the spring's index. stiffness ks [N/m] and damping kd [N s/m] default to the
        sandbox's.
        """
        i, j = self._check_particle(i, "attach"), self._check_particle(j, "attach")
        return int(self.attach_many([[i, j]], stiffness, damping)[0])

    def attach_many(self, pairs, stiffness: float | None = None, damping: float | None = None) -> np.ndarray:
        """Attach, many at once (one rebuild): a spring per row (i, j) of ``pairs``, shape [m, 2].

        Each rests at its particles' current distance; returns the springs' indices, shape [m].
        """
        ends = self._check_particles(pairs, "attach")
        if ends.ndim != 2 or ends.shape[1] != 2:
            if ends.size == 0:
                ends = ends.reshape(0, 2)
            else:
                raise SceneError(f"attach: pairs must have shape m x 2, got {ends.shape}")
        same = ends[:, 0] == ends[:, 1]
        if same.any():
            raise SceneError(f"attach: cannot join particle {ends[np.argmax(same), 0]} to itself")
        ks = self.stiffness if stiffness is None else _positive(stiffness, "attach: stiffness")
        kd = self.damping if damping is None else _non_negative(damping, "attach: damping")
        m, start = len(ends), self.spring_count
        if m:
            xs, vs, nailed = self._current()
            d = xs[ends[:, 0]].astype(np.float64) - xs[ends[:, 1]].astype(np.float64)
            rest = np.sqrt(np.sum(d * d, axis=1))
            self._rebuild(xs, vs, nailed, self._mass, np.concatenate([self._ends, ends]),
                          np.append(self._ks, np.full(m, ks)), np.append(self._kd, np.full(m, kd)),
                          np.append(self._rest, rest))
        return np.arange(start, start + m, dtype=np.int64)

    def nail(self, i: int) -> None:
        """Nail: pins particle i where it is (its velocity becomes 0)."""
        i = self._check_particle(i, "nail")
        self.system.nail(i)

    def unnail(self, i: int) -> None:
        """Frees a nailed particle i."""
        i = self._check_particle(i, "unnail")
        self.system.unnail(i)

    def toggle_nail(self, i: int) -> bool:
        """Nails a free particle or frees a nailed one; returns whether it is nailed now."""
        i = self._check_particle(i, "nail")
        if self.system.nailed[i]:
            self.system.unnail(i)
            return False
        self.system.nail(i)
        return True

    def drag(self, i: int, x: float, y: float) -> None:
        """Drag: pulls particle i toward the cursor (x, y) [m] with the mouse spring (until release).

        Calling it again moves the cursor (or switches to another particle); no rebuild.
        """
        i = self._check_particle(i, "drag")
        target = (_finite(x, "drag: x"), _finite(y, "drag: y"), 0.0)
        if self._mouse.particle == i:
            self._mouse.move(target)
        else:
            self._mouse.grab(i, target)
        self.system.mark_changed()

    def release(self) -> None:
        """Lets go of the dragged particle (no-op when nothing is dragged)."""
        self._mouse.release()
        if self.system is not None:
            self.system.mark_changed()

    def pick(self, x: float, y: float, radius: float = 0.1) -> int | None:
        """The particle nearest to (x, y) [m] within ``radius`` [m] (>= 0), or None."""
        x, y = _finite(x, "pick: x"), _finite(y, "pick: y")
        radius = _non_negative(radius, "pick: radius")
        if self.particle_count == 0:
            return None
        p = self._current()[0][:, :2].astype(np.float64)
        d2 = (p[:, 0] - x) ** 2 + (p[:, 1] - y) ** 2
        k = int(np.argmin(d2))
        return k if d2[k] <= radius * radius else None

    # --- time ------------------------------------------------------------------------------------------

    def step_frame(self) -> None:
        """Advances one frame: ``system.run(solver, dt, substeps)`` (just the clock with no particles).

        On a blow-up the scene goes back to the start of the frame (every position finite, as
        shown last; whatever solver, fused or not) and the error is raised.

        Raises:
            InstabilityError: if the state blew up (the system's watchdog).
        """
        if self.system is None:
            self.frame += 1
            self._time += self.frame_dt
            return
        system = self.system
        start, t0, steps0 = system.get_state(), system.time, system.step_count
        try:
            system.run(self.solver, self.dt, self.substeps)
        except InstabilityError:
            system.set_state(start)
            system.time, system.step_count = t0, steps0
            raise
        self.frame += 1

    def state(self) -> dict:
        """The scene for a UI: plain lists (JSON-ready).

        Keys: ``time`` [s], ``frame``, ``positions`` [[x, y], ...] [m], ``velocities`` [[vx, vy], ...]
        [m/s], ``springs`` [[i, j], ...], ``nailed`` [bool, ...], ``drag`` ({"particle", "target"}
        or None).
        """
        xs, vs, nailed = self._current()
        mouse = self._mouse
        return {
            "time": float(self.time),
            "frame": self.frame,
            "positions": xs[:, :2].astype(np.float64).tolist(),
            "velocities": vs[:, :2].astype(np.float64).tolist(),
            "springs": self._ends.tolist(),
            "nailed": np.asarray(nailed, dtype=bool).tolist(),
            "drag": {"particle": int(mouse.particle), "target": [float(mouse.target[0]), float(mouse.target[1])]}
            if mouse.active else None,
        }

    def __repr__(self) -> str:
        return (f"Sandbox(particles={self.particle_count}, springs={self.spring_count}, "
                f"solver={self.solver.name}, dt={self.dt:.3g})")
