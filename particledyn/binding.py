"""What force objects and colliders share: described on the host, bound to a system at build time."""

from __future__ import annotations

import copy
from typing import Self

__all__ = ["Bindable"]


class Bindable:
    """A scene part (a force object or a collider) described by the user with host-side parameters;
    :meth:`bind` makes the copy that a system owns, with its arrays on the system's device and
    precision (the user's object stays unbound and can be built into other systems)."""

    #: Short name used in logs and summaries.
    name = "part"

    def bind(self, system) -> Self:
        """Returns a copy of this object with its parameters on the system's device and precision."""
        bound = copy.copy(self)
        bound._bind(system)
        return bound

    def _bind(self, system) -> None:
        """Uploads the parameters to ``system``'s device (on the copy that :meth:`bind` made)."""

    def __deepcopy__(self, memo):
        """A copy sharing the Warp functions (a shape's ``motion``, a user SDF, a Field's function: immutable,
        not copyable; ``copy.deepcopy`` of a builder holding a Field, as ``Batch.world_builder`` makes, was a
        TypeError)."""
        import warp as wp

        clone = copy.copy(self)
        memo[id(self)] = clone
        for key, value in self.__dict__.items():
            if not isinstance(value, wp.Function):
                setattr(clone, key, copy.deepcopy(value, memo))
        return clone

    def validate(self, particle_count: int) -> None:
        """Raises SceneError if the object refers to particles that do not exist or has bad parameters."""
