"""The web API read the fields it knew and dropped the rest, in silence: ``POST /api/create {"x": 0,
"y": 1, "mass": 5}`` made a particle of the default 1 kg, ``{"x": 0, "y": 1, "velocities": [[1, 0]]}``
one at rest, ``{"x": 0, "y": 1, "points": [[2, 2]]}`` took the points and dropped x and y, and a typo
(``"vX"``) was a particle at rest. Now a field the endpoint does not read, fields of both its forms, and
``velocities`` without ``points`` are a 400 naming them; nothing is changed."""

import http.client
import json

import pytest

from particledyn.sandbox import Sandbox
from particledyn.webapp import SandboxServer


@pytest.fixture
def server():
    s = SandboxServer(Sandbox(gravity=0.0, drag=0.0, floor=None), port=0, log=lambda line: None)
    s.paused = True
    s.start()
    yield s
    s.stop()


def call(server, path, body):
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
    try:
        conn.request("POST", path, body=json.dumps(body).encode(),
                     headers={"Host": f"127.0.0.1:{server.port}", "Authorization": f"Bearer {server.token}",
                              "Content-Type": "application/json"})
        r = conn.getresponse()
        return r.status, json.loads(r.read())
    finally:
        conn.close()


@pytest.mark.parametrize("path,body,says", [
    ("/api/create", {"x": 0, "y": 1, "mass": 5}, "/api/create: unknown field 'mass' (fields: x, y, vx, vy, points, velocities)"),
    ("/api/create", {"x": 0, "y": 1, "vX": 2}, "/api/create: unknown field 'vX'"),
    ("/api/create", {"x": 0, "y": 1, "velocities": [[1, 0]]}, "/api/create: give x, y, vx, vy or points, velocities, not fields of both"),
    ("/api/create", {"x": 0, "y": 1, "points": [[2, 2]]}, "/api/create: give x, y, vx, vy or points, velocities, not fields of both"),
    ("/api/create", {"velocities": [[1, 0]]}, "/api/create: velocities needs points"),
    ("/api/attach", {"i": 0, "j": 1, "stiffness": 1e4}, "/api/attach: unknown field 'stiffness'"),
    ("/api/attach", {"i": 0, "j": 1, "pairs": [[0, 1]]}, "/api/attach: give i, j or pairs, not fields of both"),
    ("/api/drag", {"i": 0, "x": 1, "y": 1, "z": 5}, "/api/drag: unknown field 'z'"),
    ("/api/nail", {"i": 0, "nail": False}, "/api/nail: unknown field 'nail' (fields: i, nailed)"),
    ("/api/pick", {"x": 0, "y": 0, "r": 1}, "/api/pick: unknown field 'r'"),
    ("/api/pause", {"pause": True}, "/api/pause: unknown field 'pause'"),
    ("/api/clear", {"all": True}, "/api/clear: unknown field 'all' (fields: none)"),
])
def test_a_field_the_endpoint_does_not_read_is_refused(server, path, body, says):
    assert call(server, "/api/create", {"points": [[0, 1], [1, 1]]})[0] == 200
    before = server.sandbox.state()
    status, reply = call(server, path, body)
    assert status == 400 and reply["error"].startswith(says), reply
    assert server.sandbox.state() == before and server.paused


def test_the_fields_it_reads_still_work(server):
    assert call(server, "/api/create", {"x": 0, "y": 1, "vx": 2, "vy": 0}) == (200, {"index": 0})
    assert call(server, "/api/create", {"points": [[1, 1]], "velocities": [[0, 3]]}) == (200, {"indices": [1]})
    assert server.sandbox.state()["velocities"] == [[2.0, 0.0], [0.0, 3.0]]
    assert call(server, "/api/attach", {"i": 0, "j": 1}) == (200, {"spring": 0})
    assert call(server, "/api/nail", {"i": 0, "nailed": True}) == (200, {"nailed": True})
    assert call(server, "/api/release", {}) == (200, {"ok": True})
