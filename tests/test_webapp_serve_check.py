"""``webapp.serve`` (``particledyn interact``) polls its ``check`` while serving, so a signal the command line's
guard only remembered (one that landed in a finalizer during the start-up, where Python swallows exceptions)
still ends it; without a check it serves for its ``duration``."""

from __future__ import annotations

import io
import time

from particledyn import webapp


def test_a_check_that_raises_ends_the_serving_within_a_slice():
    calls = []

    def check():
        calls.append(time.monotonic())
        if len(calls) == 3:
            raise KeyboardInterrupt  # (the guard's Interrupted is one)

    t0 = time.monotonic()
    assert webapp.serve(port=0, duration=60.0, out=io.StringIO(), check=check) == 0
    assert len(calls) == 3
    assert time.monotonic() - t0 < 30.0  # (not the 60 s duration; the start-up's compile included)
    assert all(b - a >= 0.8 * webapp.WAIT_SLICE for a, b in zip(calls, calls[1:]))  # (waits between: no spin)


def test_without_a_check_it_serves_its_duration():
    out = io.StringIO()
    t0 = time.monotonic()
    assert webapp.serve(port=0, duration=0.6, out=out) == 0
    assert time.monotonic() - t0 >= 0.6
    assert out.getvalue().startswith("particledyn interact: open http://127.0.0.1:")
