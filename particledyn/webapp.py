"""``particledyn interact``: the 2-D interactive simulator in a browser, standard library only.

A :class:`SandboxServer` serves one page (``webapp.html``: a canvas and JavaScript) and a small
JSON API on 127.0.0.1, while a simulation thread steps a :class:`~particledyn.sandbox.Sandbox` at
about 60 frames/s. One lock guards the sandbox: API edits land between frames.

Who may drive it: only someone holding the per-launch token of the printed URL
``http://127.0.0.1:PORT/?token=...`` (as Jupyter does). Every API call carries it, as the
``token`` query parameter or an ``Authorization: Bearer`` header; the page reads it from its own
address. Other web pages the user has open cannot drive the server:

- the ``Host`` header must name 127.0.0.1, localhost or [::1] with the port (DNS rebinding: 403);
- an ``Origin`` header, when present, must be one of those (cross-site requests: 403);
- a POST body must be ``Content-Type: application/json`` (415; no cross-site "simple" POST),
  at most ``max_body`` bytes (413), and arrive within ``timeout`` seconds (408); a negative or
  malformed ``Content-Length`` gets 400;
- JSON is strict both ways: NaN, Infinity and numbers beyond float range are refused (400), and
  replies never hold them;
- a connection takes a request thread only once its request head is complete: until then it waits
  in one selector loop (no thread), for at most ``head_timeout`` (2 s) and among at most
  ``max_waiting`` (256) such connections, the oldest closed first, so idle or half-sent
  connections cannot keep anyone else from being answered;
- at most ``workers`` requests are served at once; the others wait for a worker; a client that
  goes away costs nothing.

API (JSON bodies; replies are JSON objects, errors ``{"error": message}`` with a 4xx status):

    GET  /api/state                         the scene (Sandbox.state()) plus "paused", "error",
                                            "dt", "substeps", "solver", "limits"
    POST /api/create   {"x", "y", "vx"?, "vy"?}          -> {"index"}
                       {"points": [[x, y], ...], "velocities"?: [[vx, vy], ...]} -> {"indices"}
    POST /api/attach   {"i", "j"}                        -> {"spring"}
                       {"pairs": [[i, j], ...]}          -> {"springs"}
    POST /api/nail     {"i", "nailed"?: bool}            -> {"nailed"}   (toggles without "nailed")
    POST /api/drag     {"i", "x", "y"}      grab / move the mouse spring
    POST /api/release  {}                   let go
    POST /api/pick     {"x", "y", "radius"?} -> {"index"} (null when none)
    POST /api/pause    {"paused"?: bool}    -> {"paused"}   (toggles without "paused")
    POST /api/clear    {}                   remove everything

Any other field, or fields of both forms of one endpoint, is a 400 naming it (never dropped).

Statuses: 400 bad input (the message names the field), 403 no or wrong token, foreign Host or
Origin, 404 no such endpoint, 408 body too slow, 411 chunked body, 413 body too large, 415 not
JSON, 422 over the particle or spring limit (the message names the limit; ``"limit"`` holds it).
"""

from __future__ import annotations

import contextlib
import functools
import hmac
import json
import math
import queue
import re
import secrets
import selectors
import socket
import sys
import threading
import time
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, HTTPServer
from importlib import resources
from urllib.parse import parse_qs, urlsplit

import numpy as np

from . import validate
from .errors import SceneError
from .sandbox import Sandbox

__all__ = ["SandboxServer", "serve", "page"]

#: Largest request body [bytes].
MAX_BODY = 64 * 1024
#: Seconds a connection may take to send a whole request head before it is closed.
HEAD_TIMEOUT = 2.0
#: Most connections that may wait for their request head at once (the oldest is closed first).
MAX_WAITING = 256
#: Most particles and springs a served sandbox may hold.
MAX_PARTICLES, MAX_SPRINGS = 10_000, 100_000


@functools.cache
def page() -> bytes:
    """The web page (``particledyn/webapp.html``), UTF-8."""
    return resources.files(__package__).joinpath("webapp.html").read_bytes()


class _Refused(Exception):
    """A request answered with an HTTP error status and a one-line message."""

    def __init__(self, status: int, message: str, **extra):
        super().__init__(message)
        self.status, self.message, self.extra = int(status), message, extra


class SandboxServer:
    """The web front end of a :class:`Sandbox`: an HTTP server and a simulation thread.

    Args:
        sandbox: The scene to serve (a default Sandbox if None).
        host, port: Address to bind (port 0 picks a free one; see :attr:`port`).
        fps: Frames per wall-clock second the simulation thread aims for.
        token: The secret every API call must carry (a fresh random one if None).
        max_particles, max_springs: Most particles and springs the scene may grow to (422 beyond).
        max_body: Largest request body [bytes] (413 beyond).
        timeout: Socket read timeout [s] of a request being served: a body slower than this is
            dropped (408).
        workers: Most requests served at once (threads).
        backlog: Listen backlog: connections not yet accepted.
        head_timeout: Seconds a connection may take to send its whole request head (and a
            kept-alive one to start its next) before it is closed; at most ``timeout``.
        max_waiting: Most connections waiting for their request head at once; beyond it the
            oldest is closed. Waiting connections cost a socket and a buffer, never a thread.
        log: Called with one line for each unexpected server error (default: print to stderr).

    Raises:
        SceneError: if the address cannot be bound (e.g. the port is in use) or an option is bad.
    """

    def __init__(self, sandbox: Sandbox | None = None, *, host: str = "127.0.0.1", port: int = 8765,
                 fps: float = 60.0, token: str | None = None, max_particles: int = MAX_PARTICLES,
                 max_springs: int = MAX_SPRINGS, max_body: int = MAX_BODY, timeout: float = 5.0,
                 workers: int = 32, backlog: int = 128, head_timeout: float = HEAD_TIMEOUT,
                 max_waiting: int = MAX_WAITING, log=None):
        self.sandbox = sandbox if sandbox is not None else Sandbox()
        self.lock = threading.Lock()
        # (fps = 0 killed the simulation thread at its first line, in silence; True ran at 1 fps)
        self.fps = validate.positive(fps, "interact: fps")
        port = validate.count(port, "interact: port", maximum=65535)  # (True bound port 1, 1.9 too)
        if token is not None and (not isinstance(token, str) or not token or not token.isascii()):
            raise SceneError("interact: token must be a non-empty ASCII string")
        #: The per-launch secret of the API.
        self.token = token if token is not None else secrets.token_urlsafe(32)
        self._token = self.token.encode()
        for what, value in (("max_particles", max_particles), ("max_springs", max_springs),
                            ("max_body", max_body), ("workers", workers), ("backlog", backlog),
                            ("max_waiting", max_waiting)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise SceneError(f"interact: {what} must be an integer >= 1, got {value!r}")
        if not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and timeout > 0):
            raise SceneError(f"interact: timeout must be a finite number of seconds > 0, got {timeout!r}")
        self.max_particles, self.max_springs, self.max_body = max_particles, max_springs, max_body
        self.timeout = float(timeout)
        if not (isinstance(head_timeout, (int, float)) and math.isfinite(head_timeout) and head_timeout > 0):
            raise SceneError(f"interact: head_timeout must be a finite number of seconds > 0, got {head_timeout!r}")
        #: Seconds a connection may take to send its request head (at most ``timeout``).
        self.head_timeout = min(float(head_timeout), self.timeout)
        self.log = log if log is not None else (lambda line: print(line, file=sys.stderr, flush=True))
        self.paused = False
        #: The last blow-up message (the simulation pauses on one), or None.
        self.error: str | None = None
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        try:
            self.httpd = _HTTPServer((host, int(port)), _handler(self), workers=workers, backlog=backlog,
                                     log=self.log, read_timeout=self.timeout, head_timeout=self.head_timeout,
                                     max_waiting=max_waiting)
        except OSError as e:
            raise SceneError(f"cannot serve on {host}:{port}: {e.strerror or e}") from None
        port = self.port
        names = ["127.0.0.1", "localhost", "[::1]"]
        hosts = {f"{h}:{port}" for h in names} | (set(names) if port == 80 else set())
        #: Host headers accepted (DNS rebinding defence) and Origin headers accepted.
        self.allowed_hosts = frozenset(hosts)
        self.allowed_origins = frozenset(f"http://{h}" for h in hosts)

    @property
    def port(self) -> int:
        return self.httpd.server_address[1]

    @property
    def base_url(self) -> str:
        """``http://HOST:PORT`` (no token)."""
        return f"http://{self.httpd.server_address[0]}:{self.port}"

    @property
    def url(self) -> str:
        """The address to open: ``http://HOST:PORT/?token=...``."""
        return f"{self.base_url}/?token={self.token}"

    # --- lifecycle ---------------------------------------------------------------------------------

    def start(self, max_frames: int | None = None) -> "SandboxServer":
        """Starts the simulation thread (stopping after ``max_frames`` frames if given) and the server thread."""
        sim = threading.Thread(target=self._simulate, args=(max_frames,), name="particledyn-sim", daemon=True)
        web = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.05},
                               name="particledyn-http", daemon=True)
        self._threads = [sim, web]
        sim.start()
        web.start()
        return self

    def wait(self, timeout: float | None = None) -> bool:
        """Blocks until stopped (or ``timeout`` seconds); returns whether it stopped."""
        return self._stop.wait(timeout)

    def stop(self) -> None:
        """Stops the simulation, the server and every request thread, and closes the socket."""
        self._stop.set()
        self.httpd.closing.set()
        for t in self._threads:
            if t.name == "particledyn-http" and t.is_alive():
                self.httpd.shutdown()
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=5.0)
        self.httpd.close_requests(timeout=5.0)
        self.httpd.server_close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    def _simulate(self, max_frames: int | None) -> None:
        period = 1.0 / self.fps
        frames = 0
        next_t = time.perf_counter()
        while not self._stop.is_set():
            with self.lock:
                if not self.paused:
                    try:
                        self.sandbox.step_frame()
                    except Exception as e:  # a blow-up (InstabilityError) or worse: pause and show it
                        self.paused = True
                        self.error = " ".join(str(e).split()) or type(e).__name__
                    frames += 1
            if max_frames is not None and frames >= max_frames:
                self._stop.set()
                break
            next_t += period
            delay = next_t - time.perf_counter()
            if delay > 0:
                self._stop.wait(delay)
            else:
                next_t = time.perf_counter()  # running behind: do not try to catch up

    # --- who may call -------------------------------------------------------------------------------

    def _check_request(self, host: str | None, origin: str | None, query_token: str | None,
                      authorization: str | None) -> None:
        """Raises _Refused(403) unless Host and Origin are local and the token is right."""
        self._check_host(host)
        if origin is not None and origin.lower() not in self.allowed_origins:
            raise _Refused(403, f"cross-origin request from {origin[:100]!r} refused")
        given = [query_token]
        if authorization:
            scheme, _, value = authorization.strip().partition(" ")
            if scheme.lower() == "bearer":
                given.append(value.strip())
        ok = False
        for g in given:  # constant-time compare, every candidate
            if g is not None:
                ok |= hmac.compare_digest(g.encode("utf-8", "surrogateescape"), self._token)
        if not ok:
            raise _Refused(403, "missing or wrong token: open the address that particledyn interact printed "
                                "(http://127.0.0.1:PORT/?token=...)")

    def _check_host(self, host: str | None) -> None:
        """Raises _Refused(403) unless the Host header names this server on loopback."""
        if host is None or host.strip().lower() not in self.allowed_hosts:
            raise _Refused(403, f"host {host[:100] if host else host!r} refused: use http://127.0.0.1:{self.port}/")

    # --- the API -------------------------------------------------------------------------------------

    def handle(self, method: str, path: str, body: dict) -> tuple[int, dict]:
        """Runs one (authorized) API call under the lock; returns (HTTP status, JSON reply)."""
        sb = self.sandbox
        with self.lock:
            if method == "GET" and path == "/api/state":
                state = sb.state()
                state.update(paused=self.paused, error=self.error, dt=sb.dt, substeps=sb.substeps,
                             solver=sb.solver.name,
                             limits={"particles": self.max_particles, "springs": self.max_springs,
                                     "body_bytes": self.max_body})
                return 200, state
            if method != "POST":
                return 404, {"error": f"no such endpoint: {method} {path}"}
            _check_fields(path, body)
            if path == "/api/create":
                if "points" in body:
                    points = _array(body, "points", float)
                    velocities = _array(body, "velocities", float) if "velocities" in body else None
                    self._check_limit("particles", sb.particle_count, len(points), self.max_particles)
                    return 200, {"indices": sb.create_many(points, velocities).tolist()}
                self._check_limit("particles", sb.particle_count, 1, self.max_particles)
                return 200, {"index": sb.create(_num(body, "x"), _num(body, "y"), _num(body, "vx", 0.0),
                                                _num(body, "vy", 0.0))}
            if path == "/api/attach":
                if "pairs" in body:
                    pairs = _array(body, "pairs", int)
                    self._check_limit("springs", sb.spring_count, len(pairs), self.max_springs)
                    return 200, {"springs": sb.attach_many(pairs).tolist()}
                self._check_limit("springs", sb.spring_count, 1, self.max_springs)
                return 200, {"spring": sb.attach(_get(body, "i"), _get(body, "j"))}
            if path == "/api/nail":
                i = _get(body, "i")
                if "nailed" not in body:
                    return 200, {"nailed": sb.toggle_nail(i)}
                nailed = _bool(body, "nailed")
                (sb.nail if nailed else sb.unnail)(i)
                return 200, {"nailed": nailed}
            if path == "/api/drag":
                sb.drag(_get(body, "i"), _num(body, "x"), _num(body, "y"))
                return 200, {"ok": True}
            if path == "/api/release":
                sb.release()
                return 200, {"ok": True}
            if path == "/api/pick":
                return 200, {"index": sb.pick(_num(body, "x"), _num(body, "y"), _num(body, "radius", 0.1))}
            if path == "/api/pause":
                self.paused = (not self.paused) if "paused" not in body else _bool(body, "paused")
                return 200, {"paused": self.paused}
            if path == "/api/clear":
                sb.clear()
                if self.error is not None:  # a fresh start after a blow-up
                    self.error, self.paused = None, False
                return 200, {"ok": True}
            return 404, {"error": f"no such endpoint: {method} {path}"}

    @staticmethod
    def _check_limit(what: str, have: int, more: int, limit: int) -> None:
        if have + more > limit:
            raise _Refused(422, f"too many {what}: {have} + {more} would exceed the limit of {limit} {what}",
                           limit=limit)


# --- the fields of a JSON body ---------------------------------------------------------------------

#: Each endpoint's fields, in the groups that exclude each other (one particle or many, one spring or many).
_FIELDS = {"/api/create": (("x", "y", "vx", "vy"), ("points", "velocities")), "/api/attach": (("i", "j"), ("pairs",)),
           "/api/nail": (("i", "nailed"),), "/api/drag": (("i", "x", "y"),), "/api/release": ((),),
           "/api/pick": (("x", "y", "radius"),), "/api/pause": (("paused",),), "/api/clear": ((),)}


def _check_fields(path: str, body: dict) -> None:
    """SceneError for a field the endpoint does not read (``"mass"`` on create was dropped, in silence: a
    particle of the default mass), or for fields of both its forms (``"x"`` beside ``"points"``)."""
    groups = _FIELDS.get(path)
    if groups is None:
        return
    known = [key for group in groups for key in group]
    unknown = [key for key in body if key not in known]
    if unknown:
        allowed = ", ".join(known) or "none"
        raise SceneError(f"{path}: unknown field {str(unknown[0])[:40]!r} (fields: {allowed})")
    used = [group for group in groups if any(key in body for key in group)]
    if len(used) > 1:
        raise SceneError(f"{path}: give {', '.join(used[0])} or {', '.join(used[1])}, not fields of both")
    if path == "/api/create" and "velocities" in body and "points" not in body:
        raise SceneError("/api/create: velocities needs points")


def _get(body: dict, key: str):
    if key not in body:
        raise SceneError(f"missing field {key!r}")
    return body[key]


def _num(body: dict, key: str, default: float | None = None) -> float:
    if default is not None and key not in body:
        return default
    value = _get(body, key)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SceneError(f"field {key!r} must be a number, got {value!r:.60}")
    try:
        return float(value)
    except OverflowError:
        raise SceneError(f"field {key!r} is out of range: {value!r:.60}") from None


def _bool(body: dict, key: str) -> bool:
    value = _get(body, key)
    if not isinstance(value, bool):
        raise SceneError(f"field {key!r} must be true or false, got {value!r:.60}")
    return value


def _array(body: dict, key: str, kind: type) -> np.ndarray:
    """Field ``key`` as an array of rows of two numbers (``kind`` float) or integers (``kind`` int)."""
    value = _get(body, key)
    what = "[x, y] rows of numbers" if kind is float else "[i, j] rows of integers"
    if not isinstance(value, list):
        raise SceneError(f"field {key!r} must be a list of {what}")
    a = np.array(value, dtype=object).reshape(-1, 2) if not value else np.array(value, dtype=object)
    if a.ndim != 2 or a.shape[1] != 2:  # ragged rows, rows of another length, or not rows at all
        raise SceneError(f"field {key!r} must be a list of {what}")
    types = np.frompyfunc(type, 1, 1)(a)
    ok = (types == int) | (types == float) if kind is float else (types == int)
    if not np.all(ok):
        row = int(np.argmax(~ok.all(axis=1)))
        raise SceneError(f"field {key!r}: row {row} is {value[row]!r:.60}, not two {what.split(' of ')[1]}")
    try:
        return a.astype(np.float64 if kind is float else np.int64)
    except OverflowError:
        raise SceneError(f"field {key!r}: a value is out of range") from None


def _finite_float(text: str) -> float:
    f = float(text)
    if not math.isfinite(f):
        raise ValueError(f"number {text[:40]} is out of range")
    return f


def _no_constant(name: str):
    raise ValueError(f"{name} is not JSON")


def _loads(raw: bytes) -> dict:
    """A request body as a JSON object, strictly (no NaN, no Infinity, no numbers out of range)."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise _Refused(400, "the request body must be UTF-8 JSON") from None
    if not text.strip():
        return {}
    try:
        body = json.loads(text, parse_constant=_no_constant, parse_float=_finite_float)
    except (ValueError, RecursionError) as e:
        raise _Refused(400, f"the request body is not strict JSON: {' '.join(str(e).split())[:200]}") from None
    if not isinstance(body, dict):
        raise _Refused(400, "the request body must be a JSON object")
    return body


def _dumps(reply: dict) -> bytes:
    return json.dumps(reply, allow_nan=False, separators=(",", ":")).encode()


# --- HTTP ---------------------------------------------------------------------------------------------


class _Reader:
    """The file http.server reads a request from: bytes the loop already received, then the socket.

    Only what :class:`BaseHTTPRequestHandler` uses (``readline``, ``read``); the socket's timeout
    bounds every wait (``TimeoutError``). What is left after one request (a pipelined next
    request) stays in :attr:`buf` and goes back to the loop with the connection.
    """

    def __init__(self, sock: socket.socket, data: bytes):
        self.sock, self.buf = sock, bytearray(data)

    def _fill(self) -> bool:
        chunk = self.sock.recv(65536)
        self.buf += chunk
        return bool(chunk)

    def readline(self, limit: int = -1) -> bytes:
        while True:
            i = self.buf.find(b"\n")
            if i >= 0 and (limit < 0 or i < limit):
                n = i + 1
                break
            if 0 <= limit <= len(self.buf) or not self._fill():
                n = len(self.buf) if limit < 0 else min(limit, len(self.buf))
                break
        line = bytes(self.buf[:n])
        del self.buf[:n]
        return line

    def read(self, n: int = -1) -> bytes:
        while (n < 0 or len(self.buf) < n) and self._fill():
            pass
        n = len(self.buf) if n < 0 else min(n, len(self.buf))
        data = bytes(self.buf[:n])
        del self.buf[:n]
        return data

    def close(self) -> None:
        pass


#: The end of a request head (http.server also accepts bare newlines).
_HEAD_END = re.compile(rb"\r?\n\r?\n")


class _Waiting:
    """A connection the loop holds until its request head is complete."""

    __slots__ = ("sock", "address", "buf", "deadline")

    def __init__(self, sock, address, buf: bytes, deadline: float):
        self.sock, self.address, self.buf, self.deadline = sock, address, bytearray(buf), deadline


class _HTTPServer(HTTPServer):
    """An HTTP server whose one loop thread holds every connection until its request head is complete.

    Connections wait in a selector (epoll where there is one), costing a socket and a small
    buffer each, never a thread: a head must be complete within ``head_timeout`` seconds of the
    connection (or of its previous reply, for a kept-alive one), and at most
    ``max_waiting`` connections may wait at once (the oldest is closed first). Only a complete head
    takes one of ``workers`` request threads, for its one request; a kept-alive connection then
    goes back to the loop. A client that disconnects is dropped without a traceback.
    """

    def __init__(self, address, handler, *, workers: int, backlog: int, log, read_timeout: float,
                 head_timeout: float, max_waiting: int):
        self.request_queue_size = backlog
        self.log = log
        self.read_timeout, self.head_timeout, self.max_waiting = read_timeout, head_timeout, max_waiting
        self.closing = threading.Event()
        self._workers = workers
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._returned: queue.SimpleQueue = queue.SimpleQueue()
        self._live: dict[threading.Thread, socket.socket] = {}
        self._live_lock = threading.Lock()
        self._pool: list[threading.Thread] = []
        self._tls = threading.local()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._stopped = threading.Event()
        self._stopped.set()
        #: The most requests served at once so far, and the connections this server closed for want
        #: of a complete head (too slow, or the oldest beyond ``max_waiting``).
        self.peak_workers = 0
        self.dropped = 0
        super().__init__(address, handler)

    # --- the loop ----------------------------------------------------------------------------------

    def serve_forever(self, poll_interval: float = 0.05) -> None:
        self._stopped.clear()
        self._pool = [threading.Thread(target=self._work, name="particledyn-http-worker", daemon=True)
                      for _ in range(self._workers)]
        for t in self._pool:
            t.start()
        waiting: dict[socket.socket, _Waiting] = {}  # in arrival order: the oldest first
        sel = selectors.DefaultSelector()
        try:
            self.socket.setblocking(False)
            sel.register(self.socket, selectors.EVENT_READ, "listen")
            sel.register(self._wake_r, selectors.EVENT_READ, "wake")
            while not self.closing.is_set():
                now = time.monotonic()
                wait = poll_interval if not waiting else max(0.0, min(poll_interval, next(iter(waiting.values())).deadline - now))
                for key, _ in sel.select(wait):
                    if key.data == "listen":
                        self._accept(sel, waiting)
                    elif key.data == "wake":
                        with contextlib.suppress(OSError):
                            while self._wake_r.recv(4096):
                                pass
                    else:
                        self._receive(sel, waiting, key.data)
                while True:  # connections back from a worker (kept alive)
                    try:
                        sock, address, buf = self._returned.get_nowait()
                    except queue.Empty:
                        break
                    self._hold(sel, waiting, _Waiting(sock, address, buf, time.monotonic() + self.head_timeout))
                now = time.monotonic()
                while waiting and next(iter(waiting.values())).deadline <= now:  # too slow: closed
                    self._drop(sel, waiting, next(iter(waiting)))
        finally:
            for sock in list(waiting):
                self._drop(sel, waiting, sock)
            sel.close()
            for _ in self._pool:
                self._jobs.put(None)
            self._stopped.set()

    def _accept(self, sel, waiting) -> None:
        for _ in range(64):
            try:
                sock, address = self.socket.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # out of file descriptors, or a connection reset before accept
                return
            sock.setblocking(False)
            self._hold(sel, waiting, _Waiting(sock, address, b"", time.monotonic() + self.head_timeout))

    def _hold(self, sel, waiting, w: _Waiting) -> None:
        """Waits for ``w``'s head (or hands it on at once if its buffer holds one), within the cap."""
        if self._complete(w):
            self._dispatch(w)
            return
        try:
            w.sock.setblocking(False)
            sel.register(w.sock, selectors.EVENT_READ, w)
        except (OSError, ValueError):
            self._close(w.sock)
            return
        waiting[w.sock] = w
        while len(waiting) > self.max_waiting:  # the oldest goes first
            self._drop(sel, waiting, next(iter(waiting)))

    def _receive(self, sel, waiting, w: _Waiting) -> None:
        try:
            chunk = w.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            chunk = b""
        if not chunk:  # gone (or reset) before its head was complete
            self._drop(sel, waiting, w.sock, count=False)
            return
        w.buf += chunk
        if self._complete(w):
            sel.unregister(w.sock)
            del waiting[w.sock]
            self._dispatch(w)

    @staticmethod
    def _complete(w: _Waiting) -> bool:
        """A whole head, or more than a head may be (http.server then answers 414 or 431)."""
        return len(w.buf) > 65536 + 8192 or _HEAD_END.search(w.buf.lstrip(b"\r\n")) is not None

    def _dispatch(self, w: _Waiting) -> None:
        self._jobs.put((w.sock, w.address, bytes(w.buf)))

    def _drop(self, sel, waiting, sock, count: bool = True) -> None:
        w = waiting.pop(sock, None)
        if w is not None:
            self.dropped += count
            with contextlib.suppress(KeyError, ValueError):
                sel.unregister(sock)
        self._close(sock)

    @staticmethod
    def _close(sock) -> None:
        with contextlib.suppress(OSError):
            sock.shutdown(socket.SHUT_RDWR)
        sock.close()

    # --- the workers ------------------------------------------------------------------------------

    def _work(self) -> None:
        me = threading.current_thread()
        while (job := self._jobs.get()) is not None:
            sock, address, data = job
            if self.closing.is_set():
                self._close(sock)
                continue
            with self._live_lock:
                self._live[me] = sock
                self.peak_workers = max(self.peak_workers, len(self._live))
            keep = None
            try:
                sock.settimeout(self.read_timeout)
                self._tls.data = data
                handler = self.RequestHandlerClass(sock, address, self)
                if not handler.close_connection and not self.closing.is_set():
                    keep = handler.rfile.buf
            except Exception:
                self.handle_error(sock, address)
            finally:
                with self._live_lock:
                    self._live.pop(me, None)
            if keep is None:
                self._close(sock)
            else:
                self._returned.put((sock, address, bytes(keep)))
                with contextlib.suppress(OSError):
                    self._wake_w.send(b"x")

    def handle_error(self, request, client_address):
        exc = sys.exc_info()[1]
        if isinstance(exc, (ConnectionError, TimeoutError)):  # the client went away or stalled: its loss
            return
        self.log(f"particledyn interact: error serving {client_address[0]}: {type(exc).__name__}: "
                 f"{' '.join(str(exc).split())[:300]}")

    # --- stopping ---------------------------------------------------------------------------------

    def shutdown(self) -> None:
        """Ends the loop (its waiting connections are closed) and waits for it."""
        self.closing.set()
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")
        self._stopped.wait()

    def close_requests(self, timeout: float) -> None:
        """Ends every connection in progress (their reads fail at once) and joins the workers."""
        self.closing.set()
        with self._live_lock:
            live = list(self._live.values())
        for request in live:
            with contextlib.suppress(OSError):
                request.shutdown(socket.SHUT_RDWR)
        for _ in self._pool:
            self._jobs.put(None)
        deadline = time.monotonic() + timeout
        for t in self._pool:
            t.join(max(0.0, deadline - time.monotonic()))
        while True:  # connections that were handed on but never served
            try:
                job = self._jobs.get_nowait()
            except queue.Empty:
                break
            if job is not None:
                self._close(job[0])
        while True:
            try:
                self._close(self._returned.get_nowait()[0])
            except queue.Empty:
                break

    def server_close(self) -> None:
        super().server_close()
        self._wake_r.close()
        self._wake_w.close()


_LENGTH = re.compile(r"-?[0-9]{1,19}")


def _handler(app: SandboxServer):
    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"

        def version_string(self):
            return "particledyn"
        timeout = app.timeout  # every socket read: a stalled client frees its worker

        def setup(self):
            super().setup()
            self.rfile.close()  # what the loop already read comes first
            self.rfile = _Reader(self.connection, self.server._tls.data)

        def handle(self):
            """One request; a kept-alive connection goes back to the loop for its next head."""
            self.close_connection = True
            self.handle_one_request()

        def log_message(self, format, *args):  # quiet: the page polls many times a second
            pass

        def _send(self, status: int, payload: bytes, content_type: str, headers: dict | None = None) -> None:
            self.send_response(status)
            self.send_header("Content-Type", content_type)
            self.send_header("Content-Length", str(len(payload)))
            self.send_header("Cache-Control", "no-store")
            self.send_header("X-Content-Type-Options", "nosniff")
            for k, v in (headers or {}).items():
                self.send_header(k, v)
            if self.close_connection:
                self.send_header("Connection", "close")
            self.end_headers()
            if self.command != "HEAD":
                self.wfile.write(payload)

        def _send_json(self, status: int, reply: dict) -> None:
            try:
                payload = _dumps(reply)
            except ValueError:  # a non-finite number: never send it, say so
                status, payload = 500, _dumps({"error": "the reply held a non-finite number (NaN or Infinity)"})
            self._send(status, payload, "application/json")

        def send_error(self, code, message=None, explain=None):
            """http.server's own refusals (bad request line, headers too long, method) as JSON."""
            self.close_connection = True
            try:
                phrase = HTTPStatus(code).phrase
            except ValueError:
                phrase = "error"
            self._send_json(code, {"error": message or phrase})

        def _declared_length(self) -> int:
            """The POST body's length, once its Content-Type and Content-Length pass (raises _Refused)."""
            ctype = self.headers.get_content_type()
            if self.headers.get("Content-Type") is None or ctype != "application/json":
                raise _Refused(415, f"Content-Type must be application/json, got "
                                    f"{(self.headers.get('Content-Type') or 'none')[:100]!r}")
            if self.headers.get("Transfer-Encoding") is not None:
                raise _Refused(411, "chunked bodies are not accepted: send a Content-Length")
            lengths = self.headers.get_all("Content-Length") or []
            if len(lengths) > 1:
                raise _Refused(400, "more than one Content-Length header")
            if not lengths:
                return 0
            if not _LENGTH.fullmatch(lengths[0].strip()):
                raise _Refused(400, f"Content-Length must be an integer, got {lengths[0][:40]!r}")
            length = int(lengths[0])
            if length < 0:
                raise _Refused(400, f"Content-Length must be >= 0, got {length}")
            if length > app.max_body:
                raise _Refused(413, f"request body of {length} bytes exceeds the limit of {app.max_body} bytes",
                               limit=app.max_body)
            return length

        def handle_expect_100(self):
            """``Expect: 100-continue``: invites the body only if it will be read; else the refusal comes first."""
            try:
                self._declared_length()
            except _Refused:
                return True
            return super().handle_expect_100()

        def _body(self) -> dict:
            """The POST body: JSON, within the size limit, within the read timeout."""
            length = self._declared_length()
            try:
                raw = self.rfile.read(length) if length else b""
            except TimeoutError:
                raise _Refused(408, f"request body not received within {app.timeout:g} s "
                                    f"(Content-Length {length})") from None
            self._body_read = True
            if len(raw) != length:
                raise _Refused(400, f"request body ended after {len(raw)} of {length} bytes")
            return _loads(raw)

        def _drain(self) -> None:
            """After refusing an unread body: hang up our side, then read (and drop) a little of theirs, so
            the client sees the reply instead of a reset. Bounded: 1 MiB, a quarter second per read."""
            try:
                self.connection.shutdown(socket.SHUT_WR)
                self.connection.settimeout(0.25)
                left = 1 << 20
                while left > 0 and (chunk := self.connection.recv(min(left, 65536))):
                    left -= len(chunk)
            except OSError:
                pass

        def _serve(self, method: str) -> None:
            self._body_read = method != "POST"
            url = urlsplit(self.path)
            try:
                app._check_host(self.headers.get("Host"))
                if method == "GET" and url.path in ("/", "/index.html"):
                    self._send(200, page(), "text/html; charset=utf-8", {
                        "X-Frame-Options": "DENY", "Referrer-Policy": "no-referrer",
                        "Content-Security-Policy": "default-src 'none'; script-src 'unsafe-inline'; "
                        "style-src 'unsafe-inline'; connect-src 'self'; frame-ancestors 'none'"})
                    return
                if not url.path.startswith("/api/"):
                    raise _Refused(404, f"no such page: {url.path[:100]}")
                try:
                    query = parse_qs(url.query, max_num_fields=16)
                except ValueError:
                    raise _Refused(400, "too many query parameters") from None
                app._check_request(self.headers.get("Host"), self.headers.get("Origin"),
                                  (query.get("token") or [None])[0], self.headers.get("Authorization"))
                body = self._body() if method == "POST" else {}
                status, reply = app.handle(method, url.path, body)
            except _Refused as e:
                status, reply = e.status, {"error": e.message, **e.extra}
            except SceneError as e:
                status, reply = 400, {"error": " ".join(str(e).split())}
            except (ConnectionError, TimeoutError):
                raise
            except Exception as e:  # a bug: one line, never a traceback
                app.log(f"particledyn interact: {method} {url.path[:100]} failed: {type(e).__name__}: "
                        f"{' '.join(str(e).split())[:300]}")
                status, reply = 500, {"error": f"internal error: {type(e).__name__}: {' '.join(str(e).split())[:300]}"}
            if self._body_read:
                self._send_json(status, reply)
            else:  # the body is still on the wire and will not be read: reply, then hang up
                self.close_connection = True
                self._send_json(status, reply)
                self._drain()

        def do_GET(self):
            self._serve("GET")

        def do_POST(self):
            self._serve("POST")

    return Handler


def serve(*, port: int = 8765, device="cpu", precision="float32", solver: str = "symplectic-euler",
          duration: float | None = None, max_frames: int | None = None, open_browser: bool = False,
          out=None, check=None) -> int:
    """Runs ``particledyn interact``: serves until Ctrl-C, ``duration`` wall seconds or ``max_frames`` frames.

    Prints the address to open, ``http://127.0.0.1:PORT/?token=...`` (a fresh token each launch).
    ``check()``, if given, is called every WAIT_SLICE seconds while serving and may raise to stop it (the
    command line's signal guard: a signal that landed where Python swallows exceptions, a finalizer during
    the start-up, ends the serving too).
    """
    out = sys.stdout if out is None else out
    sandbox = Sandbox(device=device, precision=precision, solver=solver)
    # Compile (or load) the kernels of both scenes a user makes (particles alone, then with springs
    # and the mouse spring pulling) before the first click, then start empty.
    a = sandbox.create(0.0, 1.0)
    sandbox.step_frame()
    b = sandbox.create(0.5, 1.0)
    sandbox.attach(a, b)
    sandbox.drag(b, 1.0, 1.0)
    sandbox.step_frame()
    sandbox.clear()
    server = SandboxServer(sandbox, port=port)
    print(f"particledyn interact: open {server.url} (Ctrl-C to stop)", file=out, flush=True)
    if open_browser:
        import webbrowser

        webbrowser.open(server.url)
    server.start(max_frames=max_frames)
    try:
        deadline = math.inf if duration is None else time.monotonic() + duration
        while not server.wait(max(0.0, min(WAIT_SLICE, deadline - time.monotonic()))):
            if check is not None:
                check()
            if time.monotonic() >= deadline:
                break
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return 0


#: Seconds between two calls of serve's ``check`` while it serves.
WAIT_SLICE = 0.25
