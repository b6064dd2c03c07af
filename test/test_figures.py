"""The README's figures, measured before the architecture refactor, are the oracle here.

Each study runs through the ``wheelarm`` command (``--json``) as a user would; the
numbers are those printed in README.md ("The wheelarm command", "Robustness") and
docs/results/, recorded on the commit before the one mode machine and the one
closed loop. A refactor that changes any of them fails here.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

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


def test_section5_sweep(capsys, monkeypatch):
    """The paper's claim (Section V) on the full 1801-run grid: no run leaves E."""
    # Exact counts hold here by construction: the nearest start to the boundary of E is
    # 2.5e-5 of gamma inside or out (test_the_sweep_starts_are_far_from_the_boundary),
    # every run ends at the origin, deep inside E, and E is invariant (Theorem 1), so
    # "entered" and "left" are properties of the runs, not counts on a knife's edge.
    import numpy as np

    from wheelarm_sim import sweep

    swept = []  # the command's own sweep, kept for the per-run checks below
    run_sweep = sweep.sweep

    def keep(*args, **kwargs):
        swept.append(run_sweep(*args, **kwargs))
        return swept[-1]

    monkeypatch.setattr(sweep, "sweep", keep)
    r = run_json(capsys, "sweep")
    assert (r["runs"], r["start_in_e"], r["entered_e"], r["left_e_after_entry"]) == (
        1801,
        737,
        1801,
        0,
    )
    (res,) = swept
    # E's boundary at q3(0) = -76.7 deg (Fig. 4): the starts just below are in E
    q3 = np.degrees(res.q3_0_rad)
    assert np.all(res.start_in_e[(q3 > -100.0) & (q3 < -76.8)])
    assert not np.any(res.start_in_e[q3 > -76.6])
    assert np.all(np.abs(np.degrees(res.final_x[:, [0, 2]])) < 0.5)


def test_the_sweep_starts_are_far_from_the_boundary():
    """No start of the sweep lies within rounding of V = gamma (so 737 cannot flip)."""
    import numpy as np

    from wheelarm_control import stability
    from wheelarm_control.model import whole_body
    from wheelarm_control.params import ControllerParams, load_robot_params
    from wheelarm_control.share import config_file
    from wheelarm_sim.plant import initial_state
    from wheelarm_sim.sweep import section5_config, sweep_q3_grid

    cfg = section5_config(load_robot_params(config_file("robot.yaml")), ControllerParams.defaults())
    sec = stability.section4(cfg.robot, cfg.ctrl)
    x = initial_state(sweep_q3_grid())
    margin = stability.V(sec, *whole_body(cfg.consts, x[:, 0], x[:, 2], x[:, 3], x[:, 5]))
    margin = margin / sec.gamma - 1.0
    assert np.count_nonzero(margin <= 0) == 737
    assert np.min(np.abs(margin)) > 1e-9  # a billion times the rounding of a double


def test_comparison_with_the_baseline(capsys):
    rows = {row["method"]: row for row in run_json(capsys, "compare")["rows"]}
    smc, base = rows["smc"], rows["baseline"]
    assert smc["max_q2_deg"] == pytest.approx(212.8, abs=0.05)
    assert (smc["clipped_ticks"], smc["outcome"]) == (0, "success")
    assert base["max_q2_deg"] == pytest.approx(2217.4, abs=0.05)
    assert base["max_q2_m"] == pytest.approx(7.74, abs=0.005)
    assert (base["peak_arm_a"], base["peak_wheel_a"]) == (4.0, 12.0)
    # a tick at the current limit is counted; one within rounding of it could flip
    assert abs(base["clipped_ticks"] - 83) <= 2 and base["outcome"] == "overcurrent"


#: How far a Monte Carlo count of N = 1000 runs may move between machines [runs].
#: Another BLAS kernel (OPENBLAS_CORETYPE) changes the last bit of the batched solves; a
#: closed loop whose outcome is decided within a hair (a fall near the q1 limit, a run
#: that comes to rest at about the 15 s deadline) amplifies that and flips. Measured:
#: 1 run of 1000 at +-10 % between the kernels a user's machine and this one picked,
#: up to 4 at the other levels (697 against 693 with no mismatch), and 7 between
#: Sandybridge (no FMA) and the default kernel here (440 against 447). 20 runs (2 %) is
#: about three times the largest flip seen and under two thirds of the 95 % confidence
#: half-width at 45 % (+-31 runs): a change of the design that the study can tell from
#: chance still fails here, one rounding difference does not.
MC_TOLERANCE_RUNS = 20

#: The study's committed result, which docs/results/ROBUSTNESS.md and the README quote.
ROBUSTNESS_JSON = Path(__file__).resolve().parents[1] / "docs/results/robustness.json"

#: The kernels the +-10 % study runs under: the machine's own choice (unset) and one set
#: by OPENBLAS_CORETYPE, Sandybridge: it has no FMA, so its rounding differs from the
#: default kernel on any x86 machine of today (Haswell, which some machines here set, is
#: the default kernel itself on others; the whole suite runs under it in the check of
#: docs/TESTING.md).
KERNELS = {"unset": None, "Sandybridge": "Sandybridge"}


def start_study_under_kernel(coretype: str | None) -> subprocess.Popen:
    """``wheelarm robustness --n 1000 --mismatch 0.1`` started in a fresh process on one
    kernel. One worker: its four chunks of 250 runs are those of ``--workers 2`` (the
    result is theirs), run in the process itself, with no pool to start."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("OPENBLAS_")}
    if coretype is not None:
        env["OPENBLAS_CORETYPE"] = coretype
    argv = ["robustness", "--n", "1000", "--mismatch", "0.1", "--workers", "1", "--json"]
    return subprocess.Popen(
        [str(Path(sys.prefix) / "bin/wheelarm"), *argv],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.fixture(scope="module")
def ten_percent_by_kernel() -> dict[str, dict]:
    """The +-10 % study under each kernel, the kernels side by side (a core each)."""
    procs = {name: start_study_under_kernel(coretype) for name, coretype in KERNELS.items()}
    try:
        done = {name: proc.communicate(timeout=600) for name, proc in procs.items()}
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    for name, proc in procs.items():
        assert proc.returncode == 0, (name, done[name][1])
    return {name: json.loads(out) for name, (out, _) in done.items()}


def test_monte_carlo_at_ten_percent_mismatch(ten_percent_by_kernel):
    # The one figure the refactor changed on purpose: the batched sensor chain now is the
    # node's (the wheel encoder reads q2 - q1, the estimate adds the measured q1), checked
    # against SensorModel + estimate in test_sensors.py. Before, it quantised q2 itself and
    # kept IMU noise out of q2: 634 successes, 327 faults, 25 moving. The falls are the
    # same runs; IMU noise in dq2 now keeps 212 runs moving at 15 s.
    documented = json.loads(ROBUSTNESS_JSON.read_text(encoding="utf-8"))
    for name, r in ten_percent_by_kernel.items():
        assert r["runs"] == 1000 and r["seed"] == 0, name
        assert sum(r["outcomes"].values()) == 1000, name
        assert r["outcomes"]["nonfinite"] == 0, name
        for outcome, count in documented["outcomes"].items():
            assert abs(r["outcomes"][outcome] - count) <= MC_TOLERANCE_RUNS, (name, outcome, r)
        assert r["successes"] == r["outcomes"]["success"], name


def test_blas_kernels_agree_within_the_tolerance(ten_percent_by_kernel):
    runs = list(ten_percent_by_kernel.items())
    for i, (a, ra) in enumerate(runs):
        for b, rb in runs[i + 1 :]:
            for outcome, count in ra["outcomes"].items():
                assert abs(rb["outcomes"][outcome] - count) <= MC_TOLERANCE_RUNS, (a, b, outcome)
    # what the kernels did, in the test log (they may or may not flip a run)
    print({name: r["outcomes"] for name, r in runs})
