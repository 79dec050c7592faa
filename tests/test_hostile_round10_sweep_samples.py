"""``particledyn sweep ... --steps 5 --samples 1000`` (or a sweep file's ``samples = 1000``) took 5
samples and said nothing: the count asked for was cut to the steps, in silence. Now a given count above
the steps is refused in one line, before any work; the default (20) is still cut to a shorter run."""

import csv

import particledyn.cli as cli
from hostile import one_error_line

ARGS = ["sweep", "rope", "--size", "4", "--worlds", "2", "--vary", "drag=0:1", "--steps", "5", "-q"]


def test_more_samples_than_steps_is_refused(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert cli.main(ARGS + ["--samples", "1000", "--out", str(out)]) == 2
    line = one_error_line(capsys)
    assert "--samples 1000 is more than the 5 steps" in line, line
    assert not (out / "worlds.csv").exists()


def test_a_sweep_files_samples_is_named(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text('[sweep]\nscene = "rope"\nsize = 4\nworlds = 2\nsteps = 5\nsamples = 6\n[sweep.vary]\ndrag = "0:1"\n')
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "o"), "-q"]) == 2
    assert f"{path}: [sweep].samples 6 is more than the 5 steps" in one_error_line(capsys)


def test_the_default_and_a_count_within_the_steps_run(tmp_path):
    for extra in ([], ["--samples", "5"]):
        out = tmp_path / f"sweep{len(extra)}"
        assert cli.main(ARGS + extra + ["--out", str(out)]) == 0
        assert len(list(csv.DictReader(open(out / "worlds.csv")))) == 2
