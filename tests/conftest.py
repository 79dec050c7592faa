"""Shared test fixtures: the devices and precisions to test on, and the variants left to the slow run.

Tests run on the CPU, and on CUDA as well where a CUDA device is present. Set
``PD_TEST_DEVICES=cuda:0`` (comma-separated) to choose the devices explicitly.
"""

import fnmatch
import os
import signal
import subprocess

# One BLAS thread per process (before NumPy and SciPy load OpenBLAS; the tests' own commands inherit it):
# the default run has a worker process per core, and two-thread BLAS pools in each spin against each
# other (a dense eigenvalue oracle took over ten times its single-thread CPU time on two cores).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pytest
import warp as wp

import particledyn as pd

pd.init_warp()  # quietly: no banner or missing-driver warning from each worker process
# No test differentiates a kernel: the modules that leave Warp's enable_backward at its default (the
# test files' own kernels, warp.sparse's, the peers' in Newton) compile their forward code only, the
# same code with or without the adjoint beside it (particledyn's own modules set it off themselves).
wp.config.enable_backward = False

# pytest-xdist's worker processes start with SIGINT ignored, and an ignored signal stays ignored in the
# processes they start; the CLI leaves an ignored SIGINT alone (nohup, `cmd &`), so the signal tests'
# commands would never see their Ctrl-C. A worker takes Python's own handler back (its children then
# start with the default, as from a terminal).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def test_devices() -> list[str]:
    chosen = os.environ.get("PD_TEST_DEVICES")
    if chosen:
        return [d.strip() for d in chosen.split(",") if d.strip()]
    return ["cpu"] + (["cuda:0"] if wp.is_cuda_available() else [])


test_devices.__test__ = False  # not a test


@pytest.fixture(params=test_devices())
def device(request):
    return request.param


@pytest.fixture(params=["float32", "float64"])
def precision(request):
    return request.param


@pytest.fixture
def cli_here(capfd):
    """``cli_here(*ARGS)``: the command line's ``main(ARGS)`` in this process, reported as a subprocess's
    run would be (returncode, stdout, stderr), the output captured at the file descriptors (so Warp's
    own lines count too): for the refusals' tests, without a Python start-up and an import of Warp
    each (a few of the same refusals also run in a fresh process)."""
    from particledyn.cli import main

    def run(*args):
        capfd.readouterr()
        try:
            code = main([str(a) for a in args])
        except SystemExit as e:  # (argparse's own exits)
            code = e.code
        out, err = capfd.readouterr()
        return subprocess.CompletedProcess(args, code, out, err)

    return run


# Variants left to the slow run (``pytest -m slow``, which CI runs too): each compiles again, in the
# other precision or for another scene, kernels that a test of the default run still compiles and
# checks (named beside it). Keyed by (file, test, parameter-id pattern); a key that matches no test of
# a collected file is an error, so a renamed test cannot silently come back to the default run.
SLOW_VARIANTS = {
    # the scene matrix in float64: every scene runs every solver in float32; every solver runs in float64
    # in test_colliders.py (the floor, ramps and boxes, the adaptive ones at float64's default
    # tolerances) and test_fastpath.py holds every fused solver (with and without planes) to the
    # reference in both precisions
    **{("test_scenes.py", "test_every_scene_runs_with_every_solver_or_is_refused_up_front", f"{scene}-*-float64"):
       "*-float32; test_colliders.py (CHEAP); test_fastpath.py::test_fast_path_is_bit_equal_to_the_reference, "
       "test_planes_match_the_reference, test_other_solvers_through_run_equal_their_step_loop"
       for scene in ("hanging-cloth", "cloth-drop", "rope", "bouncing-balls", "stiff-cloth", "spring-network")},
    # every collider fused with symplectic Euler (in both precisions): Verlet in float64 compiles the same
    # collider terms and holds every collider to the reference; in float32 the fused closed mesh equals the
    # reference (test_shapes_closed_mesh.py) and a batch's fused moving sphere, box, capsule and SDF equal
    # each world's fused run alone (test_batch_shapes.py)
    **{("test_shapes.py", "test_fast_path_equals_the_reference_path_for_every_collider", f"symplectic-euler-{p}"):
       "[verlet-float64]; test_shapes_closed_mesh.py, test_batch_shapes.py" for p in ("float32", "float64")},
    # the CSR and ELL spring walks in float64: in float32 for both solvers; the scatter walk (the CPU's)
    # in both precisions
    ("test_fastpath.py", "test_every_spring_layout_gives_the_reference_bits", "float64-csr-*"): "[float32-csr-*]",
    ("test_fastpath.py", "test_every_spring_layout_gives_the_reference_bits", "float64-ell-*"): "[float32-ell-*]",
    # the CSR and ELL spring walks with Verlet: the implicit step walks the same springs of the same cloth
    # (zero rest lengths, coincident ends) for its forces with each walk, and its Jacobian products too;
    # the mesh cloth walks CSR and ELL with rest lengths in symplectic Euler's explicit step
    **{("test_fastpath.py", "test_every_spring_layout_gives_the_reference_bits", f"float32-{layout}-verlet"):
       f"[float32-{layout}-implicit-euler]; "
       "test_a_mesh_cloth_with_many_classes_walks_ell_with_rest_lengths_and_gives_the_reference_bits[float32-*-symplectic-euler]"
       for layout in ("csr", "ell", "ell-rest")},
    # the mesh cloth of many classes in float64: in float32 it walks CSR, ELL and ELL with rest lengths
    # with both solvers, the reference's bits
    **{("test_fastpath.py", "test_a_mesh_cloth_with_many_classes_walks_ell_with_rest_lengths_and_gives_the_reference_bits",
        f"float64-{layout}-*"): f"[float32-{layout}-*]" for layout in ("csr", "ell")},
    # graph replay in float64: every solver replays in float32, implicit Euler in float64 in
    # test_fastpath_implicit.py::test_fused_graph_replay_matches_reference[cpu-float64]
    **{("test_fastpath.py", "test_graph_replay_equals_eager_stepping", f"*-float64-{name}"): f"[*-float32-{name}]"
       for name in ("symplectic-euler", "verlet", "rk4", "implicit-euler")},
    # Euler and Midpoint in float64 on the fast path: they are generated by the RK stage generator that
    # RK4 runs in float64 in the same tests (and they run in float32)
    **{("test_fastpath.py", test, f"*-float64-{name}"): f"[*-float64-rk4], [*-float32-{name}]"
       for test in ("test_fast_path_is_bit_equal_to_the_reference", "test_every_force_scene_matches_the_reference_to_rounding")
       for name in ("euler", "midpoint")},
    # planes and the every-force scene in float64 on the fast path: both run every fused solver in float32;
    # the cloth (test_fast_path_is_bit_equal_to_the_reference) holds symplectic Euler, Verlet, RK4 and
    # implicit Euler to the reference in float64, the fused planes in float64 with Verlet in
    # test_colliders.py::test_fast_path_with_planes_matches_the_reference_step and test_shapes.py
    **{("test_fastpath.py", test, "*-float64-*"): f"[*-float32-*]; test_fast_path_is_bit_equal_to_the_reference[*-float64-*]"
       for test in ("test_planes_match_the_reference", "test_every_force_scene_matches_the_reference_to_rounding")},
    # self-contact and the implicit solve through contact, fused, in float64: in float32 the same
    # contact terms and Jacobians, the reference's bits; the implicit fast path in float64 on the cloth
    ("test_contact.py", "test_fast_path_equals_the_reference_bit_for_bit_and_runs_are_deterministic", "float64"):
        "[float32]",
    ("test_implicit_contact.py", "test_implicit_fast_path_equals_reference_through_contact", "float64"):
        "[float32]; test_fastpath.py::test_fast_path_is_bit_equal_to_the_reference[cpu-float64-implicit-euler]",
    # the implicit fast path's network, external-force and floor scenes in float64: each in float32 (the
    # same fused kernels, the reference's bits), and the implicit fast path in float64 on the stiff cloth
    # here and on the cloth of test_fastpath.py
    **{("test_fastpath_implicit.py", "test_fused_step_matches_reference", f"*-float64-{scene}"):
       f"[*-float32-{scene}], [*-float64-stiff-cloth]; "
       "test_fastpath.py::test_fast_path_is_bit_equal_to_the_reference[cpu-float64-implicit-euler]"
       for scene in ("network", "external-force", "floor")},
    # DOP853 on the every-force cloth and the planes, and its blow-up message: RK45 runs both through the
    # same embedded-stage generator (the tableau is its only difference), DOP853's tableau is held to the
    # reference through the fused stages in test_fused_stages_equal_the_reference[*-dop853-*], and its
    # blow-up inside run to the reference's step, time and particle in
    # test_fastpath_watchdog.py::test_a_nan_force_inside_run_stops_like_the_reference[cpu-float32-dop853]
    **{("test_fastpath_rk.py", test, "dop853"): "[rk45]; test_fused_stages_equal_the_reference[*-dop853-*], "
       "test_fastpath_watchdog.py::test_a_nan_force_inside_run_stops_like_the_reference[cpu-float32-dop853]"
       for test in ("test_every_force_scene_and_planes_match_the_reference",
                    "test_instability_message_names_the_step_time_and_particle_as_the_reference")},
    # a batch of implicit worlds in float64: in float32, and the implicit fast path in float64 alone
    ("test_batch_implicit.py", "test_world_equals_the_solo_implicit_run", "float64"):
        "[float32]; test_fastpath.py::test_fast_path_is_bit_equal_to_the_reference[cpu-float64-implicit-euler]",
    # a NaN force in float64: the watchdog's float64 path runs in
    # test_a_blow_up_inside_run_is_named_and_rolled_back_like_the_reference[*-float64-*], every solver in float32
    ("test_fastpath_watchdog.py", "test_a_nan_force_inside_run_stops_like_the_reference", "*-float64-*"):
        "[*-float32-*]; test_a_blow_up_inside_run_is_named_and_rolled_back_like_the_reference[*-float64-*]",
    # a blow-up inside run in float64 but for symplectic Euler: every solver blows up in float32, symplectic
    # Euler in float64 too (every fused step checks what it writes with the one criterion, blew_up)
    **{("test_fastpath_watchdog.py", "test_a_blow_up_inside_run_is_named_and_rolled_back_like_the_reference",
        f"*-float64-{name}-*"): f"[*-float32-{name}-*], [*-float64-symplectic-euler-*]"
       for name in ("euler", "midpoint", "rk4", "verlet")},
    # batched worlds in float64 for four of the five fixed-step solvers: every solver's batched kernels in
    # float32, symplectic Euler's in float64
    **{("test_batch.py", "test_world_equals_solo_run", f"float64-{name}"): f"[float32-{name}], [float64-symplectic-euler]"
       for name in ("verlet", "euler", "midpoint", "rk4")},
    # adaptive batched worlds in float64: RK45 and DOP853 in float32 (one embedded stage module for both),
    # a batch in float64 in test_world_equals_solo_run[float64-symplectic-euler]
    **{("test_batch.py", "test_adaptive_worlds_take_their_own_steps_as_alone", f"float64-{name}"):
       f"[float32-{name}]; test_world_equals_solo_run[float64-symplectic-euler]" for name in ("rk45", "dop853")},
    # the bounce's closed form (apex heights e^2k h, the time to rest) for Euler, Midpoint and RK4 in
    # float64: RK4 in float32 and symplectic Euler, Verlet and implicit Euler in float64 stay (the
    # plane's response is the same hook for every solver; test_fastpath.py holds each fused solver's
    # planes to the reference in both precisions)
    **{("test_colliders.py", "test_ball_apex_heights_and_time_to_rest", f"{name}-float64"):
       "[rk4-float32], [symplectic-euler-float64], [verlet-float64]" for name in ("euler", "midpoint", "rk4")},
    # the bounce's closed form with RK45 (its ~1,000 adaptive steps the longest of them): the plane's
    # response is the same hook, RK45 in float64 stops by friction after v^2 / (2 mu g), slides by the
    # friction law and rests exactly on the floor and the ramp
    ("test_colliders.py", "test_ball_apex_heights_and_time_to_rest", "rk45-float64"):
        "[implicit-euler-float64]; test_friction_stops_a_sliding_particle_after_v2_over_2_mu_g[rk45-float64]",
    # the Coulomb stop v^2 / (2 mu g) for Euler, Midpoint and RK4 in float64, as the bounce above
    **{("test_colliders.py", "test_friction_stops_a_sliding_particle_after_v2_over_2_mu_g", f"{name}-float64"):
       "[rk4-float32], [symplectic-euler-float64], [verlet-float64]" for name in ("euler", "midpoint", "rk4")},
    # sliding down a frictionless ramp (a = g sin theta) but with symplectic Euler: every solver slides by
    # the friction law at mu = 0.15, through the same plane response
    **{("test_colliders.py", "test_sliding_down_a_ramp_follows_the_friction_law", f"0.0-{name}"):
       f"[0.15-{name}], [0.0-symplectic-euler]" for name in ("euler", "midpoint", "rk4", "verlet", "implicit-euler", "rk45")},
    # the hanging chain's static stretch with RK4: with symplectic Euler (the same springs and nails)
    ("test_springs.py", "test_hanging_chain_static_stretch", "rk4"): "[symplectic-euler]",
    # the CPU spring scatter in float64: test_fastpath.py runs it in float64 on the cloth (rest lengths)
    # and the every-force scene (zero-rest springs), bit for bit against the reference
    ("test_fastpath_scatter.py", "test_scatter_term_follows_the_rest_lengths_and_matches_the_reference", "*-float64"):
        "[*-float32]; test_fastpath.py::test_every_spring_layout_gives_the_reference_bits[float64-scatter-*]",
}


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    matched, collected, paths = set(), set(), {}
    for item in items:
        paths[item.path.name] = item.path
        collected.add((item.path.name, item.originalname))
        params = item.callspec.id if hasattr(item, "callspec") else ""
        for key in SLOW_VARIANTS:
            file, name, pattern = key
            if item.path.name == file and item.originalname == name and fnmatch.fnmatchcase(params, pattern):
                item.add_marker(pytest.mark.slow)
                matched.add(key)
    stale = [key for key in SLOW_VARIANTS
             if (key[:2] in collected and key not in matched)
             or (key[0] in paths and f"def {key[1]}(" not in paths[key[0]].read_text())]
    if stale:
        raise pytest.UsageError(f"tests/conftest.py SLOW_VARIANTS names no test: {stale}")
