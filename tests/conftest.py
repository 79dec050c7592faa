"""Shared test fixtures: the devices to test on and small scene helpers.

Tests run on the CPU, and on CUDA as well where a CUDA device is present. Set
``PD_TEST_DEVICES=cuda:0`` (comma-separated) to choose the devices explicitly.
"""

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
