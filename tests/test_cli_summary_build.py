"""The run summary's ``build`` line: the scene's build time, measured apart from the steps' wall time and
printed before it (the oracle: a build made slower by a known sleep shows at least that sleep)."""

import re
import time

from particledyn.cli import main
from particledyn.cli import run as run_module

SLEEP = 0.25


def test_the_build_line_comes_before_the_wall_time_and_holds_the_builds_own_time(monkeypatch, capsys):
    original = run_module.build

    def slow_build(*args, **kwargs):
        time.sleep(SLEEP)
        return original(*args, **kwargs)

    monkeypatch.setattr(run_module, "build", slow_build)
    assert main(["run", "rope", "--size", "5", "--steps", "3"]) == 0
    lines = capsys.readouterr().out.splitlines()
    keys = [line[:16].strip() for line in lines]
    assert keys.index("build") + 1 == keys.index("wall time")
    build = lines[keys.index("build")]
    assert float(re.match(r"build +(\S+) s \(", build).group(1)) >= SLEEP
    assert build.endswith("before the first step; not in the wall time)")
