"""The web app (particledyn.webapp, ``particledyn interact``) on loopback: the API, and each hostile case
of docs/robustness.md answered as promised."""

import http.client
import json
import math
import re
import shutil
import socket
import struct
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest

from particledyn.cli import main
from particledyn.sandbox import Sandbox
from particledyn.webapp import MAX_BODY, MAX_PARTICLES, SandboxServer


def strict_json(raw: bytes):
    """Parses JSON refusing NaN and Infinity (what a browser's JSON.parse accepts)."""
    def refuse(name):
        raise AssertionError(f"not JSON: {name}")
    return json.loads(raw, parse_constant=refuse)


def worker_threads():
    return [t for t in threading.enumerate() if t.name.startswith("particledyn-")]


@pytest.fixture
def serve():
    """Starts SandboxServers on an ephemeral loopback port; stops them, checks no thread outlives them
    and no error line was logged."""
    servers, logs = [], []

    def make(sandbox=None, *, start=True, paused=False, **kw):
        kw.setdefault("port", 0)
        kw.setdefault("log", logs.append)
        server = SandboxServer(sandbox if sandbox is not None else Sandbox(gravity=0.0, drag=0.0, floor=None), **kw)
        server.paused = paused
        servers.append(server)
        return server.start() if start else server

    make.logs = logs
    yield make
    for server in servers:
        server.stop()
    assert worker_threads() == []
    assert logs == []


def call(server, path, body=None, *, token=True, headers=None, method=None):
    """(status, JSON reply) of one request; ``token`` True sends the server's as a Bearer header."""
    h = {"Host": f"127.0.0.1:{server.port}"}
    if token is True:
        h["Authorization"] = f"Bearer {server.token}"
    elif isinstance(token, str):
        h["Authorization"] = f"Bearer {token}"
    data = None
    if body is not None:
        data = body if isinstance(body, bytes) else json.dumps(body, separators=(",", ":")).encode()
        h["Content-Type"] = "application/json"
    for k, v in (headers or {}).items():
        if v is None:
            h.pop(k, None)
        else:
            h[k] = v
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
    try:
        conn.request(method or ("GET" if data is None else "POST"), path, body=data, headers=h)
        r = conn.getresponse()
        raw = r.read()
        assert r.getheader("Content-Type", "").startswith("application/json"), raw[:200]
        return r.status, strict_json(raw)
    finally:
        conn.close()


def exchange(server, data: bytes, *, timeout=10.0) -> tuple[int, dict]:
    """Sends raw bytes, reads the reply until the server closes; (status, JSON body)."""
    with socket.create_connection(("127.0.0.1", server.port), timeout=timeout) as s:
        s.sendall(data)
        reply = b""
        while chunk := s.recv(65536):
            reply += chunk
    head, _, body = reply.partition(b"\r\n\r\n")
    assert b"connection: close" in head.lower()
    return int(head.split()[1]), strict_json(body)


def post_head(server, length, *, content_type="application/json", extra=b"") -> bytes:
    return (f"POST /api/create HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nAuthorization: Bearer {server.token}\r\n"
            f"Content-Type: {content_type}\r\nContent-Length: {length}\r\n").encode() + extra + b"\r\n"


# --- the API ----------------------------------------------------------------------------------------------


def test_http_api_end_to_end(serve):
    server = serve()
    assert server.port > 0 and re.fullmatch(rf"http://127\.0\.0\.1:{server.port}/\?token=[\w-]{{43}}", server.url)
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
    conn.request("GET", f"/?token={server.token}")
    r = conn.getresponse()
    page = r.read().decode()
    conn.close()
    assert r.status == 200 and "<canvas" in page and "/api/create" in page
    assert r.getheader("X-Frame-Options") == "DENY" and "frame-ancestors 'none'" in r.getheader("Content-Security-Policy")
    assert page == (Path(__file__).parents[1] / "particledyn" / "webapp.html").read_text()  # the page is its own file
    assert call(server, "/api/create", {"x": 0.0, "y": 1.0}) == (200, {"index": 0})
    assert call(server, "/api/create", {"x": 0.5, "y": 1.0}) == (200, {"index": 1})
    assert call(server, "/api/create", {"x": 1.0, "y": 1.0}) == (200, {"index": 2})
    assert call(server, "/api/attach", {"i": 0, "j": 1}) == (200, {"spring": 0})
    assert call(server, "/api/nail", {"i": 0}) == (200, {"nailed": True})
    assert call(server, "/api/pick", {"x": 0.98, "y": 1.0, "radius": 0.1}) == (200, {"index": 2})
    assert call(server, "/api/drag", {"i": 2, "x": 2.0, "y": 1.0}) == (200, {"ok": True})
    status, state = call(server, "/api/state")
    assert status == 200 and len(state["positions"]) == 3 and state["springs"] == [[0, 1]]
    assert state["nailed"] == [True, False, False] and state["drag"] == {"particle": 2, "target": [2.0, 1.0]}
    assert state["paused"] is False and state["error"] is None
    assert state["limits"] == {"particles": MAX_PARTICLES, "springs": server.max_springs, "body_bytes": MAX_BODY}
    # the simulation thread runs: the dragged particle moves toward the cursor
    deadline = server.sandbox.time + 0.2
    for _ in range(200):
        if call(server, "/api/state")[1]["time"] > deadline:
            break
        server.wait(0.02)
    status, state = call(server, "/api/state")
    assert state["positions"][2][0] > 1.0 and state["positions"][0] == [0.0, 1.0]
    assert call(server, "/api/release", {}) == (200, {"ok": True})
    assert call(server, "/api/state")[1]["drag"] is None
    # pause stops the clock
    assert call(server, "/api/pause", {"paused": True}) == (200, {"paused": True})
    t = call(server, "/api/state")[1]["time"]
    server.wait(0.1)
    assert call(server, "/api/state")[1]["time"] == t
    assert call(server, "/api/nail", {"i": 0, "nailed": False}) == (200, {"nailed": False})
    # errors: one JSON message each
    status, reply = call(server, "/api/attach", {"i": 0, "j": 9})
    assert status == 400 and "particle 9 does not exist" in reply["error"]
    assert call(server, "/api/create", {"x": "a", "y": 1})[0] == 400
    assert call(server, "/api/create", b"not json")[0] == 400
    assert call(server, "/api/create", b"[1, 2]")[0] == 400
    assert call(server, "/api/nail", {"i": 1, "nailed": "false"})[0] == 400  # a string is not false
    assert call(server, "/api/pause", {"paused": 0})[0] == 400
    assert call(server, "/api/pick", {"x": 0, "y": 1, "radius": -1})[0] == 400
    assert call(server, "/api/nail", {"i": 1.0})[0] == 400
    assert call(server, "/api/nope", {})[0] == 404
    assert call(server, "/api/state", {}, method="PUT")[0] == 501
    assert call(server, "/api/state")[1]["nailed"] == [False, False, False]
    assert call(server, "/api/clear", {}) == (200, {"ok": True})
    assert call(server, "/api/state")[1]["positions"] == []


def test_batch_create_and_attach(serve):
    server = serve(paused=True)
    pts = [[-1.0, 1.0], [-0.5, 1.25], [0.0, 1.0], [0.5, 0.75]]
    status, reply = call(server, "/api/create", {"points": pts, "velocities": [[0, 0], [1, 0], [0, 1], [0.5, -0.5]]})
    assert (status, reply) == (200, {"indices": [0, 1, 2, 3]})
    assert call(server, "/api/create", {"points": []}) == (200, {"indices": []})
    assert call(server, "/api/attach", {"pairs": [[0, 1], [1, 2], [2, 3]]}) == (200, {"springs": [0, 1, 2]})
    state = call(server, "/api/state")[1]
    assert state["positions"] == pts and state["velocities"][1] == [1.0, 0.0]  # exact in float32
    assert state["springs"] == [[0, 1], [1, 2], [2, 3]]
    for bad, match in [({"points": [[0, 1], [2]]}, "rows of numbers"), ({"points": [[0, True]]}, "row 0"),
                       ({"points": [[0, 1]], "velocities": []}, "shape"), ({"pairs": [[0, 1.0]]}, "row 0"),
                       ({"pairs": [[0, 7]]}, "particle 7 does not exist"), ({"points": "0,1"}, "rows")]:
        status, reply = call(server, "/api/attach" if "pairs" in bad else "/api/create", bad)
        assert status == 400 and match in reply["error"], reply
    assert call(server, "/api/state")[1]["springs"] == [[0, 1], [1, 2], [2, 3]] and server.sandbox.particle_count == 4


def test_a_blown_up_state_reports_its_error_in_strict_json(serve):
    sandbox = Sandbox(gravity=0.0, floor=None)
    a, b = sandbox.create(0.0, 1.0), sandbox.create(0.5, 1.0)
    sandbox.attach(a, b, stiffness=1e9)
    sandbox.drag(b, 2.0, 1.0)  # omega dt ~ 75: far past symplectic Euler's limit of 2
    server = serve(sandbox)
    for _ in range(250):
        if server.error:
            break
        server.wait(0.02)
    status, state = call(server, "/api/state")  # strict: no NaN or Infinity anywhere
    assert status == 200 and state["paused"] is True and "blew up" in state["error"] and "\n" not in state["error"]
    assert all(math.isfinite(c) for p in state["positions"] + state["velocities"] for c in p)
    assert call(server, "/api/clear", {}) == (200, {"ok": True})
    state = call(server, "/api/state")[1]
    assert state["paused"] is False and state["error"] is None and state["positions"] == []


def test_a_non_finite_reply_is_never_sent(serve):
    server = serve(paused=True)
    server.sandbox.state = lambda: {"positions": [[float("inf"), 0.0]]}  # whatever the cause
    status, reply = call(server, "/api/state")
    assert status == 500 and "non-finite" in reply["error"]


# --- who may drive it: the token, Host, Origin --------------------------------------------------------------


def test_every_api_call_needs_the_launch_token(serve):
    server, other = serve(paused=True), serve(paused=True)
    assert server.token != other.token and len(server.token) >= 43
    endpoints = [("/api/state", None), ("/api/create", {"x": 0, "y": 1}), ("/api/attach", {"i": 0, "j": 1}),
                 ("/api/nail", {"i": 0}), ("/api/drag", {"i": 0, "x": 0, "y": 0}), ("/api/release", {}),
                 ("/api/pick", {"x": 0, "y": 0}), ("/api/pause", {}), ("/api/clear", {}), ("/api/nope", {})]
    wrong = ["", "x", other.token, server.token[:20], server.token[:-1] + ("A" if server.token[-1] != "A" else "B"), server.token + "x"]
    for path, body in endpoints:
        for token in [None] + wrong:
            status, reply = call(server, path, body, token=token)
            assert status == 403 and "token" in reply["error"], (path, token, reply)
            status, reply = call(server, f"{path}?token={token}", body, token=None)
            assert status == 403 and "token" in reply["error"], (path, token, reply)
    assert server.sandbox.particle_count == 0 and server.paused is True  # nothing happened
    assert call(server, f"/api/create?token={server.token}", {"x": 0, "y": 1}, token=None) == (200, {"index": 0})
    assert call(server, "/api/create", {"x": 1, "y": 1}, token=True) == (200, {"index": 1})
    assert call(server, "/api/state", headers={"Authorization": f"bearer  {server.token} "}, token=None)[0] == 200


def test_a_foreign_host_header_is_refused(serve):
    """DNS rebinding: a page of evil.example whose name now resolves to 127.0.0.1 sends Host: evil.example."""
    server = serve(paused=True)
    p = server.port
    for host in [f"evil.example:{p}", "evil.example", f"127.0.0.1:{p + 1}", "127.0.0.1", f"127.0.0.2:{p}",
                 f"localhost.evil.example:{p}", f"0.0.0.0:{p}"]:
        status, reply = call(server, "/api/create", {"x": 0, "y": 1}, headers={"Host": host})
        assert status == 403 and "host" in reply["error"], host
        conn = http.client.HTTPConnection("127.0.0.1", p, timeout=10)
        conn.request("GET", f"/?token={server.token}", headers={"Host": host})
        assert conn.getresponse().status == 403
        conn.close()
    assert exchange(server, b"GET /api/state HTTP/1.0\r\n\r\n")[0] == 403  # no Host at all
    assert server.sandbox.particle_count == 0
    for k, host in enumerate([f"127.0.0.1:{p}", f"localhost:{p}", f"[::1]:{p}", f"LocalHost:{p}"]):
        assert call(server, "/api/create", {"x": 0, "y": 1}, headers={"Host": host}) == (200, {"index": k})


def test_a_cross_site_post_is_refused(serve):
    server = serve(paused=True)
    p = server.port
    for origin in ["http://evil.example", f"http://evil.example:{p}", "null", f"https://127.0.0.1:{p}",
                   f"http://127.0.0.1:{p + 1}", f"http://localhost:{p}.evil.example"]:
        for ctype in ["application/json", "text/plain"]:  # the token would be needed too: here it is even right
            status, reply = call(server, "/api/create", {"x": 0, "y": 1},
                                 headers={"Origin": origin, "Content-Type": ctype})
            assert status == 403 and "cross-origin" in reply["error"], (origin, ctype)
    assert server.sandbox.particle_count == 0
    for k, origin in enumerate([f"http://127.0.0.1:{p}", f"http://localhost:{p}", f"http://[::1]:{p}", None]):
        assert call(server, "/api/create", {"x": 0, "y": 1}, headers={"Origin": origin}) == (200, {"index": k})


# --- what a request may be -------------------------------------------------------------------------------------


def test_post_must_be_application_json(serve):
    server = serve(paused=True)
    body = b'{"x": 0, "y": 1}'
    for ctype in ["text/plain", "application/x-www-form-urlencoded", "multipart/form-data; boundary=x",
                  "application/jsonx", None]:
        status, reply = call(server, "/api/create", body, headers={"Content-Type": ctype})
        assert status == 415 and "application/json" in reply["error"], ctype
    assert server.sandbox.particle_count == 0
    assert call(server, "/api/create", body, headers={"Content-Type": "application/json; charset=utf-8"})[0] == 200


def test_a_body_over_64_kib_is_refused_unread(serve):
    server = serve(paused=True)
    # 64 MiB announced: answered 413 at once, nothing read or allocated (the headers are all that was sent)
    status, reply = exchange(server, post_head(server, 64 * 1024 * 1024))
    assert status == 413 and reply["limit"] == MAX_BODY == 64 * 1024 and "65536 bytes" in reply["error"]
    # the limit itself is accepted: a body of exactly 64 KiB
    body = b'{"x": 0, "y": 1}'
    body += b" " * (MAX_BODY - len(body))
    assert call(server, "/api/create", body) == (200, {"index": 0})
    assert call(server, "/api/create", body + b" ")[0] == 413
    # a client that sends an over-limit body anyway still reads its 413 (not a reset)
    status, reply = exchange(server, post_head(server, 2 * MAX_BODY) + b" " * (2 * MAX_BODY))
    assert status == 413
    # Expect: 100-continue: no invitation for a body that would be refused, one for a body that will be read
    expect = b"Expect: 100-continue\r\n"
    status, reply = exchange(server, post_head(server, 64 * 1024 * 1024, extra=expect))
    assert status == 413
    with socket.create_connection(("127.0.0.1", server.port), timeout=10) as s:
        s.sendall(post_head(server, 16, extra=expect))
        assert s.recv(25) == b"HTTP/1.1 100 Continue\r\n\r\n"
        s.sendall(b'{"x": 0, "y": 1}')
        assert s.recv(15) == b"HTTP/1.1 200 OK"
    assert server.sandbox.particle_count == 2


def test_a_lying_content_length_never_holds_a_worker(serve):
    server = serve(paused=True, workers=1, timeout=0.3)
    # negative or malformed lengths: 400 at once
    for length in ["-1", "-99999999", "1e3", "0x10", "+5", "5_0", "99999999999999999999999"]:
        status, reply = exchange(server, post_head(server, length))
        assert status == 400 and "Content-Length" in reply["error"], length
    status, reply = exchange(server, post_head(server, 5, extra=b"Content-Length: 5\r\n"))
    assert status == 400 and "more than one" in reply["error"]
    # longer than the body: the only worker is held at most `timeout`, then 408
    liar = socket.create_connection(("127.0.0.1", server.port), timeout=10)
    liar.sendall(post_head(server, 100) + b'{"x": 0')
    # ... and meanwhile another client is answered (after the liar times out)
    assert call(server, "/api/state")[0] == 200
    reply = b""
    while chunk := liar.recv(65536):
        reply += chunk
    liar.close()
    head, _, body = reply.partition(b"\r\n\r\n")
    assert int(head.split()[1]) == 408 and "Content-Length 100" in strict_json(body)["error"]
    # a client that connects and sends nothing is dropped the same way
    idle = socket.create_connection(("127.0.0.1", server.port), timeout=10)
    assert call(server, "/api/state")[0] == 200
    assert idle.recv(1) == b""
    idle.close()
    assert server.sandbox.particle_count == 0 and server.httpd.peak_workers == 1


def test_a_burst_of_100_concurrent_clients_is_all_answered(serve):
    server = serve(paused=True, workers=4)
    n = 100
    barrier, results = threading.Barrier(n), [None] * n

    def client(k):
        try:
            barrier.wait(timeout=30)
            results[k] = call(server, "/api/create", {"x": k / n, "y": 1.0})
        except Exception as e:  # a reset or a timeout
            results[k] = e

    threads = [threading.Thread(target=client, args=(k,)) for k in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    errors = [r for r in results if not (isinstance(r, tuple) and r[0] == 200)]
    assert errors == []
    # each took effect exactly once, and at most `workers` ran at once (the rest waited in the backlog)
    assert sorted(r[1]["index"] for r in results) == list(range(n)) and server.sandbox.particle_count == n
    xs = sorted(p[0] for p in call(server, "/api/state")[1]["positions"])
    np.testing.assert_allclose(xs, np.arange(n) / n, rtol=1e-6)
    assert 1 <= server.httpd.peak_workers <= 4


def test_the_particle_limit_is_a_422_naming_it(serve):
    server = serve(paused=True)
    assert server.max_particles == MAX_PARTICLES == 10_000
    grid = [[k % 10, k // 1000] for k in range(10_000)]  # small integers: 10,000 points fit in 64 KiB
    status, reply = call(server, "/api/create", {"points": grid + [[0, 0]]})
    assert status == 422 and reply["limit"] == 10_000 and "limit of 10000 particles" in reply["error"]
    assert server.sandbox.particle_count == 0  # all or nothing
    status, reply = call(server, "/api/create", {"points": grid})
    assert status == 200 and reply["indices"] == list(range(10_000))
    status, reply = call(server, "/api/create", {"x": 0.0, "y": 1.0})
    assert status == 422 and "limit of 10000 particles" in reply["error"]
    assert server.sandbox.particle_count == 10_000 and len(call(server, "/api/state")[1]["positions"]) == 10_000


def test_the_spring_limit_is_a_422(serve):
    server = serve(paused=True, max_springs=2)
    call(server, "/api/create", {"points": [[0, 1], [1, 1], [2, 1]]})
    assert call(server, "/api/attach", {"pairs": [[0, 1], [1, 2], [2, 0]]})[0] == 422
    assert call(server, "/api/attach", {"pairs": [[0, 1], [1, 2]]}) == (200, {"springs": [0, 1]})
    status, reply = call(server, "/api/attach", {"i": 2, "j": 0})
    assert status == 422 and reply["limit"] == 2 and server.sandbox.spring_count == 2


@pytest.mark.parametrize("body", [b'{"x": NaN, "y": 1}', b'{"x": Infinity, "y": 1}', b'{"x": -Infinity, "y": 1}',
                                  b'{"x": 1e999, "y": 1}', b'{"x": 0, "y": 1, "note": NaN}',
                                  b'{"x": 0, "y": 1, "note": [-1e999]}', b'{"points": [[0, 1], [2, -1e400]]}',
                                  b'{"x": 0, "y": 1, "vx": 1e39}', b'{"x": 1' + b"0" * 400 + b', "y": 1}',
                                  b'{"x": 0, "y": ' + b"[" * 30000 + b"]" * 30000 + b"}",  # deeper than the parser goes
                                  "{\"x\": 0, \"y\": 1, \"\u00e9\": 1}".encode("latin-1")])
def test_nan_and_infinity_are_refused(serve, body):
    server = serve(paused=True)
    status, reply = call(server, "/api/create", body)
    assert status == 400 and reply["error"], reply
    assert server.sandbox.particle_count == 0


# --- clients that go away ---------------------------------------------------------------------------------------


def rst_close(s):
    s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # close with a reset
    s.close()


def test_client_disconnects_leave_no_traceback(serve, capfd):
    server = serve(paused=True, timeout=0.5)
    call(server, "/api/create", {"points": [[k / 100, 1.0] for k in range(2000)]})  # a big state reply
    get = f"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nAuthorization: Bearer {server.token}\r\n\r\n"
    for send in [b"", b"GET /api/sta", get.encode()[:-2], get.encode() * 20, post_head(server, 500) + b'{"x"']:
        for _ in range(3):
            s = socket.create_connection(("127.0.0.1", server.port), timeout=10)
            if send:
                s.sendall(send)
            rst_close(s)
    s = socket.create_connection(("127.0.0.1", server.port), timeout=10)  # gone without a reset too
    s.sendall(get.encode() * 50)
    s.close()
    assert call(server, "/api/state")[0] == 200  # still serving
    server.stop()
    out, err = capfd.readouterr()
    assert "Traceback" not in err and "Error" not in err and out == ""
    assert serve.logs == []


# --- the page passes the token on by itself ----------------------------------------------------------------------

NODE_HARNESS = r"""
const vm = require("vm"), fs = require("fs");
const [pagePath, base, search] = process.argv.slice(1);
const html = fs.readFileSync(pagePath, "utf8");
const script = html.split("<script>")[1].split("</script>")[0];
const listeners = {}, els = {}, statuses = [];
const el = id => ({id, width: 800, height: 600, textContent: "", onclick: null,
  getContext: () => new Proxy({}, {get: () => () => {}}),
  addEventListener: (type, fn) => { listeners[id + ":" + type] = fn; },
  getBoundingClientRect: () => ({left: 0, top: 0})});
let polls = 0;
const ctx = vm.createContext({
  document: {getElementById: id => els[id] ??= el(id)}, location: {search}, URLSearchParams, console, Math, JSON,
  window: {addEventListener: (type, fn) => { listeners["window:" + type] = fn; }},
  fetch: async (path, init) => { const r = await fetch(base + path, init); statuses.push([path, r.status]); return r; },
  requestAnimationFrame: fn => { if (++polls < 3) setTimeout(fn, 0); },
  setTimeout: () => {},
});
vm.runInContext(script, ctx);
(async () => {
  await new Promise(r => setTimeout(r, 300));
  // a left click at pixel (400, 300): world (0, 1.4), empty space -> create
  await listeners["c:mousedown"]({button: 0, shiftKey: false, clientX: 400, clientY: 300, preventDefault() {}});
  console.log(JSON.stringify({statuses, err: els.err.textContent}));
})();
"""


@pytest.mark.skipif(shutil.which("node") is None, reason="needs node to run the page's script")
@pytest.mark.parametrize("with_token", [True, False])
def test_the_page_sends_the_token_of_its_own_address(serve, with_token, tmp_path):
    server = serve(paused=True)
    page = Path(__file__).parents[1] / "particledyn" / "webapp.html"
    search = f"?token={server.token}" if with_token else ""
    run = subprocess.run(["node", "-e", NODE_HARNESS, str(page), server.base_url, search],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    seen = json.loads(run.stdout.strip().splitlines()[-1])
    paths = [p for p, _ in seen["statuses"]]
    assert "/api/state" in paths and "/api/pick" in paths
    if with_token:
        assert all(s == 200 for _, s in seen["statuses"]) and "/api/create" in paths
        assert server.sandbox.particle_count == 1
        np.testing.assert_allclose(server.sandbox.state()["positions"], [[0.0, 1.4]], atol=1e-6)
    else:
        assert all(s == 403 for _, s in seen["statuses"]) and "?token=" in seen["err"]
        assert server.sandbox.particle_count == 0


# --- the command line -----------------------------------------------------------------------------------------------


def test_cli_interact_serves_and_stops_printing_a_tokened_url(capsys):
    tokens = set()
    for _ in range(2):
        assert main(["interact", "--port", "0", "--max-frames", "3"]) == 0
        out = capsys.readouterr().out
        m = re.search(r"http://127\.0\.0\.1:\d+/\?token=([\w-]+)", out)
        assert m and len(m.group(1)) == 43
        tokens.add(m.group(1))
    assert len(tokens) == 2  # a fresh secret each launch
    assert worker_threads() == []


def test_cli_interact_occupied_port_is_one_line_error(capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["interact", "--port", str(port), "--max-frames", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"cannot serve on 127.0.0.1:{port}" in err
    with pytest.raises(SystemExit) as e:
        main(["interact", "--port", "70000"])
    assert e.value.code == 2
