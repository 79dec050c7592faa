"""particledyn bench's --problems names (particledyn.bench._problem_name): hanging-cloth-N takes N >= 2 written
as digits after the prefix, nothing else (a name that parsed to another size ran a problem the user did not
name), and the refusal names the form."""

import argparse

import pytest

import particledyn as pd
from particledyn import bench


@pytest.mark.parametrize("name", ["hanging-cloth-16", "hanging-cloth-2", "hanging-cloth-1024", "cloth", "spring"])
def test_a_listed_name_or_any_hanging_cloth_size_is_taken(name):
    assert bench._problem_name(name) == name


@pytest.mark.parametrize("name", ["hanging-cloth--3", "hanging-cloth-x-5", "hanging-cloth-1", "hanging-cloth-",
                                  "hanging-cloth-٣", "foo"])
def test_other_names_are_refused_saying_the_form(name):
    with pytest.raises(argparse.ArgumentTypeError, match=r"unknown problem .*hanging-cloth-N for any N >= 2"):
        bench._problem_name(name)


@pytest.mark.parametrize("name", ["hanging-cloth--3", "foo", "Cloth"])
def test_the_python_api_refuses_an_unknown_name_too(name):
    # (it used to drop the name silently and study the others)
    from particledyn.bench.problems import problems

    with pytest.raises(pd.SceneError, match=rf"unknown problem '{name}'"):
        problems(["spring", name])


def test_the_python_api_builds_the_named_problems_in_order():
    from particledyn.bench.problems import problems

    assert [p.name for p in problems(["projectile", "spring"], quick=True)] == ["projectile", "spring"]
