"""The README's figures, measured before the architecture refactor, are the oracle here.

Each study runs through the ``wheelarm`` command (``--json``) as a user would; the
numbers are those printed in README.md ("The wheelarm command", "Robustness") and
docs/results/, recorded on the commit before the one mode machine and the one
closed loop. A refactor that changes any of them fails here.
"""

from __future__ import annotations

import json

import pytest

from wheelarm_tools.cli import main


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_simulate_from_minus_120(capsys, tmp_path):
    r = run_json(capsys, "simulate", "--q3-0", "-120", "--out", str(tmp_path))
    assert r["switch_time_s"] == pytest.approx(3.29, abs=1e-9)
    assert r["max_wheel_angle_deg"] == pytest.approx(212.8, abs=0.05)
    assert r["max_travel_m"] == pytest.approx(0.74, abs=0.005)
    assert r["peak_arm_current_a"] == pytest.approx(2.58, abs=0.005)
    assert r["peak_wheel_current_a"] == pytest.approx(8.57, abs=0.005)
    assert abs(r["final_q1_deg"]) < 0.002 and abs(r["final_q3_deg"]) < 0.002


def test_section5_sweep(capsys):
    r = run_json(capsys, "sweep")
    assert (r["runs"], r["start_in_e"], r["entered_e"], r["left_e_after_entry"]) == (
        1801,
        737,
        1801,
        0,
    )


def test_comparison_with_the_baseline(capsys):
    rows = {row["method"]: row for row in run_json(capsys, "compare")["rows"]}
    smc, base = rows["smc"], rows["baseline"]
    assert smc["max_q2_deg"] == pytest.approx(212.8, abs=0.05)
    assert (smc["clipped_ticks"], smc["outcome"]) == (0, "success")
    assert base["max_q2_deg"] == pytest.approx(2217.4, abs=0.05)
    assert base["max_q2_m"] == pytest.approx(7.74, abs=0.005)
    assert (base["peak_arm_a"], base["peak_wheel_a"]) == (4.0, 12.0)
    assert (base["clipped_ticks"], base["outcome"]) == (83, "overcurrent")


def test_monte_carlo_at_ten_percent_mismatch(capsys):
    r = run_json(capsys, "robustness", "--n", "1000", "--mismatch", "0.1", "--workers", "2")
    assert r["runs"] == 1000 and r["seed"] == 0
    # The one figure the refactor changed on purpose: the batched sensor chain now is the
    # node's (the wheel encoder reads q2 - q1, the estimate adds the measured q1), checked
    # against SensorModel + estimate in test_sensors.py. Before, it quantised q2 itself and
    # kept IMU noise out of q2: 634 successes, 327 faults, 25 moving. The falls are the
    # same runs; IMU noise in dq2 now keeps 212 runs moving at 15 s.
    assert r["successes"] == 447
    assert r["outcomes"] == {
        "success": 447,
        "nonfinite": 0,
        "fault": 327,
        "overcurrent": 4,
        "not_upright": 10,
        "moving": 212,
    }
