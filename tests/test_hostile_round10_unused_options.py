"""``particledyn run rope --every 5`` (no --out, --spawn or --connect) and ``run rope --force`` (no
--out) ran and said nothing: the option did nothing (the frames it spaces are never written; there is
no file to replace). ``bench throughput --force`` without ``--out`` likewise. Each is refused in one line
naming the option, before any work; with a recording they run as before."""

import pytest

import particledyn.cli as cli
from hostile import one_error_line


@pytest.mark.parametrize("argv,says", [
    (["run", "rope", "--size", "4", "--steps", "2", "--every", "5", "-q"],
     "--every 5 sets the steps between recorded frames, and nothing is recorded"),
    (["run", "rope", "--size", "4", "--steps", "2", "--force", "-q"], "--force lets --out replace"),
    (["bench", "throughput", "--sizes", "2", "--steps", "1", "--repeats", "1", "--force"],
     "bench: --force lets --out replace existing result files"),
])
def test_an_option_without_its_output_is_refused(argv, says, capsys):
    assert cli.main(argv) == 2
    line = one_error_line(capsys)
    assert says in line, line
    assert capsys.readouterr().out == ""  # before any work: no table, no summary


def test_with_a_recording_they_run(tmp_path, capsys):
    out = tmp_path / "run.rrd"
    out.write_bytes(b"")
    pytest.importorskip("rerun")
    assert cli.main(["run", "rope", "--size", "4", "--steps", "4", "--every", "2", "--out", str(out), "--force",
                     "-q"]) == 0
    assert out.stat().st_size > 0
