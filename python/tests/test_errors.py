"""Errors as exceptions: a malformed task file gives TaskError with its
file, line and column; a refused tick gives ControllerError."""

import math

import pytest

import tfa

Q0 = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]


def test_malformed_file_gives_line_and_column(tmp_path):
    path = tmp_path / "bad.tfa"
    # Line 3, column 16: `x_u` is declared nowhere.
    path.write_text(
        "param K = 3;\n"
        "virtual x_c = 0;\n"
        "task distance: x_u - x_c -> 0.05, K = K;\n"
    )
    with pytest.raises(tfa.TaskError) as info:
        tfa.load_task(path)
    e = info.value
    assert isinstance(e, ValueError)
    assert (e.path, e.line, e.column) == (str(path), 3, 16)
    assert "x_u" in e.message
    text = str(e)
    assert text.startswith(f"{path}:3:16: error: {e.message}")
    # The source line and a caret under the name, as rustc prints them.
    assert "3 | task distance: x_u - x_c -> 0.05, K = K;" in text
    assert text.splitlines()[-1].endswith(" " * 15 + "^^^")
    assert e.diagnostics[0] == (str(path), 3, 16, e.message)


def test_every_error_is_listed_in_source_order(tmp_path):
    path = tmp_path / "two.tfa"
    path.write_text("param K = ;\nparam L = 2;\ntask g: nowhere -> 0, K = L;\n")
    with pytest.raises(tfa.TaskError) as info:
        tfa.load_task(path)
    d = info.value.diagnostics
    assert len(d) >= 2
    assert [x[1] for x in d] == sorted(x[1] for x in d)
    assert d[0][1:3] == (1, 11)
    assert any(x[1] == 3 and "nowhere" in x[3] for x in d)
    assert str(info.value).count(": error: ") == len(d)


def test_error_in_an_included_file_names_that_file(tmp_path):
    (tmp_path / "inc.tfa").write_text("param K = 1;\nparam K = 2;\n")
    main = tmp_path / "main.tfa"
    main.write_text('include "inc.tfa";\n')
    with pytest.raises(tfa.TaskError) as info:
        tfa.load_task(main)
    assert info.value.path.endswith("inc.tfa")
    assert (info.value.line, info.value.column) == (2, 7)


def test_unreadable_file_and_unknown_override(tmp_path, repo):
    with pytest.raises(tfa.TaskError) as info:
        tfa.load_task(tmp_path / "missing.tfa")
    assert (info.value.line, info.value.column) == (0, 0)
    assert "missing.tfa" in str(info.value)
    with pytest.raises(tfa.TaskError) as info:
        tfa.load_task(
            repo / "examples" / "tasks" / "contour_scenario2.tfa", overrides={"nope": 1.0}
        )
    assert "nope" in info.value.message


def test_parse_task_error_uses_the_given_name():
    with pytest.raises(tfa.TaskError) as info:
        tfa.parse_task("param K = 3;\nparam K = 4;\n", name="mine.tfa")
    assert (info.value.path, info.value.line, info.value.column) == ("mine.tfa", 2, 7)


def test_refused_ticks_raise_controller_error(repo):
    ctl = tfa.load_task(repo / "examples" / "tasks" / "contour_scenario2.tfa").controller()
    with pytest.raises(tfa.ControllerError) as info:
        ctl.step(Q0, 0.005, inputs={"f_s": [math.nan, 0.0, 0.0]})
    assert "f_s" in str(info.value) and "NonFiniteInput" in info.value.kind
    with pytest.raises(tfa.ControllerError) as info:
        ctl.step(Q0, 0.0)
    assert "TimeStep" in info.value.kind
    with pytest.raises(tfa.ControllerError):
        ctl.set_param("K1", -1.0)
    with pytest.raises(KeyError):
        ctl.set_param("no_such", 1.0)
    with pytest.raises(KeyError):
        ctl.step(Q0, 0.005, inputs={"no_such": 1.0})
    with pytest.raises(ValueError):
        ctl.step(Q0[:5], 0.005)
    with pytest.raises(ValueError):
        ctl.step_slots([0.0] * 3)
    # A refused tick leaves the controller usable.
    out = ctl.step(Q0, 0.005, inputs={"f_s": [10.0, 0.0, 0.0]})
    assert out["u_q"].shape == (6,)
