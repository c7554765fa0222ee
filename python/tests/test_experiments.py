"""The simulator's paper experiments from Python: the logs' shapes and the
physics the README states.

README (``cargo run --release -p tfa-examples --bin tfa-contour``), exp. 1
scenario 1: steady force error without rejection 4.56 N (mean over
[3.5, 5.0) s), the exact steady state of the loop 4.58 N, eq. 33 4.10 N;
with d1 rejected 0.16 N; the wrist_3 joint limit stops it after 0.89
revolutions. Exp. 2, d1+d2: RMS 0.43 (0.43 .. 0.44) N over the seeds.
"""

import math

import numpy as np
import pytest

import tfa

DT = 0.005
FOLLOW = 3


def exact_steady_state(v_d, k1, k2, r_eff, k_stiff, k_true, f_d, t_delay):
    """The exact steady state of the scenario-1 loop on a circle (the
    README's relation), written here independently of the Rust code:
    ``K1 delta cos(delta + K1 delta t_delay) = v_d / R_c`` with
    ``R_c = R_eff - (f_d - error) / K_true``, error ``K_stiff v_d
    tan(delta + K1 delta t_delay) / K2``."""
    a = 1.0 + k1 * t_delay
    error, delta = k_stiff * v_d**2 / (k1 * k2 * r_eff), 0.0
    for _ in range(100):
        rhs = v_d / (k1 * (r_eff - (f_d - error) / k_true))
        for _ in range(50):
            f = delta * math.cos(a * delta) - rhs
            df = math.cos(a * delta) - a * delta * math.sin(a * delta)
            delta -= f / df
        error = k_stiff * v_d * math.tan(a * delta) / k2
    return error


@pytest.fixture(scope="module")
def exp1():
    return tfa.exp1()


def check_log(log):
    n = len(log["t"])
    assert n > 100
    for key, cols in [("q", 6), ("u", 6), ("f_sensor", 3), ("f_tf", 3), ("x_v", 2),
                      ("xhat_u", 2), ("xhat_u_dot", 2), ("dhat", 2), ("reject", 2)]:
        assert log[key].shape == (n, cols), key
    for key in ["phase", "force_error", "true_force", "true_force_error", "penetration",
                "normal_angle", "s", "d1_truth", "d1_actual"]:
        assert log[key].shape == (n,), key
    assert log["reject"].dtype == np.bool_
    np.testing.assert_allclose(np.diff(log["t"]), DT, rtol=1e-9)
    assert set(np.unique(log["phase"])) <= {0, 1, 2, 3}
    assert np.all(np.diff(log["phase"].astype(int)) >= 0)
    assert np.all(np.isfinite(log["q"]))


def test_exp1_logs_and_steady_state(exp1):
    s1 = exp1["s1"]
    log = s1["log"]
    check_log(log)
    # The statistic is the mean of the logged force error over its window.
    t0, t1 = s1["before_window"]
    window = (log["phase"] == FOLLOW) & (log["t"] >= t0) & (log["t"] < t1)
    mean = float(np.mean(log["force_error"][window]))
    assert mean == pytest.approx(s1["before"]["mean"], abs=1e-12)
    # README: 4.56 N simulated, 4.58 N exact, 4.10 N eq. 33.
    assert mean == pytest.approx(4.56, abs=0.02)
    p = exp1["paper_point"]
    exact = exact_steady_state(p["v_d"], p["k1"], p["k2"], p["r_eff"], p["k_stiff"],
                               2500.0, 10.0, p["t_delay"])
    assert exact == pytest.approx(p["exact"], rel=1e-9)
    assert mean == pytest.approx(exact, rel=0.01)
    eq33 = p["k_stiff"] * p["v_d"] ** 2 / (p["k1"] * p["k2"] * p["r_eff"])
    assert eq33 == pytest.approx(p["eq33"], rel=1e-12)
    assert eq33 == pytest.approx(4.10, abs=0.005)
    # With d1 rejected the error nearly vanishes (README: 0.16 N) ...
    assert abs(s1["after"]["mean"]) < 0.25
    # ... and scenario 1 stops at the wrist's limit within one revolution.
    assert s1["stop"] is not None and "wrist_3" in s1["stop"]
    assert 0.8 < s1["revolutions"] < 1.0


def test_exp1_scenario2_runs_its_duration(exp1):
    s2 = exp1["s2"]
    check_log(s2["log"])
    assert s2["stop"] is None
    assert s2["log"]["t"][-1] == pytest.approx(36.0, abs=1e-9)
    assert s2["revolutions"] > 3
    # Rejection switches on at 5 s (while following) and stays on.
    log = s2["log"]
    on = log["reject"][:, 0]
    assert not on[log["t"] < 5.0 - 1e-9].any() and on[log["t"] > 5.0 + 1e-9].all()
    # d1 rejected lowers the error (README: 6.72 N -> 2.20 N).
    assert s2["after"]["mean"] < 0.5 * s2["before"]["mean"]


def test_interpreted_and_generated_runs_agree():
    gen = tfa.run(backend="generated", duration=3.0, rejection="d1", reject_at=2.0)
    itp = tfa.run(backend="interpreted", duration=3.0, rejection="d1", reject_at=2.0)
    assert gen["controller"] != itp["controller"]
    check_log(gen["log"])
    a, b = gen["log"]["force_error"], itp["log"]["force_error"]
    assert a.shape == b.shape
    assert np.max(np.abs(a - b)) < 1e-9


def test_exp2_d1d2_rms():
    e = tfa.exp2(seeds=[2])
    assert e["seeds"] == [2]
    runs = {r["rejection"]: r for r in e["runs"]}
    assert set(runs) == {"none", "d1", "d1+d2"}
    both = runs["d1+d2"]["error"]
    assert both["window"] == (10.0, 46.0) and both["stop"] is None
    # README: 0.43 (0.43 .. 0.44) N; d1 alone 2.35 N.
    assert both["stats"]["rms"] == pytest.approx(0.43, abs=0.02)
    assert runs["d1"]["error"]["stats"]["rms"] == pytest.approx(2.35, abs=0.05)


def test_options_are_checked():
    with pytest.raises(ValueError, match="--v-d"):
        tfa.exp1(v_d=-1.0)
    with pytest.raises(ValueError, match="--scenario"):
        tfa.exp1(scenario=1)
    with pytest.raises(TypeError, match="no_such"):
        tfa.exp1(no_such=1.0)
    with pytest.raises(ValueError, match="backend"):
        tfa.run(backend="fast")


def test_exp3_rms_arcs_and_top_speeds():
    e = tfa.exp3(seeds=[1])
    (r,) = e["rms"]
    check_log(e["both"]["log"])
    # README: RMS 1.21 (1.21 .. 1.22) N -> 0.20 (0.20 .. 0.21) N, -83.3 %.
    assert r["none"]["stats"]["rms"] == pytest.approx(1.21, abs=0.02)
    assert r["both"]["stats"]["rms"] == pytest.approx(0.20, abs=0.015)
    assert r["reduction"] == pytest.approx(0.833, abs=0.005)
    # dhat1 within 7.7 % of v_d / R_eff on all 7 arcs (README).
    assert len(e["arcs"]) == 7
    for a in e["arcs"]:
        assert abs(a["estimate"] - a["truth"]) <= 0.077 * abs(a["truth"]), a
    # Top speeds, bisection to 1 mm/s: 3.74 .. 3.81 -> 6.34 .. 6.41 cm/s.
    top = {t["rejection"]: t for t in e["top"]}
    assert 0.0373 <= top["none"]["kept"] <= 0.0382
    assert 0.0633 <= top["d1+d2"]["kept"] <= 0.0642
    for t in top.values():
        assert 0 < t["lost"] - t["kept"] <= 0.001


def test_steady_sweep_within_the_exact_relation():
    points = tfa.steady_sweep()
    assert len(points) == 5
    for p in points:
        # README: within 0.66 %.
        assert abs(p["relative_error"]) < 0.007, p
        assert p["simulated"] == pytest.approx(p["exact"] * (1 + p["relative_error"]), rel=1e-12)
