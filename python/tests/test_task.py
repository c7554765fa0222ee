"""Loading and inspecting a task file, against the task file's own text
and the checked-in generated module of the same task."""

import re

import pytest

import tfa


def generated_names(repo, module, const):
    """The string array ``const`` of ``generated/src/<module>.rs``."""
    text = (repo / "generated" / "src" / f"{module}.rs").read_text()
    m = re.search(rf"pub const {const}: \[&str; \w+\] = \[(.*?)\];", text, re.S)
    assert m, f"{const} not in {module}.rs"
    return re.findall(r'"((?:[^"\\]|\\.)*)"', m.group(1))


@pytest.fixture(scope="module")
def scenario2(repo):
    return tfa.load_task(repo / "examples" / "tasks" / "contour_scenario2.tfa")


@pytest.mark.parametrize("module", ["contour_scenario1", "contour_scenario2", "joint_move"])
def test_names_match_the_generated_module(repo, module):
    task = tfa.load_task(repo / "examples" / "tasks" / f"{module}.tfa")
    assert task.name == module
    assert [j["name"] for j in task.joints] == generated_names(repo, module, "JOINT_NAMES")
    assert [v["name"] for v in task.virtuals] == generated_names(repo, module, "VIRTUAL_NAMES")
    assert [u["name"] for u in task.uncertainties] == generated_names(
        repo, module, "UNCERTAINTY_NAMES"
    )
    assert [p["name"] for p in task.params] == generated_names(repo, module, "PARAM_NAMES")
    assert task.controller_rows == generated_names(repo, module, "TASK_ROW_NAMES")
    assert task.measurement_rows == generated_names(repo, module, "MEASUREMENT_ROW_NAMES")
    assert task.input_value_names == generated_names(repo, module, "INPUT_VALUE_NAMES")
    assert task.switch_names == generated_names(repo, module, "SWITCH_NAMES")
    assert task.monitors == generated_names(repo, module, "MONITOR_NAMES")
    assert task.outputs == generated_names(repo, module, "NAMED_OUTPUT_NAMES")


def test_states_inputs_and_rows(scenario2, repo):
    joints = scenario2.joints
    assert len(joints) == 6
    for j in joints:
        assert j["lower"] < j["upper"] and j["velocity"] > 0
    # Rejection of each disturbance is switched by its own switch input.
    rejects = {u["name"]: u["reject"] for u in scenario2.uncertainties}
    assert rejects == {"x_u1": "reject_d1", "x_u2": "reject_d2"}
    kinds = {i["name"]: i["kind"] for i in scenario2.inputs}
    assert kinds["f_s"] == "vector" and kinds["reject_d1"] == "switch"
    f_s = next(i for i in scenario2.inputs if i["name"] == "f_s")
    assert len(f_s["default"]) == 3
    # Every constraint row points at its declaration in the task files.
    common = (repo / "examples" / "tasks" / "contour_common.tfa").read_text().splitlines()
    sides = {c["kind"] for c in scenario2.constraints}
    assert sides == {"task", "measurement"}
    for c in scenario2.constraints:
        if c["file"].endswith("contour_common.tfa"):
            line = common[c["line"] - 1]
            assert c["name"].split(".")[0] in line, (c, line)
    # The controller rows name the constraints of the task side.
    task_side = {c["name"] for c in scenario2.constraints if c["kind"] == "task"}
    named = {r.split(" ")[0] for r in scenario2.controller_rows}
    assert task_side <= named
    assert repo.joinpath("examples", "tasks", "contour_scenario2.tfa").samefile(
        scenario2.sources[0]
    )


def test_phases_match_the_task_file(scenario2, repo):
    text = (repo / "examples" / "tasks" / "contour_common.tfa").read_text().splitlines()
    declared = [
        (m.group(1), n + 1)
        for n, line in enumerate(text)
        for m in [re.match(r"\s*phase (\w+) \{", line)]
        if m
    ]
    phases = scenario2.phases
    assert [(p["name"], p["line"]) for p in phases] == declared
    names = {p["name"] for p in phases}
    for p in phases:
        for t in p["transitions"]:
            then = t["then"]
            assert set(then) <= {"phase", "stop", "safe_stop"}
            if "phase" in then:
                assert then["phase"] in names
            assert set(t["when"]) <= {"monitor", "hold", "after"}
        for s in p["settings"]:
            assert s["name"] in {i["name"] for i in scenario2.inputs}


def test_overrides_change_parameter_defaults(repo):
    path = repo / "examples" / "tasks" / "contour_scenario2.tfa"
    base = {p["name"]: p["default"] for p in tfa.load_task(path).params}
    task = tfa.load_task(path, overrides={"K1": base["K1"] + 1.5})
    got = {p["name"]: p["default"] for p in task.params}
    assert got["K1"] == base["K1"] + 1.5
    assert {k: v for k, v in got.items() if k != "K1"} == {
        k: v for k, v in base.items() if k != "K1"
    }
    assert task.controller().params["K1"] == base["K1"] + 1.5


def test_parse_task_inline():
    task = tfa.parse_task(
        "param K = 3; input d_d = 0.05; virtual x_c = 0; uncontrollable x_u = 0.1;\n"
        "task distance: x_u - x_c -> d_d, K = K;",
        name="inline.tfa",
    )
    assert task.name == "inline"
    assert [p["name"] for p in task.params] == ["K"]
    assert [(v["name"], v["init"]) for v in task.virtuals] == [("x_c", 0.0)]
    assert [(u["name"], u["init"]) for u in task.uncertainties] == [("x_u", 0.1)]
    assert [(c["name"], c["kind"], c["line"], c["column"]) for c in task.constraints] == [
        ("distance", "task", 2, 6)
    ]
    assert "inline" in repr(task)
