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
