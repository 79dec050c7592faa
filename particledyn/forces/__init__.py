"""Force objects: each adds its own forces into the accumulator during ``deriv_eval``."""

from .angle import AngleSprings
from .base import Force
from .contact import SelfContact
from .drag import Drag
from .fields import Attractor, Field, Vortex, Wind
from .gravity import Gravity
from .mouse import MouseSpring
from .springs import Springs

__all__ = ["Force", "Gravity", "Drag", "Springs", "AngleSprings", "Field", "Wind", "Attractor", "Vortex", "MouseSpring", "SelfContact"]
