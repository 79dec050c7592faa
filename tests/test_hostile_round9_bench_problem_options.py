"""``bench accuracy`` options that only some problems read, given with none of those problems:
``--problems spring --duration 3`` ran the spring's own T = 5 s (``--quick``: 2 s), ``--problems
stiff-cloth --size 12`` the stiff cloth's own size, ``--budget 10`` without a hanging cloth nothing
under a budget: the option was dropped in silence. Now it is refused in one line, naming the problems
that read it, before any work; with one of them among the problems it is taken."""

import pytest

import particledyn.bench as bench
from particledyn.bench import build_parser
from particledyn.bench.problems import problems
from particledyn.cli import main as cli_main

from hostile import BenchStarted, stop_bench_work


@pytest.fixture
def no_work(monkeypatch):
    stop_bench_work(monkeypatch)


@pytest.mark.parametrize("argv,says", [
    (["--problems", "spring", "--duration", "3"], "bench accuracy: --duration applies to the problems cloth, "
                                                  "stiff-cloth, hanging-cloth-N; the problems run (spring) read none"),
    (["--problems", "stiff-cloth", "--size", "12"], "--size applies to the problem cloth; the problems run (stiff-cloth)"),
    (["--problems", "spring,projectile", "--stiffness", "5"], "--stiffness applies to the problem cloth"),
    (["--budget", "10"], "--budget applies to the problem hanging-cloth-N; the problems run (spring, projectile, "
                         "cloth, stiff-cloth)"),
])
def test_an_option_no_problem_run_reads_is_refused(argv, says, capsys, no_work):
    status = cli_main(["bench", "accuracy", *argv])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and says in err, err


@pytest.mark.parametrize("argv", [
    ["--problems", "spring,cloth", "--duration", "0.5", "--size", "4", "--stiffness", "20"],
    ["--problems", "stiff-cloth", "--duration", "0.5"],
    ["--problems", "hanging-cloth-8", "--budget", "10", "--duration", "0.05"],
    ["--quick"],
])
def test_an_option_a_problem_reads_is_taken(argv, no_work):
    with pytest.raises(BenchStarted):
        bench.run(build_parser().parse_args(["accuracy", *argv]))


def test_the_problems_that_take_the_duration_use_it():
    got = {p.name: p.duration for p in problems(["spring", "cloth", "stiff-cloth"], duration=0.5)}
    assert got["cloth"] == got["stiff-cloth"] == 0.5 and got["spring"] == 5.0  # (the spring's own)
