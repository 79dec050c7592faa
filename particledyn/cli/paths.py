"""Output paths, checked before any work: never an existing file without ``--force``, never the
scene file being run, always a file in a writable folder."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import SceneError

__all__ = ["check_output_path", "check_output_folder"]


def check_output_path(path, *, force: bool = False, inputs=(), option: str = "--out",
                      suffix: str | None = None) -> Path:
    """Checks an output file before any work; returns it as a Path or raises SceneError.

    Refused: an empty name, a folder, a file in a folder that does not exist or cannot be
    written, an existing file unless ``force`` (a device or pipe such as ``/dev/null`` is written
    to, not replaced), and any of ``inputs`` (the scene file being run), even with ``force``
    (compared as files, so another spelling, a symbolic link or a hard link is caught). With
    ``suffix`` (``".rrd"``), a file name that does not end in it is refused unless ``force``
    (``cloth.txt`` is more likely a slip than a wish; a device such as ``/dev/null`` is fine).
    """
    p = _check_output_path(path, force=force, inputs=inputs, option=option)
    is_device = p.exists() and not p.is_file()
    if suffix is not None and not force and not is_device and p.suffix.lower() != suffix:
        raise SceneError(f"{option} {path} does not end in {suffix}: name it {p.with_suffix(suffix).name}, "
                         f"or add --force to write a recording under this name")
    return p


def _check_output_path(path, *, force: bool, inputs, option: str) -> Path:
    """:func:`check_output_path` but the suffix."""
    text = "" if path is None else str(path)
    if not text.strip():
        raise SceneError(f"{option} is empty: give a file name such as run.rrd")
    p = Path(text).expanduser()
    if p.exists():
        for source in inputs:
            try:
                same = os.path.samefile(p, source)
            except OSError:
                same = False
            if same:
                raise SceneError(f"{option} {text} is the scene file being run: it is never replaced, "
                                 f"not even with --force")
        if p.is_dir():
            raise SceneError(f"{option} {text} is a folder: give a file name (e.g. {p / 'run.rrd'})")
        if p.is_file():
            if not force:
                raise SceneError(f"{option} {text} already exists: add --force to replace it")
            if not os.access(p, os.W_OK):
                raise SceneError(f"{option} {text} is not writable")
        return p
    if p.is_symlink():
        raise SceneError(f"{option} {text} is a symbolic link to a file that does not exist: give another name")
    folder = Path(os.path.abspath(p)).parent
    if not folder.exists():
        raise SceneError(f"{option} {text}: folder {folder} does not exist")
    if not folder.is_dir():
        raise SceneError(f"{option} {text}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise SceneError(f"{option} {text}: folder {folder} is not writable")
    return p


def check_output_folder(path, files, *, force: bool, option: str = "--out") -> None:
    """Checks an output folder (created if missing) and the ``files`` to be written in it."""
    text = str(path)
    if not text.strip():
        raise SceneError(f"{option} is empty: give a folder name")
    p = Path(text).expanduser()
    if p.exists():
        if not p.is_dir():
            raise SceneError(f"{option} {text} is not a folder")
        if not os.access(p, os.W_OK | os.X_OK):
            raise SceneError(f"{option} {text}: folder {text} is not writable")
        for name in files:
            check_output_path(p / name, force=force, option=option)
        return
    ancestor = Path(os.path.abspath(p)).parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir() or not os.access(ancestor, os.W_OK | os.X_OK):
        raise SceneError(f"{option} {text}: cannot create it inside {ancestor} (not a writable folder)")
