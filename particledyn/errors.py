"""The two errors of particledyn's public contract."""

__all__ = ["SceneError", "InstabilityError"]


class SceneError(ValueError):
    """Bad input: a scene, file, option or array that cannot be simulated.

    The message names the offending item, e.g. ``spring 17 joins particle 3 to particle 3``.
    """


class InstabilityError(RuntimeError):
    """A simulation blew up: its state stopped being finite (or left any sane range).

    Attributes:
        step: Number of steps taken when the blow-up was detected.
        time: Simulated time at detection [s].
        particle: Index of the first particle whose state is not finite.
    """

    def __init__(self, message: str, *, step: int, time: float, particle: int):
        super().__init__(message)
        self.step = step
        self.time = time
        self.particle = particle
