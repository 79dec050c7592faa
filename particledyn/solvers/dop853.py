"""Adaptive Dormand-Prince 8(5,3) (DOP853 of Hairer, Norsett & Wanner) with embedded error control."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from .. import validate
from ..kernels.solvers import embedded as kernels
from ..kernels.modules import typed_launch
from .embedded import AdaptiveRungeKutta, FusedSteps, _Internal, free_components, stability_polynomial
from .stability import rk_max_stable_dt

__all__ = ["DOP853"]

# The tableau of Hairer's dop853.f, as in SciPy's scipy/integrate/_ivp/dop853_coefficients.py
# (Hairer, Norsett & Wanner, "Solving Ordinary Differential Equations I", 2nd ed., sec. II.10).
# _C[s] is stage s's time fraction; _A[s] the coefficients of stage s's argument on stages 0..s-1.
_C = (0.0,
      0.526001519587677318785587544488e-01,
      0.789002279381515978178381316732e-01,
      0.118350341907227396726757197510,
      0.281649658092772603273242802490,
      0.333333333333333333333333333333,
      0.25,
      0.307692307692307692307692307692,
      0.651282051282051282051282051282,
      0.6,
      0.857142857142857142857142857142,
      1.0)
_A = {
    1: {0: 5.26001519587677318785587544488e-2},
    2: {0: 1.97250569845378994544595329183e-2, 1: 5.91751709536136983633785987549e-2},
    3: {0: 2.95875854768068491816892993775e-2, 2: 8.87627564304205475450678981324e-2},
    4: {0: 2.41365134159266685502369798665e-1, 2: -8.84549479328286085344864962717e-1,
        3: 9.24834003261792003115737966543e-1},
    5: {0: 3.7037037037037037037037037037e-2, 3: 1.70828608729473871279604482173e-1,
        4: 1.25467687566822425016691814123e-1},
    6: {0: 3.7109375e-2, 3: 1.70252211019544039314978060272e-1, 4: 6.02165389804559606850219397283e-2,
        5: -1.7578125e-2},
    7: {0: 3.70920001185047927108779319836e-2, 3: 1.70383925712239993810214054705e-1,
        4: 1.07262030446373284651809199168e-1, 5: -1.53194377486244017527936158236e-2,
        6: 8.27378916381402288758473766002e-3},
    8: {0: 6.24110958716075717114429577812e-1, 3: -3.36089262944694129406857109825,
        4: -8.68219346841726006818189891453e-1, 5: 2.75920996994467083049415600797e1,
        6: 2.01540675504778934086186788979e1, 7: -4.34898841810699588477366255144e1},
    9: {0: 4.77662536438264365890433908527e-1, 3: -2.48811461997166764192642586468,
        4: -5.90290826836842996371446475743e-1, 5: 2.12300514481811942347288949897e1,
        6: 1.52792336328824235832596922938e1, 7: -3.32882109689848629194453265587e1,
        8: -2.03312017085086261358222928593e-2},
    10: {0: -9.3714243008598732571704021658e-1, 3: 5.18637242884406370830023853209,
         4: 1.09143734899672957818500254654, 5: -8.14978701074692612513997267357,
         6: -1.85200656599969598641566180701e1, 7: 2.27394870993505042818970056734e1,
         8: 2.49360555267965238987089396762, 9: -3.0467644718982195003823669022},
    11: {0: 2.27331014751653820792359768449, 3: -1.05344954667372501984066689879e1,
         4: -2.00087205822486249909675718444, 5: -1.79589318631187989172765950534e1,
         6: 2.79488845294199600508499808837e1, 7: -2.85899827713502369474065508674,
         8: -8.87285693353062954433549289258, 9: 1.23605671757943030647266201528e1,
         10: 6.43392746015763530355970484046e-1},
    # the 8th-order weights b (the argument of the FSAL stage 12)
    12: {0: 5.42937341165687622380535766363e-2, 5: 4.45031289275240888144113950566,
         6: 1.89151789931450038304281599044, 7: -5.8012039600105847814672114227,
         8: 3.1116436695781989440891606237e-1, 9: -1.52160949662516078556178806805e-1,
         10: 2.01365400804030348374776537501e-1, 11: 4.47106157277725905176885569043e-2},
}
# err5 = sum_j E5_j k_j (the 5th-order estimate); err3 = b - bhh (the 3rd-order one): E3 = b
# minus bhh1 = 0.244094488188976377952755905512 at stage 0, bhh2 = 0.733846688281611857341361741547
# at stage 8, bhh3 = 0.220588235294117647058823529412e-1 at stage 11.
_E5 = {0: 0.1312004499419488073250102996e-1, 5: -0.1225156446376204440720569753e+1,
       6: -0.4957589496572501915214079952, 7: 0.1664377182454986536961530415e+1,
       8: -0.3503288487499736816886487290, 9: 0.3341791187130174790297318841,
       10: 0.8192320648511571246570742613e-1, 11: -0.2235530786388629525884427845e-1}
_BHH = {0: 0.244094488188976377952755905512, 8: 0.733846688281611857341361741547,
        11: 0.220588235294117647058823529412e-1}


def tableau() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The method as arrays: C [12], A [13, 12] (row 12 the weights b) and E [2, 12] (E5, E3)."""
    a = np.zeros((13, 12))
    for s, row in _A.items():
        for j, value in row.items():
            a[s, j] = value
    e = np.zeros((2, 12))
    for j, value in _E5.items():
        e[0, j] = value
    e[1] = a[12]
    for j, value in _BHH.items():
        e[1, j] -= value
    return np.array(_C), a, e


def pattern() -> tuple:
    """The tableau's non-zero pattern for the fused stages' generated sums: (rows, e5, e3), rows[s]
    the columns j > 0 with A[s, j] != 0 (rows 0 .. 12), e5 / e3 those of E5 / E3 (the columns with a
    coefficient 0 in the system's precision too: none of the non-zero entries rounds to 0 in float32)."""
    _, a, e = tableau()
    rows = tuple(tuple(int(j) for j in np.flatnonzero(a[s, 1:s]) + 1) for s in range(13))
    return (rows,) + tuple(tuple(int(j) for j in np.flatnonzero(e[r, 1:]) + 1) for r in range(2))


def first_trial(d0: float, d1: float, interval: float) -> float:
    """Hairer's trial step h0 [s] from the RMS norms of y and f over the tolerances: 0.01 d0 / d1, 1e-6
    where either is tiny, and 1e-6 too where a norm overflowed (atol = 1e-200 over |f| ~ 10: d1 = inf
    made h0 = 0, and the next norm's division by it a ZeroDivisionError); at most ``interval``."""
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    if not (h0 > 0.0 and math.isfinite(h0)):
        h0 = 1e-6
    return min(h0, interval)


def first_size(h0: float, d1: float, d2: float, interval: float, order: int) -> float:
    """Hairer's first step [s]: min(100 h0, (0.01 / max(d1, d2))^(1 / (order + 1)), interval), with
    d2 = |f(y + h0 f) - f| / h0 normed; h0 itself where an overflowed norm made that 0 (the step
    controller takes it from there)."""
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / (order + 1))
    h = min(100.0 * h0, h1, interval)
    return h if h > 0.0 and math.isfinite(h) else h0


class DOP853(AdaptiveRungeKutta):
    """Dormand-Prince 8(5,3): adaptive explicit Runge-Kutta of order 8 (Hairer's DOP853).

    12 stages, the last the first of the next step (FSAL: 12 deriv_eval calls per internal step).
    Hairer's error estimate combines the embedded 5th- and 3rd-order estimates, with
    sc_i = atol + rtol max(|y0_i|, |y1_i|) over the N free particles' state components:

        err = h S5 / sqrt(N (S5 + 0.01 S3)),   S5 = sum_i (err5_i / sc_i)^2,  S3 = sum_i (err3_i / sc_i)^2

    (it behaves like the 5th-order estimate where that is small against the 3rd-order one, and
    like an 8th-order one in h). A step is accepted when err < 1; the next step is
    h * clip(0.9 err^(-1/8), 0.2, 10), without growth right after a rejection; the very first
    step is chosen as Hairer's (and SciPy's ``select_initial_step``) from the norms of y, f and
    the change of f over a trial Euler step. This is SciPy's ``DOP853`` controller, so the two
    take the same steps on the same problem.

    ``step(system, dt)`` advances exactly ``dt``; the internal step size is remembered between
    calls, and a step cut short to land on ``dt`` does not shrink it. Colliders respond once per
    outer step. ``stability_limit`` is inf (the internal steps shrink on stiff systems, to about
    omega_max h ~ 6).

    Args:
        rtol: Relative tolerance per component; None: the precision's default (1e-6 in float64,
            1e-4 in float32), resolved when the solver first meets a system. Tolerances the
            precision cannot resolve (below 100 eps) are refused with SceneError.
        atol: Absolute tolerance per component [m or m/s]; None: the precision's default (1e-9
            in float64, 1e-4 in float32; see :attr:`default_tolerances`).
        max_steps: Most internal steps (accepted and rejected) per outer step; more raises
            InstabilityError.
        first_step: The first internal step [s]; None chooses it as Hairer does.
        adaptive: False takes exactly one internal step of ``dt`` per ``step`` with no error
            control (the fixed-step 8th-order method, for convergence studies); it is then stable
            for omega dt < 5.96 (imaginary axis) and c dt < 6.39 (real axis).

    The counts and tolerances in use are :class:`AdaptiveRungeKutta`'s attributes.
    """

    name = "dop853"
    order = 8
    evals_per_step = 12
    last = 12
    max_factor = 10.0
    #: err ~ h^(error_order + 1): the controller's exponent is -1 / 8.
    error_order = 7
    #: (rtol, atol) per precision when not given. float32 gets atol 1e-4 [m, m/s], where RK45 has
    #: 1e-6: DOP853's error weights (sum |E5| = 4.5 against RK45's 0.14) amplify the float32
    #: rounding of the stage arguments, ~ h omega^2 eps |x|, and a tighter atol chases that noise
    #: (on the hanging cloth, 1e-6 took 21x the steps of 1e-4 for the same error, 5e-7 m).
    default_tolerances = {"float32": (1e-4, 1e-4), "float64": (1e-6, 1e-9)}

    fixed_limits = (5.96, 6.39)
    control_kernel = kernels.dop853_control

    @validate.keywords()
    def __init__(self, *, rtol: float | None = None, atol: float | None = None, max_steps: int = 100_000,
                 first_step: float | None = None, adaptive: bool = True):
        super().__init__(rtol=rtol, atol=atol, max_steps=max_steps, adaptive=adaptive)
        # (float() took True as 1 s and "1e-3" as 1 ms, in silence)
        self.first_step = None if first_step is None else validate.positive(first_step, f"{self.name}: first_step")
        self._errors = None     # (system id, dim, precision) -> the reference path's error terms and sum

    def max_stable_dt(self, system) -> float:
        """inf when adaptive (the internal steps adapt); with ``adaptive=False`` the largest dt at
        which the 8th-order method's stability polynomial holds every mode of the scene."""
        if self.adaptive:
            return math.inf
        _, a, _ = tableau()
        return rk_max_stable_dt(stability_polynomial(a[:12], a[12]), system.omega_max(), system.damping_floor(),
                                system.damping_rate_max())

    # --- device arrays ------------------------------------------------------------------------

    def _coefficients(self, system):
        key = (system.device, system.precision.name)
        if self._coeffs is None or self._coeffs[0] != key:
            _, a, e = tableau()
            sc, dev = system.precision.scalar, system.device
            self._coeffs = (key, wp.array(a, dtype=sc, device=dev), wp.array(e, dtype=sc, device=dev))
        return self._coeffs[1], self._coeffs[2]

    def _error_arrays(self, system):
        """The error terms [2n] of vec2 (|err5 / sc|^2, |err3 / sc|^2 per 3-vector of the state) and their sum."""
        key = (id(system), system.dim, system.precision.name)
        if self._errors is None or self._errors[0] != key:
            vec2 = wp.vec2d if system.precision.name == "float64" else wp.vec2f
            dev = system.device
            self._errors = (key, wp.empty(2 * system.particle_count, dtype=vec2, device=dev),
                            wp.empty(1, dtype=vec2, device=dev))
        return self._errors[1:]

    # --- the method -----------------------------------------------------------------------------

    def error_sums(self, system, vec, w, sums, rtol, atol) -> wp.array:
        """The sums (S5, S3) of the last step's scaled squared error terms, into ``sums`` [1] on the device."""
        _, e = self._coefficients(system)
        vy, vy1, _, vk = vec
        typed_launch(kernels.dop853_error, dim=vy.size, inputs=[e, vy, vy1, vk, system.scalar(atol), system.scalar(rtol)],
                  outputs=[w], device=system.device)
        wp.utils.array_sum(w, out=sums)
        return sums

    def initial_step(self, system, y, f0, arg, out, t, interval, rtol, atol) -> float:
        """Hairer's starting step (SciPy's ``select_initial_step``) over the free components:
        h0 = 0.01 |y|/|f| (1e-6 if either is tiny), h1 = (0.01 / max(|f|, |f(y + h0 f) - f| / h0))^(1/8),
        h = min(100 h0, h1, interval), with RMS norms of the components over atol + rtol |y_i|."""
        mask = free_components(system)
        y0 = y.numpy().astype(np.float64)
        f = f0.numpy().astype(np.float64)
        scale = atol + np.abs(y0[mask]) * rtol

        def rms(v):
            with np.errstate(over="ignore"):  # (a tiny atol: inf, taken by first_trial and first_size)
                return float(np.sqrt(np.mean((v / scale) ** 2)))

        d0, d1 = rms(y0[mask]), rms(f[mask])
        h0 = first_trial(d0, d1, interval)
        arg.assign((y0 + h0 * f).astype(system.precision.np_dtype))
        f1 = self.evaluate(system, arg, t + h0, out).numpy().astype(np.float64)
        return first_size(h0, d1, rms(f1[mask] - f[mask]) / h0, interval, self.error_order)

    def _make_fused(self, system, rtol, atol) -> FusedSteps:
        a, e = self._coefficients(system)
        vec2 = wp.vec2d if system.precision.name == "float64" else wp.vec2f
        w = wp.empty(2 * system.particle_count, dtype=vec2, device=system.device)
        sums = wp.zeros(1, dtype=vec2, device=system.device)
        return FusedSteps(system, kernels.Method(self.last, pattern()), a, e, _C + (1.0,), w, sums, (rtol, atol))

    def _internal(self, system, fast, rtol, atol) -> _Internal:
        work = self.workspace(system, vectors=True)
        y, y1, arg, k, rows, vec = work
        w, sums = self._error_arrays(system)
        f0 = rows[0] if fast is None else fast.f0

        def first(t0, interval):
            return self.first_step or self.initial_step(system, current(), f0, arg, rows[1], t0, interval, rtol, atol)

        if fast is not None:
            def current():
                return fast.y

            def attempt(t, hs, free_count):
                fast.step(t, hs)
                return fast.sums

            return _Internal(current, f0, fast.w, attempt, fast.accept, first)

        def current():
            return y

        def attempt(t, hs, free_count):
            self.reference_stages(system, self._coefficients(system)[0], _C + (1.0,), work, t, hs)
            return self.error_sums(system, vec, w, sums, rtol, atol) if self.adaptive else None

        def accept():
            wp.copy(y, y1)
            wp.copy(rows[0], rows[12])  # FSAL: the last stage is f at the new state

        return _Internal(current, f0, w, attempt, accept, first)

    def _worst_particle(self, system, w) -> int:
        err5 = w.numpy()[:, 0]  # per 3-vector of the state
        return int(np.argmax(np.nan_to_num(err5, nan=np.inf))) % system.particle_count
