"""What the example scripts in ``examples/`` share: their command line and their frame loop (as
``newton.examples`` does for Newton's). Each script keeps its own ``Example`` class (the scene, a
``step`` through ``system.run``, a ``render`` through ``pd.Recorder``), which is the part to read.

    parser = pd.examples.create_parser(__doc__, frames=120, out="cloth.rrd", size=20, size_help="particles per side")
    args = parser.parse_args()
    example = pd.examples.run(lambda: Example(size=args.size, device=args.device, out=args.out or None,
                                              overwrite=args.force), args)
"""

from __future__ import annotations

import argparse
import contextlib
import sys

from .cli.types import integer, positive_float  # (argparse types: an integer, a finite number > 0)

__all__ = ["at_least", "positive_float", "create_parser", "run"]


def at_least(least: int, what: str):
    """An argparse type: an integer >= ``least`` (``what`` names the option in the error)."""

    def parse(text):
        value = integer(text)  # (ASCII digits: int() took "5_0" as 50)
        if value < least:
            raise argparse.ArgumentTypeError(f"{what} must be >= {least}, got {value}")
        return value

    parse.__name__ = "integer"  # argparse: "invalid integer value: 'x'"
    return parse


def create_parser(doc: str, *, frames: int, out: str, size: int, size_help: str,
                  min_size: int = 2) -> argparse.ArgumentParser:
    """The options every example takes: ``--device``, ``--num-frames`` (>= 0), ``--out`` ('' for
    none), ``--force`` (let ``--out`` replace an existing file), ``--size`` (>= ``min_size``) and
    ``--verbose`` (Warp's own messages; quiet otherwise)."""

    parser = argparse.ArgumentParser(description=doc.strip().splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda:0 (None: Warp's default)")
    parser.add_argument("--num-frames", type=at_least(0, "--num-frames"), default=frames,
                        help="frames of 1/60 s to simulate")
    parser.add_argument("--out", default=out, help="Rerun recording to write ('' for none)")
    parser.add_argument("--force", action="store_true", help="let --out replace an existing file")
    parser.add_argument("--size", type=at_least(min_size, "--size"), default=size, help=size_help)
    parser.add_argument("--verbose", action="store_true", help="show Warp's messages (initialization, module loads)")
    return parser


def run(make_example, args):
    """Initializes Warp (quietly unless ``--verbose``), makes the example on ``--device`` and runs
    ``--num-frames`` frames of ``example.step()`` then ``example.render()`` through the library's
    frame loop (:func:`particledyn.loop.frame_loop`, a frame a step), closing it at the end (its
    recording complete). Returns the example; a bad scene, a blow-up or a failed recording (an
    existing ``--out`` without ``--force`` among them) ends the script with its one-line message
    (exit status 1)."""
    import warp as wp

    from . import InstabilityError, SceneError
    from .loop import frame_loop
    from .precision import resolve_device
    from .quiet import init_warp, silenced_stderr
    from .recorder import RecordingError

    def advance(frames: int) -> None:
        for _ in range(frames):  # a loop over frames, each a call of system.run
            example.step()

    if getattr(args, "force", False) and not args.out:  # (it did nothing, in silence)
        sys.exit("error: --force lets --out replace an existing file, but --out is '' (nothing is recorded)")
    init_warp(verbose=args.verbose)
    try:
        if args.device is not None:  # (a name Warp does not know was its ValueError traceback)
            # quiet unless --verbose: Warp's CUDA lookup without a GPU printed its own error lines first
            with contextlib.nullcontext() if args.verbose else silenced_stderr():
                resolve_device(args.device)
        with wp.ScopedDevice(args.device):
            example = make_example()
            try:
                frame_loop(advance, args.num_frames, every=1, frame=example.render, sync=wp.synchronize)
            finally:
                example.close()
    except RecordingError as e:
        if isinstance(e.cause, FileExistsError):  # the example's own option for overwrite=True
            sys.exit(f"error: {e.path} already exists: add --force to replace it")
        sys.exit(f"error: {e}")
    except (SceneError, InstabilityError) as e:
        sys.exit(f"error: {e}")
    return example
