"""``particledyn interact``: the 2-D interactive simulator in a browser, standard library only.

A :class:`SandboxServer` serves one self-contained page (canvas + JavaScript) and a small JSON
API on 127.0.0.1, while a simulation thread steps a :class:`~particledyn.sandbox.Sandbox` at
about 60 frames/s. One lock guards the sandbox: API edits land between frames.

API (JSON bodies; errors are ``{"error": message}`` with status 400 or 404):

    GET  /api/state                         the scene (Sandbox.state()) plus "paused", "error"
    POST /api/create   {"x", "y"}           -> {"index"}
    POST /api/attach   {"i", "j"}           -> {"spring"}
    POST /api/nail     {"i", "nailed"?}     -> {"nailed"}   (toggles without "nailed")
    POST /api/drag     {"i", "x", "y"}      grab / move the mouse spring
    POST /api/release  {}                   let go
    POST /api/pick     {"x", "y", "radius"?} -> {"index"} (null when none)
    POST /api/pause    {"paused"?}          -> {"paused"}   (toggles without "paused")
    POST /api/clear    {}                   remove everything
"""

from __future__ import annotations

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from .errors import SceneError
from .sandbox import Sandbox

__all__ = ["SandboxServer", "PAGE"]

#: World shown by the page [m]: x in [-VIEW_W/2, VIEW_W/2], y in [-0.1, VIEW_H - 0.1].
VIEW_W, VIEW_H = 4.0, 3.0


class SandboxServer:
    """The web front end of a :class:`Sandbox`: an HTTP server and a simulation thread.

    Args:
        sandbox: The scene to serve (a default Sandbox if None).
        host, port: Address to bind (port 0 picks a free one; see :attr:`port`).
        fps: Frames per wall-clock second the simulation thread aims for.

    Raises:
        SceneError: if the address cannot be bound (e.g. the port is in use).
    """

    def __init__(self, sandbox: Sandbox | None = None, *, host: str = "127.0.0.1", port: int = 8765,
                 fps: float = 60.0):
        self.sandbox = sandbox if sandbox is not None else Sandbox()
        self.lock = threading.Lock()
        self.fps = float(fps)
        self.paused = False
        #: The last blow-up message (the simulation pauses on one), or None.
        self.error: str | None = None
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        try:
            self.httpd = ThreadingHTTPServer((host, int(port)), _handler(self))
        except OSError as e:
            raise SceneError(f"cannot serve on {host}:{port}: {e.strerror or e}") from None
        self.httpd.daemon_threads = True

    @property
    def port(self) -> int:
        return self.httpd.server_address[1]

    @property
    def url(self) -> str:
        return f"http://{self.httpd.server_address[0]}:{self.port}/"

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
        """Stops both threads and closes the socket."""
        self._stop.set()
        for t in self._threads:
            if t.name == "particledyn-http" and t.is_alive():
                self.httpd.shutdown()
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=5.0)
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

    # --- the API -------------------------------------------------------------------------------------

    def handle(self, method: str, path: str, body: dict) -> tuple[int, dict]:
        """Runs one API call under the lock; returns (HTTP status, JSON reply)."""
        sb = self.sandbox
        with self.lock:
            if method == "GET" and path == "/api/state":
                state = sb.state()
                state.update(paused=self.paused, error=self.error, dt=sb.dt, substeps=sb.substeps,
                             solver=sb.solver.name)
                return 200, state
            if method != "POST":
                return 404, {"error": f"no such endpoint: {method} {path}"}
            if path == "/api/create":
                return 200, {"index": sb.create(_num(body, "x"), _num(body, "y"))}
            if path == "/api/attach":
                return 200, {"spring": sb.attach(_get(body, "i"), _get(body, "j"))}
            if path == "/api/nail":
                i = _get(body, "i")
                if "nailed" not in body:
                    return 200, {"nailed": sb.toggle_nail(i)}
                (sb.nail if body["nailed"] else sb.unnail)(i)
                return 200, {"nailed": bool(body["nailed"])}
            if path == "/api/drag":
                sb.drag(_get(body, "i"), _num(body, "x"), _num(body, "y"))
                return 200, {"ok": True}
            if path == "/api/release":
                sb.release()
                return 200, {"ok": True}
            if path == "/api/pick":
                return 200, {"index": sb.pick(_num(body, "x"), _num(body, "y"), body.get("radius", 0.1))}
            if path == "/api/pause":
                self.paused = (not self.paused) if "paused" not in body else bool(body["paused"])
                return 200, {"paused": self.paused}
            if path == "/api/clear":
                sb.clear()
                if self.error is not None:  # a fresh start after a blow-up
                    self.error, self.paused = None, False
                return 200, {"ok": True}
            return 404, {"error": f"no such endpoint: {method} {path}"}


def _get(body: dict, key: str):
    if key not in body:
        raise SceneError(f"missing field {key!r}")
    return body[key]


def _num(body: dict, key: str) -> float:
    value = _get(body, key)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SceneError(f"field {key!r} must be a number, got {value!r}")
    return float(value)


def _handler(server: SandboxServer):
    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"

        def log_message(self, format, *args):  # quiet: the page polls many times a second
            pass

        def _reply(self, status: int, payload: bytes, content_type: str) -> None:
            self.send_response(status)
            self.send_header("Content-Type", content_type)
            self.send_header("Content-Length", str(len(payload)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(payload)

        def _api(self, method: str, body: dict) -> None:
            try:
                status, reply = server.handle(method, self.path.split("?", 1)[0], body)
            except SceneError as e:
                status, reply = 400, {"error": str(e)}
            self._reply(status, json.dumps(reply).encode(), "application/json")

        def do_GET(self):
            if self.path in ("/", "/index.html"):
                self._reply(200, PAGE.encode(), "text/html; charset=utf-8")
            else:
                self._api("GET", {})

        def do_POST(self):
            length = int(self.headers.get("Content-Length") or 0)
            raw = self.rfile.read(length) if length else b""
            try:
                body = json.loads(raw) if raw.strip() else {}
            except ValueError:
                body = None
            if not isinstance(body, dict):
                self._reply(400, json.dumps({"error": "the request body must be a JSON object"}).encode(),
                            "application/json")
                return
            self._api("POST", body)

    return Handler


def serve(*, port: int = 8765, device="cpu", precision="float32", solver: str = "symplectic-euler",
          duration: float | None = None, max_frames: int | None = None, open_browser: bool = False,
          out=None) -> int:
    """Runs ``particledyn interact``: serves until Ctrl-C, ``duration`` wall seconds or ``max_frames`` frames."""
    import sys

    out = sys.stdout if out is None else out
    sandbox = Sandbox(device=device, precision=precision, solver=solver)
    a, b = sandbox.create(0.0, 1.0), sandbox.create(0.5, 1.0)  # compile (or load) every kernel before the
    sandbox.attach(a, b)                                         # first click, then start empty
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
        server.wait(duration)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return 0


PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>particledyn interact</title>
<style>
 body { font: 14px system-ui, sans-serif; margin: 12px; background: #f4f4f2; color: #222; }
 canvas { background: #fff; border: 1px solid #bbb; display: block; cursor: crosshair; }
 #bar { margin: 8px 0; } button { margin-right: 6px; } #err { color: #b00; }
 kbd { border: 1px solid #aaa; border-radius: 3px; padding: 0 3px; background: #fff; }
</style></head><body>
<div id="bar"><button id="pause">Pause</button><button id="clear">Clear</button>
 <span id="info"></span> <span id="err"></span></div>
<canvas id="c" width="800" height="600"></canvas>
<p>Click empty space: <b>create</b> a particle. Drag a particle: <b>drag</b> it with a mouse spring.
 <kbd>Shift</kbd>-click two particles: <b>attach</b> a spring. Right-click or <kbd>n</kbd> over a
 particle: <b>nail</b> / un-nail. <kbd>Space</kbd>: pause.</p>
<script>
"use strict";
const VIEW_W = %(w)s, VIEW_H = %(h)s;
const cv = document.getElementById("c"), ctx = cv.getContext("2d");
const S = cv.width / VIEW_W;                       // pixels per metre
const toWorld = (px, py) => [px / S - VIEW_W / 2, (cv.height - py) / S - 0.1];
const toPx = (x, y) => [(x + VIEW_W / 2) * S, cv.height - (y + 0.1) * S];
const PICK = 12 / S;                               // pick radius [m]
let state = null, dragging = null, first = null, hover = [0, 0], sending = false, pendingMove = null;

async function api(path, body) {
  const r = await fetch(path, body === undefined ? {} :
    {method: "POST", headers: {"Content-Type": "application/json"}, body: JSON.stringify(body)});
  const j = await r.json();
  document.getElementById("err").textContent = j.error || (state && state.error) || "";
  return j;
}
function mouse(e) { const b = cv.getBoundingClientRect(); return toWorld(e.clientX - b.left, e.clientY - b.top); }
async function pickAt(p) { return (await api("/api/pick", {x: p[0], y: p[1], radius: PICK})).index; }

cv.addEventListener("contextmenu", e => e.preventDefault());
cv.addEventListener("mousedown", async e => {
  const p = mouse(e), i = await pickAt(p);
  if (e.button === 2) { if (i !== null) await api("/api/nail", {i}); return; }
  if (e.button !== 0) return;
  if (e.shiftKey) {
    if (i === null) { first = null; return; }
    if (first === null || first === i) { first = i; return; }
    await api("/api/attach", {i: first, j: i}); first = null; return;
  }
  first = null;
  if (i === null) { await api("/api/create", {x: p[0], y: p[1]}); return; }
  dragging = i; await api("/api/drag", {i, x: p[0], y: p[1]});
});
cv.addEventListener("mousemove", async e => {
  hover = mouse(e);
  if (dragging === null) return;
  pendingMove = hover;
  if (sending) return;
  sending = true;
  while (pendingMove !== null && dragging !== null) {
    const q = pendingMove; pendingMove = null;
    await api("/api/drag", {i: dragging, x: q[0], y: q[1]});
  }
  sending = false;
});
window.addEventListener("mouseup", async e => {
  if (e.button === 0 && dragging !== null) { dragging = null; await api("/api/release", {}); }
});
window.addEventListener("keydown", async e => {
  if (e.key === "n") { const i = await pickAt(hover); if (i !== null) await api("/api/nail", {i}); }
  if (e.key === " ") { e.preventDefault(); await api("/api/pause", {}); }
});
document.getElementById("pause").onclick = () => api("/api/pause", {});
document.getElementById("clear").onclick = () => { first = null; dragging = null; api("/api/clear", {}); };

function draw() {
  ctx.clearRect(0, 0, cv.width, cv.height);
  const [, fy] = toPx(0, 0);
  ctx.fillStyle = "#ddd"; ctx.fillRect(0, fy, cv.width, cv.height - fy);
  if (!state) return;
  const P = state.positions.map(p => toPx(p[0], p[1]));
  ctx.strokeStyle = "#357"; ctx.lineWidth = 2; ctx.beginPath();
  for (const [i, j] of state.springs) { ctx.moveTo(...P[i]); ctx.lineTo(...P[j]); }
  ctx.stroke();
  if (state.drag) {
    const t = toPx(...state.drag.target);
    ctx.strokeStyle = "#c60"; ctx.setLineDash([4, 4]); ctx.beginPath();
    ctx.moveTo(...P[state.drag.particle]); ctx.lineTo(...t); ctx.stroke(); ctx.setLineDash([]);
  }
  P.forEach((p, i) => {
    ctx.beginPath();
    if (state.nailed[i]) { ctx.fillStyle = "#c22"; ctx.rect(p[0] - 6, p[1] - 6, 12, 12); }
    else { ctx.fillStyle = i === first ? "#0a0" : "#222"; ctx.arc(p[0], p[1], 5, 0, 2 * Math.PI); }
    ctx.fill();
  });
  document.getElementById("pause").textContent = state.paused ? "Resume" : "Pause";
  document.getElementById("info").textContent =
    `t = ${state.time.toFixed(2)} s · ${state.positions.length} particles · ${state.springs.length} springs · ` +
    `${state.solver}, dt = ${(state.dt * 1000).toFixed(2)} ms`;
}
async function poll() {
  try { state = await api("/api/state"); } catch (err) { document.getElementById("err").textContent = "server gone"; }
  draw();
  requestAnimationFrame(poll);
}
poll();
</script></body></html>
""" % {"w": VIEW_W, "h": VIEW_H}
