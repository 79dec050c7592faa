"""Each frame's copies for the logging thread: host staging of the positions and drawing fields.

CPU: the caller copies x and v into a free slot; the logging thread draws from that snapshot.
CUDA: the drawing kernels run on the simulation's stream into a slot's device arrays, then an
asynchronous copy on a stream of its own fills pinned host memory.
"""

from __future__ import annotations

import queue
from typing import NamedTuple

import numpy as np
import warp as wp

from .drawing import Drawing

__all__ = ["HostCopies"]

class _Slot(NamedTuple):
    device: dict  # name -> device array, written on the simulation's stream
    host: dict  # name -> pinned host array, filled on the copy stream
    done: wp.Event  # recorded on the copy stream after the copies


class _CpuSlot(NamedTuple):
    x: wp.array  # the frame's positions and velocities, copied by the caller
    v: wp.array
    out: dict  # name -> the drawing's output arrays, filled by the logging thread


class _CpuTicket(NamedTuple):
    slot: _CpuSlot
    system: object
    energies: bool  # the logging thread computes the frame's energies from the snapshot
    drawn: bool  # the caller drew the frame already (the first one)


class _Snapshot(NamedTuple):  # what the drawing kernels read of a system
    x: wp.array
    v: wp.array


class HostCopies:
    """Each frame's positions and drawing fields, as NumPy arrays of their own for the logging thread.

    CPU: the first frame is drawn by the caller (which loads the drawing and energy kernels); after
    that ``take`` only copies x and v into a free slot (two memcpys) and the logging thread runs the
    drawing kernels (and, if asked, the energies) on that snapshot while the next steps run on the
    other core. CUDA: ``take`` snapshots the positions and runs the drawing kernels into a slot's
    device arrays on the simulation's stream (ordered before the next steps), then copies the slot
    into pinned host memory on a stream of its own, which overlaps the next steps; ``wait`` (in the
    logging thread) waits for that copy. At most ``slots`` frames are in flight; ``take`` waits for a
    free slot beyond that.
    """

    def __init__(self, system, drawing: Drawing, *, slots: int):
        self.device = wp.get_device(system.device)
        self.drawing = drawing
        self.warm = False  # CPU: the first frame was drawn by the caller
        fields = drawing.fields
        self._free = queue.Queue()
        if not self.device.is_cuda:
            for _ in range(slots):
                out = {name: wp.empty(shape, dtype=dtype, device=self.device) for name, (dtype, shape) in fields.items()
                       if name != "x"}
                self._free.put(_CpuSlot(wp.empty_like(system.x), wp.empty_like(system.v), out))
            return
        self._stream = wp.Stream(self.device)
        for _ in range(slots):
            dev = {name: wp.empty(shape, dtype=dtype, device=self.device) for name, (dtype, shape) in fields.items()}
            host = {name: wp.empty(shape, dtype=dtype, device="cpu", pinned=True) for name, (dtype, shape) in fields.items()}
            self._free.put(_Slot(dev, host, wp.Event(self.device)))

    @staticmethod
    def slot_bytes(system, drawing: Drawing) -> int:
        """Bytes of one slot's arrays (the state's copy and the drawing's fields) [B], before allocating them."""
        state = 2 * system.particle_count * wp.types.type_size_in_bytes(system.precision.vec3)
        fields = sum(int(np.prod(shape)) * wp.types.type_size_in_bytes(dtype) for dtype, shape in drawing.fields.values())
        return state + fields

    @property
    def deferred(self) -> bool:
        """Whether the next ``take`` leaves the drawing (and the energies) to the logging thread."""
        return not self.device.is_cuda and self.warm

    def take(self, system, *, energies: bool = False):
        """Draws the current state and starts copying it (CPU after the first frame: copies the state
        for the logging thread to draw, and with ``energies`` to compute the energies of); returns a
        ticket for :meth:`wait`."""
        if not self.device.is_cuda:
            slot = self._free.get()  # waits while every slot is still being logged
            wp.copy(slot.x, system.x)
            wp.copy(slot.v, system.v)
            drawn = not self.warm
            if drawn:  # the first frame: drawn here, so that the drawing kernels load in this thread
                self.drawing.compute(_Snapshot(slot.x, slot.v), slot.out)
                self.warm = True
            return _CpuTicket(slot, system, energies, drawn)
        slot = self._free.get()
        main = wp.get_stream(self.device)
        wp.copy(slot.device["x"], system.x, stream=main)
        self.drawing.compute(system, slot.device)
        self._stream.wait_stream(main)
        for name, a in slot.device.items():
            wp.copy(slot.host[name], a, stream=self._stream)
        self._stream.record_event(slot.done)
        return slot

    def wait(self, ticket) -> dict:
        """The NumPy arrays of a ticket (each its own copy; "energies": (kinetic, potential) [J] when
        the logging thread computed them)."""
        if isinstance(ticket, _CpuTicket):
            slot, system = ticket.slot, ticket.system
            try:
                if not ticket.drawn:
                    self.drawing.compute(_Snapshot(slot.x, slot.v), slot.out)
                copies = {name: np.array(a.numpy(), copy=True) for name, a in slot.out.items()}
                copies["x"] = np.array(slot.x.numpy(), copy=True)
                if ticket.energies:
                    copies["energies"] = (system.kinetic_energy(slot.v), system.potential_energy(slot.x))
            finally:
                self._free.put(slot)
            return copies
        with wp.ScopedDevice(self.device):  # this thread's CUDA context
            wp.synchronize_event(ticket.done)
        copies = {name: np.array(a.numpy(), copy=True) for name, a in ticket.host.items()}
        self._free.put(ticket)
        return copies

    def release(self, ticket) -> None:
        """Gives a ticket's slot back without drawing or copying (a frame that will not be written)."""
        if isinstance(ticket, _CpuTicket):
            self._free.put(ticket.slot)
        elif isinstance(ticket, _Slot):
            with wp.ScopedDevice(self.device):
                wp.synchronize_event(ticket.done)
            self._free.put(ticket)
