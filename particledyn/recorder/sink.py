"""Where a recording goes: the file writer (Rerun writes into a pipe, this module into the file, so
that a failed write is an ``OSError`` seen here with its errno) and the check that a viewer
listens before streaming to it.
"""

from __future__ import annotations

import os
import threading

__all__ = ["FileWriter", "check_reachable", "describe"]

class FileWriter:
    """Copies what Rerun's file sink writes into a pipe to the file, so that a failed write is an
    ``OSError`` seen here (with its errno), not a line that Rerun prints. After a failure the pipe is
    still drained (Rerun never blocks), and the failure is kept in ``error``."""

    def __init__(self, path: str):
        self.path = path
        self.error: OSError | None = None
        self.bytes_written = 0
        self._created = not os.path.exists(path)
        self._file = open(path, "wb", buffering=0)  # noqa: SIM115 (closed by the pump)
        self._read_fd, self.write_fd = os.pipe()
        self.sink_path = f"/dev/fd/{self.write_fd}"
        self._thread = threading.Thread(target=self._pump, name=f"particledyn-rrd-writer:{path}", daemon=True)
        self._thread.start()

    @staticmethod
    def available() -> bool:
        return os.name == "posix" and os.path.isdir("/dev/fd")

    def _pump(self) -> None:
        try:
            while True:
                data = os.read(self._read_fd, 1 << 20)
                if not data:
                    break
                if self.error is None:
                    try:
                        view = memoryview(data)
                        while view:
                            view = view[self._file.write(view):]
                        self.bytes_written += len(data)
                    except OSError as e:
                        self.error = e
        finally:
            os.close(self._read_fd)
            try:
                self._file.close()
            except OSError as e:
                self.error = self.error or e

    def finish(self, timeout: float = 60.0) -> None:
        """Closes the write end (after Rerun closed its own) and waits for the rest to be written."""
        if self.write_fd is not None:
            os.close(self.write_fd)
            self.write_fd = None
        self._thread.join(timeout)

    def discard(self) -> None:
        """Finishes, and removes the file if this writer created it and nothing was written (a
        recording that never started leaves nothing behind)."""
        self.finish(timeout=5.0)
        if self._created and self.bytes_written == 0 and os.path.isfile(self.path):
            try:
                os.remove(self.path)
            except OSError:
                pass


def describe(error: BaseException) -> str:
    if isinstance(error, OSError) and error.strerror:
        return error.strerror
    return f"{type(error).__name__}: {error}"


def check_reachable(url: str, timeout: float = 2.0) -> None:
    """Raises ConnectionError unless something listens at the host and port of a gRPC URL."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(url.split("+", 1)[1] if url.startswith("rerun+") else url)
    host, port = parts.hostname, parts.port or (443 if parts.scheme == "https" else 9876)
    if host is None:
        raise ConnectionError(f"{url!r} is not a gRPC URL such as rerun+http://127.0.0.1:9876/proxy")
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as e:
        raise ConnectionError(f"no Rerun viewer or server listens at {url} ({e.strerror or e})") from None
