"""Resolution-independent material parameters, and the per-spring constants that they give.

A built-in scene describes an object by what does not depend on how finely it is discretized:
its size [m], its total mass M [kg], a stretch stiffness, a damping ratio and a drag rate. The
builder turns these into per-particle masses and per-spring constants for the resolution that
``--size`` asks for, so that a larger size is a finer model of the same object.

Stretch stiffness (the springs' ks, chosen so that the continuum stiffness stays fixed):

- **Cloth** (a square lattice of spacing h): a structural spring stretched by strain e carries
  ks h e, and 1 / h of them cross a unit width, so the membrane tension is ks e [N/m]: the 2-D
  stretch modulus Y [N/m] *is* ks, whatever h. Shear (diagonal) and bend (two apart) springs of
  stiffness ks_s and ks_b add ks_s + 4 ks_b to the uniaxial modulus, also independent of h, so
  the lattice keeps ks = Y and fixed ratios ks_s / Y, ks_b / Y. (Bend springs resist curvature
  only through second-order chord shortening; that resistance vanishes as h -> 0: the limit is
  a membrane, and bending is part of the discretization error.)
- **Rope** (segments of length s): a spring of stiffness ks = EA / s and an angle spring of
  k = EI / s give the axial stiffness EA [N] and bending stiffness EI [N m^2] of a rod.
- **Spring network** (isotropic, central forces, affine strain): the strain energy density of
  springs ks of rest lengths l in a volume V gives Lame constants lambda = mu = sum ks l^2 / (15 V)
  (a Cauchy solid, Poisson ratio 1/4), so Young's modulus is E = sum ks l^2 / (6 V) [Pa], and
  ks = 6 E V / sum l^2 for equal springs (an estimate: a random network is not quite affine).

Damping (Kelvin-Voigt: kd = tau ks on every spring, with one relaxation time tau [s]): a spring
damper kd on a lattice of spacing h gives the viscous membrane tension kd de/dt, so a fixed
ratio kd / ks is a fixed continuum viscosity. tau comes from a damping ratio zeta of the whole
object taken as one spring: stiffness K (Y for a cloth, EA / L for a rope, E L for a network of
side L) and mass M vibrate at omega = sqrt(K / M), and tau = 2 zeta / omega. Modes of frequency
w are damped with the ratio tau w / 2 at every resolution; the finest grid modes (w near
omega_max, which grows as 1 / h) are damped more, as in a real viscoelastic sheet. The cost: the
spring damping rate c_max = tau omega_max^2 grows as 1 / h^2, so the explicit damping limit
dt < D / c_max (D = ``solver.damping_limit``: 2 for symplectic Euler, 1 for Verlet) shrinks as
h^2, and as the stiffest mode is also the most damped one, the two limits bind together
(`solver.max_stable_dt(system)`, from the system's bounds); one reason why a large scene may default to the implicit
solver (:func:`particledyn.scenes.choose`). The built-in scenes keep zeta small: with 1e-3 the
grid modes of the cloths, rope and network at their default sizes are damped with a ratio of
about 0.1 (the stiff cloth, 5e-3: about 0.3).

Masses: every particle carries M / count (a cloth's edge particles stand for half a cell but
carry a whole share: an O(h) error in the mass distribution that refinement removes). Pins are
single particles, which a membrane resolves ever more sharply as h -> 0, so cloths converge
more slowly than ropes (see tests/test_scenes.py for the measured rates).

Drag: a drag rate r [1/s] (velocity decays as exp(-r t)) gives each particle k = r m [N s/m],
so the drag per unit mass, and the motion it damps, do not change with resolution. (A drag
coefficient that stays fixed while the particles get lighter is what made a fine cloth creep.)
"""

from __future__ import annotations

import math
import numbers

from ..errors import SceneError

__all__ = ["check_size", "check_positive", "check_non_negative", "relaxation_time"]


def check_size(size, minimum: int, what: str, where: str) -> int:
    """Returns ``size`` as an int, or raises SceneError if it is not an integer >= ``minimum``.

    Args:
        size: The requested resolution.
        minimum: Smallest size the scene can be built at.
        what: What the size counts, e.g. ``"particles per side"``.
        where: Who asks, for the message, e.g. ``"hanging_cloth"``.
    """
    if isinstance(size, bool) or not isinstance(size, numbers.Integral):
        if not (isinstance(size, numbers.Real) and float(size).is_integer()):
            raise SceneError(f"{where}: size must be an integer ({what}), got {size!r}")
    size = int(size)
    if size < minimum:
        raise SceneError(f"{where}: size must be >= {minimum} ({what}), got {size}")
    return size


def check_positive(where: str, **values: float) -> None:
    """Raises SceneError naming the first of ``values`` that is not finite and > 0."""
    for name, value in values.items():
        if not (isinstance(value, numbers.Real) and math.isfinite(value) and value > 0):
            raise SceneError(f"{where}: {name} must be finite and > 0, got {value!r}")


def check_non_negative(where: str, **values: float) -> None:
    """Raises SceneError naming the first of ``values`` that is not finite and >= 0."""
    for name, value in values.items():
        if not (isinstance(value, numbers.Real) and math.isfinite(value) and value >= 0):
            raise SceneError(f"{where}: {name} must be finite and >= 0, got {value!r}")


def relaxation_time(damping_ratio: float, stiffness: float, total_mass: float, where: str) -> float:
    """Kelvin-Voigt relaxation time tau = kd / ks [s] for an object's damping ratio.

    Args:
        damping_ratio: zeta of the object taken as one spring (>= 0, dimensionless).
        stiffness: That spring's stiffness K [N/m] (Y, EA / L or E L: see the module docstring).
        total_mass: The object's mass M [kg].
        where: Who asks, for the message.

    Returns:
        tau = 2 zeta / sqrt(K / M) [s].
    """
    check_non_negative(where, damping_ratio=damping_ratio)
    check_positive(where, stiffness=stiffness, total_mass=total_mass)
    return 2.0 * damping_ratio / math.sqrt(stiffness / total_mass)
