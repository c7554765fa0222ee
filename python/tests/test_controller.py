"""A Python step against Rust test vectors (written at test time by
``tests/examples/python_vectors.rs``, see conftest.py).

Two Rust sides step the same states: the generated controllers of
``tfa-generated`` and the Rust interpreter. Tolerances, relative to
``max(|a|, |b|, 1)``:

- against the Rust interpreter (the same code behind this binding):
  1e-12 on every output (in practice they are equal bit for bit);
- against the generated controller (its own dense solver): 1e-8 on the
  solutions ``u_q``, ``u_v``, ``xhat_u_dot`` where no velocity bound is
  active and 1e-6 where one is, 1e-10 on the row errors and integrated
  states, as ``tests/tests/generated_vs_interpreted.rs`` states them;
  along the trajectory 1e-6 (the differences carry over ticks);
- events and saturation flags equal.
"""

import numpy as np
import pytest

import tfa

SOLUTIONS = ("u_q", "u_v", "xhat_u_dot", "dhat")
STATES = ("xhat_u", "x_v", "task_errors", "prediction_errors", "named")


def rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape:
        return np.inf
    if a.size == 0:
        return 0.0
    return float(np.max(np.abs(a - b) / np.maximum(np.maximum(np.abs(a), np.abs(b)), 1.0)))


def compare(out, ref, tol_solution, tol_state, what):
    for key in SOLUTIONS:
        assert rel(out[key], ref[key]) <= tol_solution, (what, key, out[key], ref[key])
    for key in STATES:
        assert rel(out[key], ref[key]) <= tol_state, (what, key, out[key], ref[key])
    assert list(out["events"]) == ref["events"], what
    assert list(out["saturated"]) == ref["saturated"], what
    assert out["time"] == pytest.approx(ref["time"], abs=1e-12), what


def controllers(vectors):
    for v in vectors:
        yield v["name"], v


@pytest.mark.parametrize("side", ["interpreted", "generated"])
def test_random_states_match_rust(vectors, side):
    assert {v["name"] for v in vectors} == {"contour_scenario1", "contour_scenario2", "joint_move"}
    for name, v in controllers(vectors):
        ctl = tfa.load_task(v["task_file"]).controller()
        assert ctl.input_value_names == v["input_value_names"]
        assert ctl.switch_names == v["switch_names"]
        samples = v[side]["samples"]
        # Most states are steppable; each one Rust stepped, Python steps.
        assert len(samples) >= 200, (name, v[side]["refused"])
        worst = 0.0
        for k, s in enumerate(samples):
            ctl.reset()
            ctl.set_state(s["x_v"], s["xhat_u"], s["t"])
            out = ctl.step_slots(np.array(s["values"]), s["switches"])
            ref = s["out"]
            if side == "interpreted":
                compare(out, ref, 1e-12, 1e-12, (name, k))
            else:
                tol = 1e-6 if any(ref["saturated"]) else 1e-8
                compare(out, ref, tol, 1e-10, (name, k))
            worst = max(worst, max(rel(out[key], ref[key]) for key in SOLUTIONS))
        print(f"{name} vs {side}: {len(samples)} states, worst relative difference {worst:.2e}")


@pytest.mark.parametrize("side", ["interpreted", "generated"])
def test_trajectory_matches_rust(vectors, side):
    for name, v in controllers(vectors):
        ctl = tfa.load_task(v["task_file"]).controller()
        ticks = v[side]["trajectory"]
        assert len(ticks) == 200, name
        tol = 1e-12 if side == "interpreted" else 1e-6
        for k, tick in enumerate(ticks):
            out = ctl.step_slots(tick["values"], tick["switches"])
            compare(out, tick["out"], tol, tol, (name, k))
        # The state carried over the ticks is the Rust side's.
        assert rel(ctl.xhat_u, ticks[-1]["out"]["xhat_u"]) <= tol
        assert rel(ctl.x_v, ticks[-1]["out"]["x_v"]) <= tol


def test_step_with_named_inputs_equals_step_slots(vectors):
    v = next(x for x in vectors if x["name"] == "contour_scenario2")
    task = tfa.load_task(v["task_file"])
    s = v["interpreted"]["samples"][0]
    names, values = v["input_value_names"], s["values"]
    by_name = dict(zip(names, values))
    a, b = task.controller(), task.controller()
    for c in (a, b):
        c.set_state(s["x_v"], s["xhat_u"], s["t"])
    out_a = a.step_slots(values, s["switches"])
    out_b = b.step(
        np.array(values[:6]),
        by_name["dt"],
        inputs={
            "f_d": by_name["f_d"],
            "v_d": by_name["v_d"],
            "f_s": [by_name["f_s.x"], by_name["f_s.y"], by_name["f_s.z"]],
        },
        switches=dict(zip(v["switch_names"], s["switches"])),
    )
    for key in SOLUTIONS + STATES:
        np.testing.assert_array_equal(out_a[key], out_b[key])


def test_defaults_parameters_and_reset(vectors):
    v = next(x for x in vectors if x["name"] == "joint_move")
    task = tfa.load_task(v["task_file"])
    ctl = task.controller()
    defaults = ctl.default_values()
    assert defaults.dtype == np.float64 and defaults.shape == (len(ctl.input_value_names),)
    for i in task.inputs:
        if i["kind"] == "scalar":
            assert defaults[ctl.input_value_names.index(i["name"])] == i["default"][0]
    goals = np.array(
        [defaults[ctl.input_value_names.index(n)] for n in ctl.input_value_names if n.startswith("goal_")]
    )
    # Near the goal (the commanded rates stay inside the velocity bounds).
    q = goals + np.linspace(-0.05, 0.05, 6)
    out = ctl.step(q, 0.01)
    # joint_move: each joint's error decays at K: u = -K (q - goal).
    k = ctl.params["K"]
    np.testing.assert_allclose(out["u_q"], -k * (q - goals), rtol=1e-6, atol=1e-9)
    ctl.set_param("K", 2 * k)
    assert ctl.params["K"] == 2 * k
    out2 = ctl.step(q, 0.01)
    np.testing.assert_allclose(out2["u_q"], 2 * out["u_q"], rtol=1e-6, atol=1e-9)
    assert ctl.time > 0
    ctl.reset()
    assert ctl.time == 0
