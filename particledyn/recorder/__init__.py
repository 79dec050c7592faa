"""Rerun recordings of a running simulation (``.rrd`` files, a live viewer, or both).

    import particledyn as pd
    with pd.Recorder("run.rrd", system) as rec:      # static topology, colliders and frame 0
        for _ in range(100):
            system.run(solver, dt, 10)
            rec.log()                                 # one frame: the state after these steps

or in one call, ``pd.record(system, solver, dt, steps, "run.rrd", every=10)``. An existing file
is refused unless ``overwrite=True``.

The package has four parts, one job each:

- :mod:`.drawing`: what a frame shows. Forces with a ``segments()`` method
  (:class:`DrawsSegments`: ``Springs``, ``AngleSprings``) are drawn as lines, colliders with an
  ``outline()`` method (:class:`DrawsOutline`) as shapes; the per-frame drawing kernels
  (``kernels/recorder.py``: a surface's shading, colours by strain or speed) run on the
  simulation's device.
- :mod:`.staging`: each frame's copies for the logging thread. On the CPU, ``log()`` copies the
  positions and velocities into a free slot (after the first frame, which the caller draws so
  that the kernels load in its thread) and the logging thread runs the drawing kernels and, when
  energies are logged, the energy kernels on that snapshot. On CUDA, ``log()`` launches the
  drawing kernels on the simulation's stream and copies the slot into pinned host memory on a
  stream of its own, without waiting; the energies are computed in ``log()`` (a few kernels and
  a read-back).
- :mod:`.sink`: where the bytes go. Where the platform has ``/dev/fd`` (Linux, macOS) Rerun's
  file sink writes into a pipe and this package writes the file, so a failed write (a full
  disk, ``/dev/full``) is an ``OSError`` seen with its cause; elsewhere Rerun writes the file.
- :mod:`.recorder`: :class:`Recorder`, its logging thread and :func:`record`. The thread turns
  staged frames into Rerun data (NumPy copies and the springs' line strips; Rerun's own threads
  encode and write). At most ``queue_size`` frames wait; a ``log()`` beyond that waits for the
  oldest, so memory stays bounded when logging cannot keep up.

**Failures surface in the caller's thread**: a failed write or a failure of the logging thread
is raised as :class:`RecordingError` (a ``RuntimeError`` naming the file and the cause) by the
next ``log()``, by :meth:`Recorder.check` or by ``close()``, each failure once.

**Each frame stores the positions once**, as ``Points3D:positions`` of ``/world/<body>/particles``.
A body with a surface (a cloth's ``system.triangles``) has its static ``Mesh3D`` triangles on the
same entity, and the default blueprint maps the mesh's vertex positions to the points' positions.
The surface is shaded by baked vertex colours (4 bytes a vertex; ``shading="normals"`` logs true
normals, 12 bytes a vertex; ``shading=None`` flat). ``color_by="strain"`` or ``"speed"`` colours
the surface, the springs or the particles by spring strain (|l| - r) / r or particle speed [m/s].

Entities: ``/world`` (y up); ``/world/<body>/particles`` (Points3D, and the Mesh3D surface);
``/world/<body>/springs`` (LineStrips3D segments, when drawn); ``/world/colliders/plane_<k>``
(static quads); ``/world/colliders/<kind>_<k>`` (spheres, boxes, capsules, meshes: static
geometry, and a ``Transform3D`` pose, per frame for a moving shape); ``/metrics/energy/{kinetic,potential,total}`` [J]; ``/timing/step_ms`` (time per
step between frames) and ``/timing/log_ms`` (time spent in ``log()``) [ms];
``/coloring/max_<color_by>`` (the largest strain or speed of each frame); ``/log`` (errors).

**Quiet.** Rerun is imported when a recorder is created, never by ``import particledyn`` (nor by
importing this package); if the recorder imports it first, Rerun's own log output is switched
off (``RUST_LOG=off`` for the import, unless ``RUST_LOG`` is set).
"""

from .drawing import COLOR_BY, COLOR_FLOOR, DrawsOutline, DrawsSegments, drawn_segments, vertex_normals
from .recorder import Recorder, RecordingError, record

__all__ = ["Recorder", "RecordingError", "record", "vertex_normals", "drawn_segments", "DrawsSegments",
           "DrawsOutline", "COLOR_BY", "COLOR_FLOOR"]
