"""Scene and sweep files saved with a UTF-8 byte-order mark (Notepad's "UTF-8 with BOM"): the mark reached the TOML
parser, so every such file was "invalid TOML: Invalid statement (at line 1, column 1)", which names nothing the
user wrote (OBJ files with the mark already read). Now the mark is read as what it is, not as text."""

import csv

from particledyn import cli
from particledyn.scenefile import load_scene

BOM = b"\xef\xbb\xbf"


def test_a_scene_file_with_a_byte_order_mark_reads_as_without_it(tmp_path):
    text = '[scene]\r\nname = "Tüch"\r\nsteps = 2\r\n[[particles]]\r\npositions = [[0, 0, 0], [1, 0, 0]]\r\n'.encode()
    (tmp_path / "plain.toml").write_bytes(text)
    (tmp_path / "marked.toml").write_bytes(BOM + text)
    plain, marked = load_scene(tmp_path / "plain.toml"), load_scene(tmp_path / "marked.toml")
    assert marked.name == plain.name == "Tüch" and marked.steps == 2
    assert marked.builder(seed=0).particle_count == 2


def test_a_sweep_file_with_a_byte_order_mark_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_bytes(BOM + b'[sweep]\nscene = "hanging-cloth"\nsize = 3\nworlds = 2\nsteps = 2\n'
                                            b'out = "o"\n[sweep.vary]\ngravity = "-5:-15"\n')
    assert cli.main(["sweep", "s.toml", "--quiet"]) == 0
    with open(tmp_path / "o" / "worlds.csv") as fh:
        assert [float(r["gravity"]) for r in csv.DictReader(fh)] == [-5.0, -15.0]
