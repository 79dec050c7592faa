"""The accuracy study's Markdown header (particledyn.bench.accuracy.report.summary_markdown) says why the SciPy
peers are missing: skipped by --no-peer where SciPy is installed (not "not installed"), in sentences."""

import re

import pytest

from particledyn import bench
from particledyn.bench import accuracy
from particledyn.bench.accuracy import scipy_peer


def test_no_peer_with_scipy_installed_is_said_as_such():
    if not scipy_peer.available():
        pytest.skip("SciPy not installed")
    a = bench.build_parser().parse_args(["accuracy"])
    for k, v in dict(problems=["projectile"], solvers=["rk4"], precision="float64", quick=True, repeats=1, levels=2,
                     tolerances=[1e-3], max_run_seconds=5.0, no_peer=True).items():
        setattr(a, k, v)
    study = bench.work_precision(a, log=lambda m: None)
    assert not any(r["impl"] == "scipy" for r in study["runs"])
    header = accuracy.summary_markdown(study).splitlines()[2]
    assert "not installed" not in header and f"SciPy {scipy_peer.scipy_version()} (peers skipped: --no-peer)." in header
    assert all(s[0].isupper() or s[0] == "-" for s in re.split(r"(?<=\.) ", header) if s), header
