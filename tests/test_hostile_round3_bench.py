"""``particledyn bench throughput --watchdog-every N``, documented as the throughput runs' finiteness check
interval, was read by nothing: the reference mode set ``system.watchdog_every = 50`` and the fast modes of
the first solver ran with the system's default of 1 (those of every later solver with the 50 left by the
first reference mode), so the solvers were timed under different watchdogs and the option changed nothing.
Every timed run now checks at the interval given."""

import argparse

import pytest

import importlib

from particledyn.bench import _defaults, build_parser

throughput_module = importlib.import_module("particledyn.bench.throughput")


@pytest.mark.parametrize("every", [7, 0])
def test_every_timed_run_checks_at_the_interval_given(monkeypatch, every):
    seen = []

    def spy(run, steps, repeats, device):  # the timer: what the timed runs' system checks, no timing
        system = run.__defaults__[0]
        seen.append(system.watchdog_every)
        run(steps)
        return [1.0] * repeats

    monkeypatch.setattr(throughput_module, "_time", spy)
    args = build_parser(argparse.ArgumentParser()).parse_args(
        ["throughput", "--sizes", "3", "--steps", "2", "--repeats", "1", "--solvers", "euler,verlet",
         "--watchdog-every", str(every)])
    _defaults(args)
    rows = throughput_module.throughput(args)
    assert len(rows) == len(seen) == 4  # two solvers, eager and reference each (the CPU)
    assert seen == [every] * 4


# --- an option of another benchmark -----------------------------------------------------------------------------

from particledyn.cli import main as cli_main  # noqa: E402


@pytest.mark.parametrize("argv,says", [
    (["throughput", "--tolerances", "1e-3"], "bench throughput: --tolerances applies to bench accuracy"),
    (["throughput", "--size", "64"], "bench throughput: --size applies to bench accuracy, stability"),
    (["throughput", "--max-steps", "10"], "bench throughput: --max-steps applies to bench stability"),
    (["throughput", "--no-peer"], "bench throughput: --no-peer applies to bench accuracy"),
    (["stability", "--sizes", "1024"], "bench stability: --sizes applies to bench throughput"),
    (["stability", "--steps", "5"], "bench stability: --steps applies to bench throughput"),
    (["stability", "--repeats", "3"], "bench stability: --repeats applies to bench throughput, accuracy"),
    (["stability", "--clock", "cpu"], "bench stability: --clock applies to bench accuracy"),
    (["accuracy", "--quick", "--stiffnesses", "1e3"], "bench accuracy: --stiffnesses applies to bench stability"),
    (["accuracy", "--quick", "--watchdog-every", "3"], "bench accuracy: --watchdog-every applies to bench throughput"),
])
def test_an_option_of_another_benchmark_is_refused_in_one_line(argv, says, capsys, monkeypatch):
    import particledyn.bench as bench
    monkeypatch.setattr(bench, "_defaults", lambda args: pytest.fail("the benchmark started"))
    status = cli_main(["bench", *argv])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and says in err, err
    with pytest.raises(bench.SceneError, match=says):  # bench.run from Python too
        bench.run(build_parser().parse_args(argv))


class Started(Exception):
    pass


@pytest.mark.parametrize("argv", [
    ["throughput", "--sizes", "4", "--steps", "20", "--watchdog-every", "50", "--repeats", "2", "--quick"],
    ["stability", "--size", "4", "--max-steps", "400", "--bisections", "8", "--duration", "0.1", "--solvers", "rk4"],
    ["accuracy", "--quick", "--size", "4", "--tolerances", "1e-3", "--clock", "wall", "--repeats", "1", "--no-peer"],
])
def test_the_options_of_each_benchmark_and_their_defaults_pass(monkeypatch, argv):
    import particledyn.bench as bench

    def started(args):
        raise Started(args.kind)

    monkeypatch.setattr(bench, "_defaults", started)
    with pytest.raises(Started):
        bench.run(build_parser().parse_args(argv))


# --- an item given twice ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("argv,says", [
    (["throughput", "--solvers", "verlet,verlet"], "argument --solvers: 'verlet' is given twice in 'verlet,verlet'"),
    (["throughput", "--solvers", "Verlet,verlet"], "argument --solvers: 'verlet' is given twice in 'Verlet,verlet'"),
    (["throughput", "--sizes", "4,8,4"], "argument --sizes: 4 is given twice in '4,8,4'"),
    (["accuracy", "--problems", "spring,spring"], "argument --problems: 'spring' is given twice in 'spring,spring'"),
    (["stability", "--stiffnesses", "1e2,100"], "argument --stiffnesses: 100.0 is given twice in '1e2,100'"),
])
def test_an_item_given_twice_is_refused_in_one_line(argv, says, capsys):
    try:
        status = cli_main(["bench", *argv])
    except SystemExit as e:  # (argparse's own exit)
        status = e.code
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and says in err, err
