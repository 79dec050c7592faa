"""The test layout that docs/architecture.md states: a test file per force and per solver module (or the
named file that holds its tests). Oracle: the source tree itself."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests"

# modules whose tests live elsewhere, and where (each named file must exist and mention the module)
ELSEWHERE = {
    "forces/base.py": "test_fastpath.py",       # the Force protocol, run through every fused solver
    "forces/mouse.py": "test_sandbox.py",       # the mouse spring, through the sandbox's Drag
    "solvers/base.py": "test_solvers.py",       # the solver base and its scratch arrays
    "solvers/explicit.py": "test_solvers.py",   # with the symplectic solvers: the fixed-step family
    "solvers/cg.py": "test_implicit.py",        # the CG solve against a dense NumPy solve
    "solvers/embedded.py": "test_rk45.py",      # the embedded RK stages, parameterized by the tableau
}
MENTIONS = {"forces/base.py": "pd.Force", "forces/mouse.py": "drag", "solvers/base.py": "_buffers",
            "solvers/explicit.py": "rk4", "solvers/cg.py": "cg", "solvers/embedded.py": "RK45"}


def modules(package):
    return sorted(p for p in (ROOT / "particledyn" / package).glob("*.py") if p.name != "__init__.py")


@pytest.mark.parametrize("path", modules("forces") + modules("solvers"), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_force_and_solver_module_has_its_test_file(path):
    key = f"{path.parent.name}/{path.name}"
    if key in ELSEWHERE:
        holder = TESTS / ELSEWHERE[key]
        assert holder.exists(), (key, holder)
        assert MENTIONS[key].lower() in holder.read_text().lower(), (key, holder)
    else:
        assert (TESTS / f"test_{path.stem}.py").exists(), f"{key} has no tests/test_{path.stem}.py"

