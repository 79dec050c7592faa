"""The 2-D interactive simulator of Witkin's last slide, "Basic 2-D Interaction": Create, Attach,
Drag, Nail, while the simulation runs.

A :class:`Sandbox` owns a scene in the z = 0 plane (y up) under gravity and drag, with an optional
floor, and a system and solver stepping at a fixed dt. Edits arrive between frames:

- ``create`` and ``attach`` grow the scene: the :class:`ParticleSystem` is rebuilt from the
  accumulated arrays (vectorized) with the current positions, velocities, nails and time carried
  over bit for bit; the solver object stays the same;
- ``nail`` / ``unnail`` flip a particle's free flag in place (``ParticleSystem.nail``);
- ``drag`` / ``release`` move a :class:`~particledyn.forces.mouse.MouseSpring` whose particle and
  cursor live in device arrays: no rebuild.

    sb = Sandbox()
    a = sb.create(0.0, 2.0); sb.nail(a)
    b = sb.create(0.5, 2.0); sb.attach(a, b)
    sb.step_frame()                     # 1/60 s in `substeps` solver steps
    sb.drag(b, 1.0, 1.0); sb.step_frame(); sb.release()

The web front end is :mod:`particledyn.webapp` (``particledyn interact``).
"""

from __future__ import annotations

import math

import numpy as np

from .builder import Builder
from .errors import SceneError
from .forces import Drag, Gravity
from .forces.mouse import MouseSpring
from .solvers import Solver, make_solver

__all__ = ["Sandbox"]


def _finite(value, what: str) -> float:
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise SceneError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(f):
        raise SceneError(f"{what} must be finite, got {value!r}")
    return f


def _positive(value, what: str) -> float:
    f = _finite(value, what)
    if f <= 0.0:
        raise SceneError(f"{what} must be > 0, got {value!r}")
    return f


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
        self.damping = _finite(damping, "damping")
        self.frame_dt = _positive(frame_dt, "frame_dt")
        if int(substeps) < 1:
            raise SceneError(f"substeps must be >= 1, got {substeps!r}")
        self.substeps = int(substeps)
        #: Solver step [s].
        self.dt = self.frame_dt / self.substeps
        self.solver = make_solver(solver) if isinstance(solver, str) else solver
        self.device, self.precision = device, precision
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

    def _check_particle(self, i, what: str) -> int:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            if isinstance(i, float) and i.is_integer():
                i = int(i)
            else:
                raise SceneError(f"{what}: particle index must be an integer, got {i!r}")
        i = int(i)
        if not 0 <= i < self.particle_count:
            raise SceneError(f"{what}: particle {i} does not exist (particle_count = {self.particle_count})")
        return i

    def _current(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities (in the system's precision) and the nailed mask, now."""
        if self.system is None:
            return self._x, self._v, self._nailed
        y = self.system.get_state().numpy().reshape(2, -1, 3)
        return y[0], y[1], self.system.nailed

    def _rebuild(self, x: np.ndarray, v: np.ndarray, nailed: np.ndarray) -> None:
        """Builds a new system from the accumulated arrays with state (x, v), nails and time kept."""
        b = Builder()
        b.add_particles(x, v, self._mass)
        if nailed.any():
            b.nail(np.flatnonzero(nailed))
        if len(self._ends):
            b.add_springs(self._ends[:, 0], self._ends[:, 1], self._ks, self._kd, self._rest)
        if self.gravity:
            b.add_force(Gravity((0.0, -self.gravity, 0.0)))
        if self.drag_k:
            b.add_force(Drag(self.drag_k))
        b.add_force(self._mouse)  # bound again: its grabbed particle and cursor carry over
        if self.floor is not None:
            b.add_plane((0.0, self.floor, 0.0), (0.0, 1.0, 0.0), self.restitution, self.friction)
        old = self.system  # kept alive until the new one exists, so solver caches keyed by id() miss
        system = b.build(device=self.device, precision=self.precision)
        system.check_stability = False  # interactive edits can make any dt unstable: the watchdog pauses it
        if old is not None:
            system.time, system.step_count = old.time, old.step_count
        else:
            system.time, system.step_count = self._time, self._steps
        self.system = system
        self._mouse = next(f for f in system.forces if isinstance(f, MouseSpring))
        del old

    # --- Witkin's operations ------------------------------------------------------------------------

    def create(self, x: float, y: float, vx: float = 0.0, vy: float = 0.0, mass: float | None = None) -> int:
        """Create: adds a particle at (x, y) [m] with velocity (vx, vy) [m/s]; returns its index."""
        p = np.array([[_finite(x, "create: x"), _finite(y, "create: y"), 0.0]])
        u = np.array([[_finite(vx, "create: vx"), _finite(vy, "create: vy"), 0.0]])
        m = self.mass if mass is None else _positive(mass, "create: mass")
        xs, vs, nailed = self._current()
        self._mass = np.append(self._mass, m)
        self._rebuild(np.concatenate([xs, p]), np.concatenate([vs, u]), np.append(nailed, False))
        return self.particle_count - 1

    def attach(self, i: int, j: int, stiffness: float | None = None, damping: float | None = None) -> int:
        """Attach: joins particles i and j with a damped spring resting at their current distance.

        Returns the spring's index. stiffness ks [N/m] and damping kd [N s/m] default to the
        sandbox's.
        """
        i, j = self._check_particle(i, "attach"), self._check_particle(j, "attach")
        if i == j:
            raise SceneError(f"attach: cannot join particle {i} to itself")
        ks = self.stiffness if stiffness is None else _positive(stiffness, "attach: stiffness")
        kd = self.damping if damping is None else _finite(damping, "attach: damping")
        if kd < 0:
            raise SceneError(f"attach: damping must be >= 0, got {damping!r}")
        xs, vs, nailed = self._current()
        rest = float(np.linalg.norm(xs[i].astype(np.float64) - xs[j].astype(np.float64)))
        self._ends = np.concatenate([self._ends, [[i, j]]])
        self._ks, self._kd, self._rest = np.append(self._ks, ks), np.append(self._kd, kd), np.append(self._rest, rest)
        self._rebuild(xs, vs, nailed)
        return self.spring_count - 1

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
        """The particle nearest to (x, y) [m] within ``radius`` [m], or None."""
        x, y, radius = _finite(x, "pick: x"), _finite(y, "pick: y"), _finite(radius, "pick: radius")
        if self.particle_count == 0:
            return None
        p = self._current()[0][:, :2].astype(np.float64)
        d2 = (p[:, 0] - x) ** 2 + (p[:, 1] - y) ** 2
        k = int(np.argmin(d2))
        return k if d2[k] <= radius * radius else None

    # --- time ------------------------------------------------------------------------------------------

    def step_frame(self) -> None:
        """Advances one frame: ``substeps`` solver steps of ``dt`` (just the clock with no particles).

        Raises:
            InstabilityError: if the state blew up (the system's watchdog).
        """
        self.frame += 1
        if self.system is None:
            self._time += self.frame_dt
            return
        for _ in range(self.substeps):
            self.solver.step(self.system, self.dt)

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
