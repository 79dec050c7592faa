"""Words in what users read: counts agree with their nouns ("1 spring"), the examples match the
scenes they mirror, and the tree (the bench's output among it) speaks in the project's own words."""

import importlib.util
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from particledyn.scenes import get_scene

ROOT = Path(__file__).resolve().parents[1]


def test_the_web_apps_status_line_agrees_in_number():
    html = (ROOT / "particledyn" / "webapp.html").read_text()
    assert "} springs" not in html and "} particles" not in html  # every count goes through count()
    definition = re.search(r"^const count = .*$", html, re.M)
    assert definition, "no count() in webapp.html"
    node = shutil.which("node")
    if node is None:
        pytest.skip("no node to run the page's script")
    script = definition[0] + '\nconsole.log([0, 1, 2].map(n => count(n, "spring")).join("|"));'
    out = subprocess.run([node, "-e", script], capture_output=True, text=True, timeout=60).stdout.strip()
    assert out == "0 springs|1 spring|2 springs"


def test_the_bouncing_balls_example_throws_as_many_balls_as_the_scene():
    spec = importlib.util.spec_from_file_location("bouncing_balls_example", ROOT / "examples" / "bouncing_balls.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    scene = get_scene("bouncing-balls")
    assert module.Example(device="cpu").system.particle_count == scene.builder(None, 0).particle_count == scene.size


PROCESS_WORDS = re.compile(r"\bissue \d+|(?<![\w\"])#\d+\b(?![\"\w])|\blane\b|\b20\d\d-\d\d-\d\d\b", re.I)  # not hex colours


def test_the_tree_speaks_without_process_words():
    """Code (the bench's output among it), tests, examples, benchmarks and docs name no issue
    numbers, work words or dates (only docs/performance.md names runs, cards and commits)."""
    suffixes = {".py", ".md", ".toml", ".sh", ".html", ".txt", ".cfg", ".yml", ".yaml"}
    paths = [p for p in (ROOT / "README.md", ROOT / "pyproject.toml", ROOT / ".ci" / "run") if p.is_file()]
    for folder in ("particledyn", "kernels", "tests", "examples", "benchmarks", "docs"):
        paths += [p for p in (ROOT / folder).rglob("*") if p.suffix in suffixes and p.is_file()]
    found = []
    for path in sorted(set(paths)):
        if path == ROOT / "docs" / "performance.md":
            continue
        for k, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if PROCESS_WORDS.search(line):
                found.append(f"{path.relative_to(ROOT)}:{k}: {line.strip()}")
    assert not found, "\n".join(found)


def test_a_scene_files_message_agrees_in_number():
    import tomllib

    from particledyn import SceneError
    from particledyn.scenefile import parse_scene

    text = ("[[particles]]\nposition = [0, 1, 0]\n[[particles]]\nposition = [1, 1, 0]\n"
            "[[springs]]\ni = [0]\nj = [1]\nstiffness = [1.0, 2.0]\n")
    with pytest.raises(SceneError, match=r"has 2 values for 1 spring\b(?!s)"):
        parse_scene(tomllib.loads(text)).builder(None, 0).build(device="cpu")
