"""A world count whose states cannot fit in memory: ``pd.Batch`` and ``particledyn sweep --worlds``
refuse it by name before anything is allocated (it was NumPy's "Maximum allowed size exceeded", an
internal error on the command line, or a MemoryError)."""

import pytest

import particledyn as pd
from particledyn import cli
from hostile import small_cloth as cloth



@pytest.mark.parametrize("worlds", [10**13, 10**23])
def test_the_batch_refuses_worlds_beyond_memory_by_name(worlds):
    with pytest.raises(pd.SceneError, match=rf"{worlds:,} worlds of 9 particles: .* GB of memory available"):
        pd.Batch(cloth(), worlds, device="cpu")


def test_a_batch_that_fits_builds_and_runs():
    batch = pd.Batch(cloth(), 3, {"stiffness_scale": [0.5, 1.0, 2.0]}, device="cpu")
    batch.run("symplectic-euler", 1e-3, 2)
    assert batch.world_count == 3 and batch.blown_up().size == 0


@pytest.mark.parametrize("vary", [[], ["--vary", "drag=0:1"]])
def test_sweep_worlds_beyond_memory_is_one_line(tmp_path, capsys, vary):
    argv = ["sweep", "hanging-cloth", "--size", "4", "--worlds", str(10**23), "--steps", "2", "--quiet",
            "--out", str(tmp_path / "o")] + vary
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"error: {10**23:,} worlds of 16 particles" in err[0], err
    assert not (tmp_path / "o").exists()
