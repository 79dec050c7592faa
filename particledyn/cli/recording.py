"""The command line's side of a recording: frames logged with signals held back, the recorder's
errors as one SceneError naming the file."""

from __future__ import annotations

import contextlib

from ..errors import SceneError
from .signals import SignalGuard

__all__ = ["Recording"]


class Recording:
    """The command line's side of a :class:`~particledyn.recorder.Recorder`.

    Each frame is logged with signals held back, so a recording always ends on a whole frame; the
    recorder's errors (:class:`~particledyn.recorder.RecordingError`: a write that failed, with
    its cause, raised by the next frame, ``check`` or ``close``) become one SceneError naming the
    file. ``frame_count`` and ``log_seconds`` are the recorder's, so :func:`simulate` takes this in
    place of the recorder.
    """

    def __init__(self, recorder, path: str | None, signals: SignalGuard, *, file_only: bool):
        self.recorder, self.path, self.signals = recorder, path, signals
        self.file_only = file_only
        self.failed = False

    @classmethod
    def open(cls, args, scene, system, signals: SignalGuard) -> "Recording | None":
        """The recording that ``--out`` / ``--spawn`` / ``--connect`` ask for, opened (frame 0), or None."""
        if not (args.out or args.spawn or args.connect):
            return None
        from ..recorder import Recorder

        file_only = bool(args.out) and not (args.spawn or args.connect)
        try:
            recorder = Recorder(args.out, body=scene.body, spawn=args.spawn, connect=args.connect,
                                overwrite=args.force)
        except (RuntimeError, OSError, ConnectionError) as e:
            raise SceneError(cls._describe(e, args.out if file_only else None, "cannot start the recording")) from None
        recording = cls(recorder, args.out, signals, file_only=file_only)
        try:
            with recording._failures("cannot start the recording"):
                recorder.open(system)
        except BaseException:
            with contextlib.suppress(Exception):
                recorder.close()
            raise
        return recording

    @property
    def frame_count(self) -> int:
        return self.recorder.frame_count

    @property
    def log_seconds(self) -> float:
        return self.recorder.log_seconds

    def log(self, system) -> None:
        """Logs one frame, with signals held back (a recording always ends on a whole frame)."""
        with self._failures(), self.signals.deferred():
            self.recorder.log(system)

    def log_error(self, message: str) -> None:
        with contextlib.suppress(Exception):
            self.recorder.log_error(message)

    def close(self, *, failing: bool) -> None:
        """Closes the recording (the file's footer written); raises SceneError if it could not be
        written, unless ``failing`` (another error is being reported)."""
        with self.signals.deferred(raise_pending=False):
            try:
                with self._failures():
                    self.recorder.close()
            except SceneError:
                if not failing:
                    raise

    @contextlib.contextmanager
    def _failures(self, what: str = "the recording failed"):
        """Turns the recorder's errors into one SceneError (naming the file when only a file is written)."""
        try:
            yield
        except (RuntimeError, OSError) as e:
            self.failed = True
            raise SceneError(self._describe(e, self.path if self.file_only else None, what)) from None

    @staticmethod
    def _describe(error: BaseException, path: str | None, what: str) -> str:
        text = str(error)
        if path is None:
            return f"{what}: {text}"
        return text if path in text else f"cannot write {path}: {text}"
