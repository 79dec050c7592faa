"""``particledyn bench accuracy --duration 1e-300``: finite and > 0, so it passed the option checks; the
study then ran the spring's and the projectile's sweeps and the cloth's reference (minutes), and only the
cloth's first step (1e-301 s, below float32's smallest normal number) was refused. ``bench stability
--duration 1e-300`` ran every fixed-step solver's trials before its adaptive ones stepped by T / 10. Now
such a duration is refused up front, by name, before any work; a duration whose steps float32 holds
(and float64 alone, for the stability bench) starts."""

import numpy as np
import pytest

import particledyn.bench as bench
from particledyn.bench import build_parser
from particledyn.cli import main as cli_main

from hostile import BenchStarted, stop_bench_work

TINY32 = float(np.finfo(np.float32).tiny)


@pytest.fixture
def no_work(monkeypatch):
    stop_bench_work(monkeypatch)


@pytest.mark.parametrize("argv,says", [
    (["accuracy", "--duration", "1e-300"], r"bench accuracy --duration 1e-300: its steps go down to 4.88e-305 s "
                                           r"(T / 10 over 2^11), below the smallest normal float32 number"),
    (["accuracy", "--quick", "--duration", "1e-36"], r"go down to 3.12e-39 s (T / 10 over 2^5)"),
    (["accuracy", "--precision", "float64", "--duration", "1e-305"], r"below the smallest normal float64 number"),
    (["stability", "--duration", "1e-300"], r"bench stability --duration 1e-300: its steps go down to 1e-301 s "
                                            r"(T / 10), below the smallest normal float32 number"),
])
def test_a_duration_whose_steps_are_lost_is_refused_before_any_work(argv, says, capsys, no_work):
    status = cli_main(["bench", *argv])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and says in err, err
    with pytest.raises(bench.SceneError, match="below the smallest normal"):
        bench.run(build_parser().parse_args(argv))


@pytest.mark.parametrize("argv", [
    ["accuracy", "--quick", "--duration", "0.25"],
    ["accuracy", "--duration", str(10 * 2**11 * TINY32 * 1.01)],  # (the finest step just above float32's)
    ["stability", "--precision", "float64", "--duration", "1e-300"],
])
def test_a_duration_the_precision_holds_starts(argv, no_work):
    with pytest.raises(BenchStarted):
        bench.run(build_parser().parse_args(argv))
