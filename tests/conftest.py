"""Shared test fixtures: the devices and precisions to test on, and the variants left to the slow run.

Tests run on the CPU, and on CUDA as well where a CUDA device is present. Set
``PD_TEST_DEVICES=cuda:0`` (comma-separated) to choose the devices explicitly.
"""

import fnmatch
import os

import pytest
import warp as wp

import particledyn as pd

pd.init_warp()  # quietly: no banner or missing-driver warning from each worker process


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


# Variants left to the slow run (``pytest -m slow``, which CI runs too): each compiles again, in the
# other precision or for another scene, kernels that a test of the default run still compiles and
# checks (named beside it). Keyed by (file, test, parameter-id pattern); a key that matches no test of
# a collected file is an error, so a renamed test cannot silently come back to the default run.
SLOW_VARIANTS = {
    # the scene matrix in float64 for the scenes other than the hanging cloth: the hanging cloth runs
    # every solver in float64 (the adaptive ones at float64's default tolerances), the other scenes run
    # every solver in float32, and test_fastpath.py holds every fused solver (with and without planes)
    # to the reference in both precisions
    **{("test_scenes.py", "test_every_scene_runs_with_every_solver_or_is_refused_up_front", f"{scene}-*-float64"):
       "hanging-cloth-*-float64; test_fastpath.py::test_fast_path_is_bit_equal_to_the_reference, test_planes_match_the_reference"
       for scene in ("cloth-drop", "rope", "bouncing-balls", "stiff-cloth", "spring-network")},
    # every collider fused with symplectic Euler in float64: symplectic Euler in float32 and Verlet in
    # float64 compile the same collider terms
    ("test_shapes.py", "test_fast_path_equals_the_reference_path_for_every_collider", "symplectic-euler-float64"):
        "[symplectic-euler-float32], [verlet-float64]",
    # the CSR and ELL spring walks in float64: in float32 for both solvers; the scatter walk (the CPU's)
    # in both precisions
    ("test_fastpath.py", "test_every_spring_layout_gives_the_reference_bits", "float64-csr-*"): "[float32-csr-*]",
    ("test_fastpath.py", "test_every_spring_layout_gives_the_reference_bits", "float64-ell-*"): "[float32-ell-*]",
    # graph replay in float64 but for implicit Euler: every solver replays in float32
    **{("test_fastpath.py", "test_graph_replay_equals_eager_stepping", f"*-float64-{name}"): f"[*-float32-{name}]"
       for name in ("symplectic-euler", "verlet", "rk4")},
    # a NaN force in float64: the watchdog's float64 path runs in
    # test_a_blow_up_inside_run_is_named_and_rolled_back_like_the_reference[*-float64-*], every solver in float32
    ("test_fastpath_watchdog.py", "test_a_nan_force_inside_run_stops_like_the_reference", "*-float64-*"):
        "[*-float32-*]; test_a_blow_up_inside_run_is_named_and_rolled_back_like_the_reference[*-float64-*]",
    # batched worlds in float64 for four of the five fixed-step solvers: every solver's batched kernels in
    # float32, symplectic Euler's in float64
    **{("test_batch.py", "test_world_equals_solo_run", f"float64-{name}"): f"[float32-{name}], [float64-symplectic-euler]"
       for name in ("verlet", "euler", "midpoint", "rk4")},
    ("test_batch.py", "test_adaptive_worlds_take_their_own_steps_as_alone", "float64-dop853"):
        "[float32-dop853], [float64-rk45] (one embedded stage module for both)",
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
