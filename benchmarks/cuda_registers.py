"""Registers per thread and code size of the fused GPU kernels for sm_90, without a GPU.

NVRTC compiles each kernel to a cubin (``wp.compile_aot_module(..., use_ptx=False)``); the register
count is the cubin's EIATTR_REGCOUNT entry in ``.nv.info``, the code size its ``.text`` section.
For the bench cloth (float32) with the springs' GPU terms (the ELL walk): the symplectic, Verlet
and RK4 stage kernels (each kind, and the one kernel for every stage), implicit Euler's start of a
step and product, and the CG update and direction (with kernels.solvers.implicit.MIN_BLOCKS' launch bounds). Registers bound the occupancy (65,536 per SM on
sm_90).

    python benchmarks/cuda_registers.py
"""

from __future__ import annotations

import struct
import sys
import tempfile
from pathlib import Path

import warp as wp

import particledyn as pd
from particledyn.bench import cloth_scene
from particledyn.fused import compose
from particledyn.kernels import stepper as sk
from particledyn.kernels.solvers import cg, explicit, implicit, symplectic
from particledyn.solvers.explicit import _FusedRungeKutta
from particledyn.solvers.implicit import compose_jacobians

sys.path.insert(0, str(Path(__file__).resolve().parent))
from implicit_scale import stiff_bench_cloth  # noqa: E402

wp.config.quiet = True


def cubin_kernels(path) -> dict:
    """{function name: (registers, code bytes)} of a cubin."""
    data = Path(path).read_bytes()
    if data[:4] != b"\x7fELF":
        return {}
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", data, 0x3A)
    secs = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + k * shentsize) for k in range(shnum)]

    def cstr(base, off):
        end = data.index(b"\0", base + off)
        return data[base + off:end].decode()

    names = [cstr(secs[shstrndx][4], sec[0]) for sec in secs]
    symtab = next(sec for sec in secs if sec[1] == 2)  # SHT_SYMTAB
    strsym = secs[symtab[6]][4]
    sizes = {n[6:]: sec[5] for n, sec in zip(names, secs) if n.startswith(".text.")}
    out = {}
    for n, sec in zip(names, secs):
        if n != ".nv.info":
            continue
        pos, end = sec[4], sec[4] + sec[5]
        while pos < end:
            fmt, attr = data[pos], data[pos + 1]
            if fmt == 4:  # EIFMT_SVAL: a 16-bit size, then the value
                size, = struct.unpack_from("<H", data, pos + 2)
                if attr == 0x2F:  # EIATTR_REGCOUNT: (symbol, registers)
                    sym, regs = struct.unpack_from("<II", data, pos + 4)
                    name_off, = struct.unpack_from("<I", data, symtab[4] + sym * 24)
                    fn = cstr(strsym, name_off)
                    out[fn] = (regs, sizes.get(fn, 0))
                pos += 4 + size
            else:  # EIFMT_HVAL (4 bytes), EIFMT_BVAL (3), EIFMT_NVAL (2)
                pos += {3: 4, 2: 3}.get(fmt, 2)
    return out


def report(kernels, where: str) -> None:
    for k in kernels:
        for path in wp.compile_aot_module(k.module, arch=90, module_dir=where, use_ptx=False):
            if str(path).endswith(".cubin"):
                for fn, (regs, size) in cubin_kernels(path).items():
                    if "cuda_kernel_forward" in fn:
                        name = k.key.split("__locals__")[-1]
                        print(f"| {name} | {regs} | {size / 1000:.1f} kB |", flush=True)


def main() -> int:
    default, start = pd.Springs.ell_prefetch, pd.Springs.start_prefetch
    for prefetch in ("states", "slots", "none"):
        pd.Springs.ell_prefetch = pd.Springs.start_prefetch = prefetch
        print(f"\nELL walks loading ahead: {prefetch}\n")
        table()
    pd.Springs.ell_prefetch, pd.Springs.start_prefetch = default, start
    return 0


def table() -> None:
    print("| kernel | registers | code |\n| --- | --- | --- |")
    where = tempfile.mkdtemp(prefix="pd-aot-")
    kinds = [*_FusedRungeKutta.stage_kinds(4), None]  # RK4's four stages, then one kernel for every stage
    pd.Springs.layouts["cpu"] = pd.Springs.layouts["cuda"]  # the GPU's terms, compiled for sm_90
    system = cloth_scene(64).build(device="cpu")
    ev = sk.Evaluation(compose(system), system.precision, cpu=False)
    report([symplectic.make_symplectic_euler_step(ev), *symplectic.make_verlet_steps(ev),
            *(explicit.make_rk_stage(ev, kind) for kind in kinds)], where)
    stiff = stiff_bench_cloth(64).build(device="cpu")
    ev = sk.Evaluation(compose(stiff), stiff.precision, cpu=False)
    jac = compose_jacobians(stiff)
    pcg = cg.make_pcg_kernels(stiff.precision, cpu=False)
    report([implicit.make_implicit_prepare(ev, jac, pcg), implicit.make_implicit_product(ev, jac, pcg), pcg.update,
            pcg.direction], where)
    pd.Springs.layouts["cpu"] = "scatter"


if __name__ == "__main__":
    raise SystemExit(main())
