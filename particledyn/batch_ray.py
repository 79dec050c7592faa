"""Shards of a batch in Ray actors: ``pd.Batch(..., devices=[...], engine="ray")``.

One long-lived actor per shard holds the shard's compiled kernels, CUDA graphs and state
(a :class:`particledyn.batch.Shard`); the batch sends it parameters and step counts and fetches
results, so the worlds compute exactly what they compute in process (the same kernels, the same
bits). The optional extra ``particledyn[ray]`` installs Ray.

Devices: ``"cpu"`` is an actor with one CPU; ``"cuda:K"`` is an actor with one GPU (Ray gives
each actor its own card, seen inside it as ``cuda:0``). On a cluster, ``ray.init(address=...)``
before building the batch places the actors on its nodes; on one machine ``ray.init(...)`` with
your own settings starts a local cluster. Without ``ray.init`` the batch refuses (a SceneError)
rather than let Ray start one: a local Ray cluster's ports listen on the machine's network address.
"""

from __future__ import annotations

import numpy as np

from .errors import InstabilityError, SceneError

__all__ = ["RayShard"]

_actor_class = None


def _ray():
    try:
        import ray
    except ImportError:
        raise SceneError("engine='ray' needs Ray: pip install 'particledyn[ray]'") from None
    return ray


def _actor():
    global _actor_class
    if _actor_class is None:
        ray = _ray()

        class ShardActor:
            """A :class:`particledyn.batch.Shard` living in its own process."""

            def __init__(self, shard_class, builder, vary, world_count, device, precision, graph_steps,
                         shared_state=None, first_world=0):
                import warp as wp

                wp.config.quiet = True
                self.shard = shard_class(builder, vary, world_count, device=device, precision=precision,
                                   graph_steps=graph_steps, shared_state=shared_state, first_world=first_world)

            def run(self, solver, dt, steps, options=None):
                from .solvers import make_solver

                got = self.shard.launch(make_solver(solver, **(options or {})), dt, steps)
                self.shard.finish(got)

            def call(self, method, *args):
                return getattr(self.shard, method)(*args)

            def failure(self, w):
                err = self.shard.failure(w)
                return None if err is None else (str(err), err.step, err.time, err.particle)

        _actor_class = ray.remote(ShardActor)
    return _actor_class


class RayShard:
    """The batch-side handle of a shard in a Ray actor: the methods of
    :class:`particledyn.batch.Shard` the batch uses, run in the actor (``shard_class``: that class,
    passed in by the batch, so that this module does not import it back)."""

    def __init__(self, shard_class, builder, vary: dict, world_count: int, *, device="cpu", precision="float32",
                 graph_steps: int = 64, shared_state: bool | None = None, first_world: int = 0):
        ray = self._ray = _ray()
        if not ray.is_initialized():
            raise SceneError("engine='ray' needs a Ray cluster started by the caller (ray.init(...) before the "
                             "batch): particledyn starts none, since a local Ray cluster's ports listen on the "
                             "machine's network address")
        device = str(device)
        options = {"num_cpus": 1}
        if device.startswith("cuda"):
            options = {"num_cpus": 1, "num_gpus": 1}
            device = "cuda:0"
        self.world_count = world_count
        self.vary = vary
        self.actor = _actor().options(**options).remote(shard_class, builder, vary, world_count, device, precision,
                                                        graph_steps, shared_state, int(first_world))
        self._cache = {}
        ray.get(self.actor.call.remote("blown_up"))  # built (errors surface here)

    def _call(self, method, *args):
        return self._ray.get(self.actor.call.remote(method, *args))

    def launch(self, solver, dt, steps: int):
        self._cache.clear()
        options = None
        if solver.name == "implicit-euler":  # (its settings travel with the name)
            options = {"tol": solver.tol, "max_iter": solver.max_iter, "check_every": solver.check_every,
                       "preconditioner": solver.preconditioner}
        elif solver.name in ("rk45", "dop853"):  # (the actors ran the defaults: rtol, atol, max_steps dropped)
            rtol, atol = solver._given  # (as given: None resolves per precision in the actor, as here)
            options = {"rtol": rtol, "atol": atol, "max_steps": solver.max_steps, "adaptive": solver.adaptive}
            if solver.name == "dop853":
                options["first_step"] = solver.first_step
        return self.actor.run.remote(solver.name, dt, int(steps), options)

    def check_first_step(self, name, given, dt) -> None:
        self._call("check_first_step", name, given, dt)

    def finish(self, started) -> None:
        self._ray.get(started)

    def _cached(self, method):
        if method not in self._cache:
            self._cache[method] = self._call(method)
        return self._cache[method]

    def positions(self) -> np.ndarray:
        return self._cached("positions")

    def velocities(self) -> np.ndarray:
        return self._cached("velocities")

    def clocks(self) -> np.ndarray:
        return self._cached("clocks")

    def other_potentials(self) -> np.ndarray:
        return self._call("other_potentials")

    def blown_up(self) -> np.ndarray:
        return self._cached("blown_up")

    def internal_counts(self) -> np.ndarray:
        return self._cached("internal_counts")

    def iterations(self) -> np.ndarray:
        return self._cached("iterations")

    def reset(self, mask) -> None:
        self._cache.clear()
        self._call("reset", mask)

    def set(self, key, values) -> None:
        self._cache.clear()
        self._call("set", key, values)
        self.vary = dict(self.vary, **{key: values})  # once the actor took it

    def failure(self, w: int):
        got = self._ray.get(self.actor.failure.remote(int(w)))
        if got is None:
            return None
        message, step, time, particle = got
        return InstabilityError(message, step=step, time=time, particle=particle)

    def diagnostics(self):
        return self._cached("diagnostics")

    def spring_arrays(self):
        return self._call("spring_arrays")

    def nailed(self):
        return self._call("nailed")
