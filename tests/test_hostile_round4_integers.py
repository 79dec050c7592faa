"""Sizes and counts on the command line are ASCII digits: Python's int() takes "5_0" as 50 and other
scripts' digits ("５") as 5, so `--size 5_0` ran a size-50 cloth, in silence. Each is one line, exit 2,
naming the option; plain integers (with a sign or spaces around them) still parse."""

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from particledyn import cli
from particledyn.cli.types import integer

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("text", ["5_0", "1_000", "５", "٣", "0x10", "1e3", "", "+", "5.0"])
def test_integer_refuses_what_is_not_ascii_digits(text):
    with pytest.raises(argparse.ArgumentTypeError, match="is not an integer"):
        integer(text)


@pytest.mark.parametrize("text, value", [("50", 50), ("-3", -3), ("+7", 7), (" 12 ", 12), ("007", 7)])
def test_integer_takes_plain_integers(text, value):
    assert integer(text) == value


@pytest.mark.parametrize("argv, option", [
    (["run", "hanging-cloth", "--size", "5_0", "--steps", "1"], "--size"),
    (["run", "hanging-cloth", "--steps", "1_0"], "--steps"),
    (["run", "hanging-cloth", "--every", "1_0", "--steps", "2"], "--every"),
    (["run", "hanging-cloth", "--seed", "1_0", "--steps", "2"], "--seed"),
    (["sweep", "rope", "--worlds", "1_0", "--vary", "drag=0:1", "--steps", "1"], "--worlds"),
    (["sweep", "rope", "--worlds", "2", "--vary", "drag=0:1", "--size", "5_0", "--steps", "1"], "--size"),
    (["bench", "throughput", "--sizes", "8,1_6"], "--sizes"),
    (["bench", "throughput", "--repeats", "1_0"], "--repeats"),
])
def test_an_underscore_in_a_size_or_count_is_one_line(argv, option, capsys):
    try:
        status = cli.main(argv)
    except SystemExit as e:  # (argparse's own exit, as the console script ends)
        status = e.code
    assert status == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and option in err[0] and "is not an integer (digits only: no '_' between them)" in err[0]


def test_sweep_record_refuses_an_underscore(tmp_path, capsys):
    argv = ["sweep", "rope", "--worlds", "12", "--vary", "drag=0:1", "--steps", "1", "--record", "0_1",
            "--out", str(tmp_path / "o")]
    assert cli.main(argv) == 2
    assert "--record '0_1': expected world indices" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("example", ["rope.py", "stiff_cloth.py"])
def test_the_examples_refuse_it_too(example):
    out = subprocess.run([sys.executable, str(ROOT / "examples" / example), "--size", "5_0"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 2 and "'5_0' is not an integer" in out.stderr, out.stderr
