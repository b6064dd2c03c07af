"""Tests of wheelarm_tools.limits_sweep and ``wheelarm limits`` (coarse grids: fast)."""

import json
import math

import numpy as np
import pytest

from conftest import CONFIG_DIR
from wheelarm_control.outcome import Outcome
from wheelarm_control.params import load_controller_params
from wheelarm_tools import limits_sweep as ls
from wheelarm_tools.cli import main

#: 19 starts, -180 ... 0 deg in 10 deg.
COARSE = np.radians(np.linspace(-180.0, 0.0, 19))
#: Deadline of the coarse sweeps [s]: the paper's design is up and at rest from -120 deg
#: by 10 s (Fig. 5); the study's 15 s would add half again the time, and no check here.
COARSE_DEADLINE_S = 10.0


@pytest.fixture(scope="module")
def paper(robot, ctrl):
    return ls.limits_sweep(robot, ctrl, COARSE, label="paper", duration_s=COARSE_DEADLINE_S)


def test_counts_add_up_to_the_grid(paper):
    s = ls.design_summary(paper)
    assert s["starts"] == COARSE.size == 19
    assert sum(s["outcomes"].values()) == 19
    assert s["upright"] == s["outcomes"]["success"]
    assert s["upright_never_clipped"] + s["upright_clipped"] == s["upright"]
    assert s["outcomes"]["overcurrent"] == 0  # clipping is allowed
    assert s["upright"] + sum(r["starts"] for r in s["failure_ranges"]) == 19
    for r in s["failure_ranges"]:
        assert sum(r["outcomes"].values()) == r["starts"]
    assert s["upright_share"] == pytest.approx(s["upright"] / 19)
    assert 0 < s["upright"] < 19


def test_the_limits_are_the_configured_ones(paper, ctrl):
    # nothing above the limits under them; with the limits lifted, more than 12 A is asked for
    assert np.all(paper.peak_a[:, 0] <= ctrl.i_max_arm_a + 1e-12)
    assert np.all(paper.peak_a[:, 1] <= ctrl.i_max_wheel_a + 1e-12)
    assert np.max(paper.lifted_peak_a[:, 1]) > ctrl.i_max_wheel_a


def test_minus_100_deg_is_clipped(paper, ctrl):
    # the limits sweep: from q3(0) = -100 deg the paper's design needs about 14 A of wheel current
    i = int(np.argmin(np.abs(np.degrees(COARSE) + 100.0)))
    assert paper.lifted_peak_a[i, 1] == pytest.approx(14.0, abs=1.0)
    assert paper.clipped_ticks[i] > 0
    assert paper.peak_a[i, 1] == pytest.approx(ctrl.i_max_wheel_a)
    # the nominal start -120 deg stays inside the limits (8.57 A) and gets up
    j = int(np.argmin(np.abs(np.degrees(COARSE) + 120.0)))
    assert paper.clipped_ticks[j] == 0 and paper.outcome[j] == Outcome.SUCCESS


def test_lifting_the_limits_brings_up_at_least_as_many(robot, ctrl, paper):
    lifted = ctrl.replace(i_max_arm_a=20.0, i_max_wheel_a=20.0)
    rated = ls.limits_sweep(robot, lifted, COARSE, duration_s=COARSE_DEADLINE_S)
    n_412 = int(np.count_nonzero(paper.upright))
    assert int(np.count_nonzero(rated.upright)) >= n_412
    assert int(np.count_nonzero(paper.lifted_outcome == Outcome.SUCCESS)) >= n_412


def test_json_text_is_the_summary_and_the_per_start_arrays(paper):
    j = json.loads(ls.json_text([paper]))
    assert {k: v for k, v in j.items() if k not in ("q3_0_deg", "per_start")} == ls.summary([paper])
    assert j["q3_0_deg"] == pytest.approx(np.degrees(COARSE).tolist())
    rows = j["per_start"]["paper"]
    assert rows["outcome"].count("success") == ls.design_summary(paper)["upright"]
    assert all(len(v) == 19 for v in rows.values())


def test_failure_ranges_are_the_runs_of_failed_starts():
    mask = np.array([True, True, False, True, False, False, True])
    assert ls._ranges(mask) == [(0, 1), (3, 3), (6, 6)]
    assert ls._ranges(np.zeros(3, dtype=bool)) == []


@pytest.mark.slow  # two 1801-start sweeps
def test_cli_writes_both_designs_and_refuses_to_overwrite(tmp_path, capsys):
    robust = CONFIG_DIR / "controller_robust.yaml"
    argv = [
        "limits",
        "--controller", str(CONFIG_DIR / "controller.yaml"),
        "--compare", str(robust),
        "--step-deg", "20",
        "--duration", "2",
        "--out", str(tmp_path),
    ]  # fmt: skip
    assert main([*argv, "--json"]) == 0
    cap = capsys.readouterr()
    assert cap.out.count("\n") == 1
    j = json.loads(cap.out)
    assert j["starts"] == 10 and j["grid_q3_0_deg"] == [-180.0, 0.0]
    assert set(j["designs"]) == {"controller", "controller_robust"}
    assert j["designs"]["controller_robust"]["level1_law"] == "robust"
    assert j["designs"]["controller"]["level1_law"] == "smc"
    for d in j["designs"].values():
        assert sum(d["outcomes"].values()) == 10
        assert (d["i_max_arm_a"], d["i_max_wheel_a"]) == (4.0, 12.0)
    assert (tmp_path / "limits.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    full = json.loads((tmp_path / "limits.json").read_text())
    assert full["designs"] == j["designs"]  # the file holds the printed summary too
    assert len(full["q3_0_deg"]) == 10
    assert set(full["per_start"]) == {"controller", "controller_robust"}
    assert len(full["per_start"]["controller"]["peak_wheel_a"]) == 10
    before = (tmp_path / "limits.json").read_bytes()
    assert main(argv) == 1
    assert "exist" in capsys.readouterr().err
    assert (tmp_path / "limits.json").read_bytes() == before
    assert main([*argv, "--force"]) == 0
    assert "controller_robust (level 1: robust" in capsys.readouterr().out


def test_cli_default_is_the_configured_controller(capsys):
    assert main(["limits", "--step-deg", "90", "--duration", "1", "--json"]) == 0
    j = json.loads(capsys.readouterr().out)
    assert list(j["designs"]) == ["controller"] and j["starts"] == 3


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--step-deg", "7"], "--step-deg 7: must divide 180"),
        (["--step-deg", "0"], "--step-deg 0: must be in (0, 180]"),
        (["--duration", "0.015"], "--duration 0.015: must be a positive multiple"),
        (["--compare", "/nonexistent/c.yaml"], "/nonexistent/c.yaml"),
    ],
)
def test_cli_user_errors_are_one_line(tmp_path, capsys, extra, message):
    out = tmp_path / "out"
    assert main(["limits", "--step-deg", "90", "--out", str(out), *extra]) == 1
    err = capsys.readouterr().err
    assert err.startswith("wheelarm limits: error: ") and err.count("\n") == 1
    assert message in err
    assert not out.exists()  # nothing left behind


def test_usage_error_exits_2():
    assert main(["limits", "--step-deg", "ten"]) == 2


def test_duplicate_file_gets_a_second_label(tmp_path, capsys):
    path = str(CONFIG_DIR / "controller.yaml")
    argv = ["limits", "--controller", path, "--compare", path, "--step-deg", "90"]
    assert main([*argv, "--duration", "1", "--json"]) == 0
    assert list(json.loads(capsys.readouterr().out)["designs"]) == ["controller", "controller#2"]


def test_shipped_files_have_the_4_12_limits():
    for name in ("controller.yaml", "controller_robust.yaml"):
        c = load_controller_params(CONFIG_DIR / name)
        assert (c.i_max_arm_a, c.i_max_wheel_a) == (4.0, 12.0)
    assert math.isclose(np.degrees(COARSE[1] - COARSE[0]), 10.0)
