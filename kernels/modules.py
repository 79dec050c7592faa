"""Which Warp module a generated kernel goes to: the kernels made together share one.

Warp compiles a module as one unit: a module costs a fixed part (the compiler's start, the headers)
beside its kernels' own, and the functions its kernels call are compiled once for all of them (on
the CPU RK4's four stages and the scatter pass of one scene: 6.2 s of compile in five modules, 4.6 s
in one). A module that gains a kernel after it was loaded is hashed again and compiled again as a
whole. So:

- The kernels that one piece of the fast path makes together (a solver's fused step for one scene:
  its stage kernels and the CPU's scatter pass; the fused derivative and its scatter pass; a batch's
  step; the PCG kernels of a precision) are made inside :func:`one_module`, through
  :func:`made_once` (``kernels.fused.cached_kernel`` is one), and go to one module.
- A factory's kernel is decorated with :func:`factory_kernel` (``@wp.kernel`` with its module): the
  open group's module while :func:`made_once` makes it, else a module of its own
  (``module="unique"``), as every factory called directly makes it.
- A group's module is named after its content when it first loads (``{tag}_{hash}``, as Warp names a
  unique module), so Warp's kernel cache on disk finds it again in every later process. Once loaded
  it takes no kernel more: a kernel that its group makes later goes to the group's next module (one
  more module, never a module compiled again).
- Each group keeps its own made kernels (its own cache): what a group's module holds does not depend
  on what other groups made before it in the process, so two processes make the same module. A
  kernel that two groups make (a scatter pass) is compiled in each.

Per-kernel options (``launch_bounds``, ``cuda_max_registers``) stay on each kernel (Warp emits them on
each kernel's entry point); the module options are the group's, the same that each kernel had in its
own module (a factory asking for other options than its group's gets a module of its own).
"""

from __future__ import annotations

import contextlib
import inspect
import threading
from typing import Any

import warp as wp

__all__ = ["one_module", "made_once", "factory_kernel", "Group", "group_modules", "typed", "overload", "typed_launch"]

_local = threading.local()

#: Module options of the fused kernels (``kernels.fused.KERNEL_OPTIONS``): forward only, -O3 on the CPU.
KERNEL_OPTIONS = {"enable_backward": False, "optimization_level": 3}

#: (tag, key) -> Group: every group made in this process.
_groups: dict = {}

#: The kernels made by made_once outside any group (key -> what the factory returned).
_alone: dict = {}

#: Names already given to group modules in this process -> how many times.
_names: dict = {}


class GroupModule(wp.Module):
    """A group's Warp module: named ``{tag}_{content hash}`` when it first loads, then sealed."""

    def __init__(self, tag: str, options: dict):
        super().__init__(f"{tag}_unloaded", None)
        self.tag = tag
        self.options.update(options)
        #: Loaded at least once: takes no kernel more.
        self.sealed = False
        #: Function name -> kernels of that name in the module (each kernel's name its own).
        self.names: dict = {}

    def load(self, device, block_dim=None, *args, **kwargs):
        if not self.sealed:
            self.sealed = True
            name = f"{self.tag}_{self.get_module_hash().hex()[:8]}"
            seen = _names.get(name, 0)
            _names[name] = seen + 1
            # (the same content twice in one process: a name of its own, for the CPU's module handle)
            self.name = name if not seen else f"{name}_{seen}"
        return super().load(device, block_dim, *args, **kwargs)


class Group:
    """The kernels made together under one :func:`one_module` (tag, key), and their modules.

    Attributes:
        tag: The modules' names start with it (e.g. the solver's name).
        options: The modules' Warp options.
        made: key -> what :func:`made_once` made in this group.
        modules: The group's modules in order; the last takes new kernels until it loads.
    """

    def __init__(self, tag: str, options: dict):
        self.tag, self.options = tag, dict(options)
        self.made: dict = {}
        self.modules: list = []

    def module(self) -> GroupModule:
        """The module a kernel made now goes to (a new one once the last has loaded)."""
        if not self.modules or self.modules[-1].sealed:
            self.modules.append(GroupModule(self.tag, self.options))
        return self.modules[-1]


def _stack() -> list:
    stack = getattr(_local, "stack", None)
    if stack is None:
        stack = _local.stack = []
    return stack


@contextlib.contextmanager
def one_module(tag: str, key=None, options: dict | None = None):
    """Opens the group (tag, key) for the kernels that :func:`made_once` makes inside (this thread).

    Args:
        tag: A word for the group's module names (letters, digits, underscores).
        key: What identifies the group's kernels besides the tag (hashable; e.g. the generated code's
            key): the same (tag, key) is the same group, whose made kernels are found again.
        options: The modules' Warp options (default: :data:`KERNEL_OPTIONS`).
    """
    if options is None:
        options = KERNEL_OPTIONS
    group = _groups.get((tag, key))
    if group is None:
        group = _groups[(tag, key)] = Group(tag, options)
    stack = _stack()
    stack.append(group)
    try:
        yield group
    finally:
        stack.pop()


def made_once(key, make):
    """``make()``, called once per key in the open group (or once outside any group); the kernels that
    it makes with :func:`factory_kernel` go to the group's module."""
    stack = _stack()
    group = stack[-1] if stack else None
    cache = group.made if group is not None else _alone
    got = cache.get(key)
    if got is None:
        making = getattr(_local, "making", None)
        _local.making = group
        try:
            got = cache[key] = make()
        finally:
            _local.making = making
    return got


def factory_kernel(options: dict | None = None, **kernel_args):
    """``@wp.kernel`` for a factory's kernel: in the open group's module while :func:`made_once`
    makes it in a group with these module options, else in a module of its own
    (``module="unique"``).

    In a group's module the kernel is named after its function, numbered apart from the module's
    other kernels of that name (``rk_stage``, ``rk_stage_1``, ...: a factory's kernels share a
    function name, and Warp's CPU graphs find a kernel by its name and its module's hash).

    Args:
        options: The kernel's module options (default: :data:`KERNEL_OPTIONS`).
        kernel_args: ``wp.kernel``'s per-kernel arguments (``launch_bounds``, ...).
    """
    if options is None:
        options = KERNEL_OPTIONS

    def decorate(func):
        group = getattr(_local, "making", None)
        if group is None or group.options != options:
            return wp.kernel(func, module="unique", module_options=dict(options), **kernel_args)
        module = group.module()
        seen = module.names.get(func.__name__, 0)
        module.names[func.__name__] = seen + 1
        name = func.__name__ if not seen else f"{func.__name__}_{seen}"
        return wp.kernel(func, name=name, module=module, **kernel_args)

    return decorate


def group_modules(tag: str | None = None) -> list:
    """The group modules made in this process (those whose tag is ``tag``, if given)."""
    return [m for (t, _), g in _groups.items() if tag is None or t == tag for m in g.modules]


# --- the generic kernels of a file: a copy per argument types ------------------------------------------

#: (generic kernel, argument types) -> the kernel's copy for them.
_typed: dict = {}

#: The kernel options that ``wp.kernel`` takes (a copy keeps its kernel's: ``enable_backward``, ...).
_KERNEL_OPTIONS = set(inspect.signature(wp.kernel).parameters) - {"f", "name", "module", "module_options"}


def typed(kernel: wp.Kernel, args) -> wp.Kernel:
    """The generic ``kernel``'s own copy for the types of ``args`` (its inputs then outputs), in a
    module of its own (the same module options as the file's): each (kernel, argument types) compiles
    once, alone, and is found in the kernel cache by every later process, instead of the whole file's
    module compiling again each time a launch adds an overload to it. A kernel that is not generic
    is returned as it is."""
    if not kernel.is_generic:
        return kernel
    types = tuple(getattr(a, "dtype", type(a)) for arg, a in zip(kernel.adj.args, args)
                  if arg.type is Any or getattr(arg.type, "dtype", None) is Any)
    key = (kernel, types)  # (the kernel itself: a factory's kernels share a name)
    k = _typed.get(key)
    if k is None:
        words = "_".join(_word(t) for t in types)
        options = {name: value for name, value in kernel.options.items() if name in _KERNEL_OPTIONS}
        k = _typed[key] = wp.kernel(kernel.func, name=f"{kernel.key}_{words}", module="unique",
                                    module_options=dict(kernel.module.options), **options)
    return k


#: (kernel, each argument's kind) -> the overload that a launch with such arguments runs.
_overloads: dict = {}


def overload(kernel: wp.Kernel, args) -> wp.Kernel:
    """The overload of ``kernel`` (a generic one: of its copy, :func:`typed`) that Warp would infer from
    ``args`` at a launch, found once per kind of arguments (class, dtype, ndim): Warp infers a
    generic kernel's overload from the arguments at every launch (most of a small launch's host time
    on the CPU); launching the overload itself skips that, and runs the same compiled kernel."""
    key = (kernel, *((type(a), getattr(a, "dtype", None), getattr(a, "ndim", None)) for a in args))
    k = _overloads.get(key)
    if k is None:
        k = typed(kernel, args)
        if k.is_generic:
            k = k.add_overload(k.infer_argument_types(args))
        _overloads[key] = k
    return k


def typed_launch(kernel: wp.Kernel, dim, inputs=(), outputs=(), block_dim: int | None = None, **options):
    """``wp.launch`` of ``kernel`` (a generic one: its copy's overload for these arguments, :func:`overload`);
    ``block_dim``: a tiled launch (``wp.launch_tiled``) of ``dim`` blocks of that many threads."""
    kernel = overload(kernel, [*inputs, *outputs])
    if block_dim is None:
        return wp.launch(kernel, dim=dim, inputs=inputs, outputs=outputs, **options)
    return wp.launch_tiled(kernel, dim=[dim], inputs=inputs, outputs=outputs, block_dim=block_dim, **options)


def _word(t) -> str:
    """A name for a scalar, vector or matrix type: float32, v6float32, m3x6float64."""
    scalar = getattr(t, "_wp_scalar_type_", t)
    shape = getattr(t, "_shape_", ())
    kind = "m" if len(shape) == 2 else "v" if len(shape) == 1 else ""
    return kind + "x".join(str(d) for d in shape) + getattr(scalar, "__name__", str(scalar))
