"""particledyn bench's --problems names (particledyn.bench._problem_name): hanging-cloth-N takes N >= 2 written
as digits after the prefix, nothing else (a name that parsed to another size ran a problem the user did not
name), and the refusal names the form."""

import argparse

import pytest

from particledyn import bench


@pytest.mark.parametrize("name", ["hanging-cloth-16", "hanging-cloth-2", "hanging-cloth-1024", "cloth", "spring"])
def test_a_listed_name_or_any_hanging_cloth_size_is_taken(name):
    assert bench._problem_name(name) == name


@pytest.mark.parametrize("name", ["hanging-cloth--3", "hanging-cloth-x-5", "hanging-cloth-1", "hanging-cloth-",
                                  "hanging-cloth-٣", "foo"])
def test_other_names_are_refused_saying_the_form(name):
    with pytest.raises(argparse.ArgumentTypeError, match=r"unknown problem .*hanging-cloth-N for any N >= 2"):
        bench._problem_name(name)
