"""``SandboxServer(fps=...)`` and ``port=...`` unchecked. ``fps=0`` built a server whose simulation
thread died at its first line (``ZeroDivisionError`` in ``1.0 / self.fps``, printed by the thread and
gone): the page was served, the scene never moved, in silence; ``fps=-1`` or ``nan`` made a loop that
never waited; ``fps=True`` ran at 1 frame a second and ``fps="60"`` was parsed. ``port=True`` bound
port 1, ``port=1.9`` port 1 and ``port="8765"`` was parsed. Now both are SceneErrors before anything is
bound, as the other options are."""

import math

import pytest

import particledyn as pd
from particledyn.webapp import SandboxServer


@pytest.mark.parametrize("fps,match", [(0, "must be > 0"), (-1, "must be > 0"), (math.nan, "must be finite"),
                                       (math.inf, "must be finite"), (True, "must be a number"),
                                       ("60", "must be a number")])
def test_fps_must_be_a_positive_number(fps, match):
    with pytest.raises(pd.SceneError, match=rf"interact: fps {match}"):
        SandboxServer(fps=fps, port=0)


@pytest.mark.parametrize("port,match", [(True, "must be an integer"), (1.9, "must be an integer"),
                                        ("8765", "must be an integer"), (-1, "must be >= 0"),
                                        (70000, "must be <= 65535")])
def test_port_must_be_an_integer_port(port, match):
    with pytest.raises(pd.SceneError, match=rf"interact: port {match}"):
        SandboxServer(port=port)


def test_valid_options_serve():
    server = SandboxServer(fps=30, port=0)
    try:
        assert server.fps == 30.0 and server.port > 0
    finally:
        server.stop()
