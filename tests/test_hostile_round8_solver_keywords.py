"""A misspelled keyword argument to the adaptive and explicit solvers: ``pd.RK45(rtoll=1e-3)`` was
Python's TypeError naming ``AdaptiveRungeKutta.__init__()`` (a class the user never named),
``pd.Euler(foo=1)`` one naming ``Solver.__init__()``, and ``make_solver("verlet", rtol=1)`` carried
``Verlet.__init__() got an unexpected keyword argument``. Round 6 gave the builder, BDF2 and implicit
Euler a SceneError naming the keyword and the accepted ones; now every solver has it, named by the
class called."""

import pytest

import particledyn as pd


@pytest.mark.parametrize("cls,keyword,near", [
    (pd.RK45, "rtoll", "rtol"), (pd.DOP853, "first_stp", "first_step"), (pd.DOP853, "atoll", "atol"),
    (pd.Verlet, "foo", None), (pd.Euler, "foo", None), (pd.SymplecticEuler, "foo", None),
    (pd.Midpoint, "foo", None), (pd.RK4, "foo", None),
])
def test_an_unknown_solver_keyword_is_a_scene_error_naming_the_class(cls, keyword, near):
    with pytest.raises(pd.SceneError) as e:
        cls(**{keyword: 1})
    msg = str(e.value)
    assert msg.startswith(f"{cls.__name__}: unknown keyword argument {keyword!r}"), msg
    assert "accepted:" in msg and "__init__" not in msg, msg
    if near:
        assert f"did you mean {near!r}" in msg, msg


def test_make_solver_names_the_keyword():
    with pytest.raises(pd.SceneError, match=r"RK45: unknown keyword argument 'rtoll' \(did you mean 'rtol'\?\)"):
        pd.make_solver("rk45", rtoll=1e-3)


def test_known_keywords_still_pass():
    assert pd.RK45(rtol=1e-3, atol=1e-6, max_steps=10, adaptive=True).rtol == 1e-3
    assert pd.DOP853(first_step=1e-4).first_step == 1e-4
    assert pd.Verlet().name == "verlet"
