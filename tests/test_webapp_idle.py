"""The web app under idle and half-sent connections: they wait in one selector loop, never in a
request thread, so a fresh request is still answered at once."""

import http.client
import json
import resource
import socket
import threading
import time

import pytest

from particledyn.sandbox import Sandbox
from particledyn.webapp import HEAD_TIMEOUT, MAX_WAITING, SandboxServer

IDLE = 1000


def rss_bytes() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise AssertionError("no VmRSS")


@pytest.fixture
def fds():
    """Room for 1,000 client and 1,000 server sockets in this one process."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    want = 2 * IDLE + 512
    if soft < want:
        if hard != resource.RLIM_INFINITY and hard < want:
            pytest.skip(f"the file descriptor limit ({hard}) is below {want}")
        resource.setrlimit(resource.RLIMIT_NOFILE, (want, hard))
    yield
    resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


@pytest.fixture
def server():
    logs = []
    s = SandboxServer(Sandbox(gravity=0.0, drag=0.0, floor=None), port=0, log=logs.append)
    s.paused = True
    s.start()
    yield s
    s.stop()
    assert logs == []
    assert [t for t in threading.enumerate() if t.name.startswith("particledyn-")] == []


def get_state(server, timeout=10.0):
    """(status, seconds) of one fresh GET /api/state."""
    t0 = time.perf_counter()
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=timeout)
    try:
        conn.request("GET", "/api/state", headers={"Host": f"127.0.0.1:{server.port}",
                                                   "Authorization": f"Bearer {server.token}"})
        r = conn.getresponse()
        json.loads(r.read())
        return r.status, time.perf_counter() - t0
    finally:
        conn.close()


def half_request(server) -> bytes:
    return f"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nAuthorization: Bearer".encode()


def test_a_thousand_idle_connections_do_not_stall_a_fresh_request(server, fds):
    assert get_state(server)[0] == 200  # warm: the first request is not the measured one
    before = rss_bytes()
    idle = []
    try:
        for k in range(IDLE):
            s = socket.create_connection(("127.0.0.1", server.port), timeout=10)
            if k % 2:
                s.sendall(half_request(server))  # half a request, then silence
            idle.append(s)
        time.sleep(0.3)  # all of them accepted and waiting
        status, seconds = get_state(server)
        assert status == 200 and seconds < 1.0, seconds
        grown = rss_bytes() - before
        assert grown < 50e6, f"memory grew by {grown / 1e6:.1f} MB"
        # the cap: only the newest MAX_WAITING wait; the oldest were closed (they read end of file)
        assert server.httpd.dropped >= IDLE - MAX_WAITING
        idle[0].settimeout(5.0)
        assert idle[0].recv(1) == b""
    finally:
        for s in idle:
            s.close()
    assert get_state(server)[0] == 200


def test_a_half_sent_head_is_closed_after_the_head_timeout(fds):
    logs = []
    server = SandboxServer(Sandbox(gravity=0.0, drag=0.0, floor=None), port=0, log=logs.append, workers=1,
                           head_timeout=0.4)
    server.paused = True
    server.start()
    try:
        assert HEAD_TIMEOUT <= 2.0 and server.head_timeout == 0.4
        slow = socket.create_connection(("127.0.0.1", server.port), timeout=10)
        slow.sendall(half_request(server))
        t0 = time.perf_counter()
        # the only worker is free meanwhile
        assert get_state(server)[0] == 200 and server.httpd.peak_workers == 1
        assert slow.recv(1) == b""  # closed, unanswered
        assert 0.3 < time.perf_counter() - t0 < 2.0
        slow.close()
        # a kept-alive connection serves request after request, and waits in the loop in between
        conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
        for _ in range(3):
            conn.request("GET", "/api/state", headers={"Host": f"127.0.0.1:{server.port}",
                                                       "Authorization": f"Bearer {server.token}"})
            r = conn.getresponse()
            assert r.status == 200 and "positions" in json.loads(r.read())
        assert get_state(server)[0] == 200  # the kept-alive one does not hold the only worker
        conn.close()
    finally:
        server.stop()
    assert logs == []


def test_many_half_sent_heads_never_hold_the_workers():
    server = SandboxServer(Sandbox(gravity=0.0, drag=0.0, floor=None), port=0, workers=2)
    server.paused = True
    server.start()
    idle = []
    try:
        for _ in range(200):  # far more than the workers, far fewer than the cap
            s = socket.create_connection(("127.0.0.1", server.port), timeout=10)
            s.sendall(half_request(server))
            idle.append(s)
        time.sleep(0.2)
        status, seconds = get_state(server)
        assert status == 200 and seconds < 1.0 and server.httpd.dropped == 0
    finally:
        for s in idle:
            s.close()
        server.stop()
