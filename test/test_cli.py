"""The `wheelarm` command: main([...]) and its JSON output."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from wheelarm_tools.cli import COMMANDS, main


def run_json(capsys: pytest.CaptureFixture[str], argv: list[str], code: int = 0) -> dict:
    assert main(argv) == code
    out = capsys.readouterr().out
    assert out.count("\n") == 1  # exactly one JSON object on stdout
    return json.loads(out)


def test_subcommands_are_listed() -> None:
    assert [c.name for c in COMMANDS][:4] == ["stability", "simulate", "sweep", "plot"]


def test_stability_json(capsys) -> None:
    j = run_json(capsys, ["stability", "--json"])
    assert set(j) == {"proposition1_margin", "assumption1", "gamma", "boundary_q3_deg"}
    assert j["proposition1_margin"] > 0 and j["gamma"] > 0
    assert len(j["assumption1"]) == 8 and all(m > 0 for m in j["assumption1"].values())
    assert any(abs(b + 76.7) <= 0.1 for b in j["boundary_q3_deg"])


def test_simulate_json_and_time_series(capsys, tmp_path: Path) -> None:
    j = run_json(capsys, ["simulate", "--duration", "5", "--out", str(tmp_path), "--json"])
    assert set(j) == {
        "max_wheel_angle_deg", "max_travel_m", "peak_arm_current_a", "peak_wheel_current_a",
        "switch_time_s", "final_q1_deg", "final_q3_deg", "final_dq2_deg_s", "settle_time_s",
        "verdict",
    }  # fmt: skip
    assert j["verdict"]["outcome"] == "upright" and j["verdict"]["t_s"] == j["settle_time_s"]
    assert j["max_travel_m"] == pytest.approx(0.2 * math.radians(j["max_wheel_angle_deg"]))
    assert 0.0 < j["switch_time_s"] < 5.0
    assert abs(j["final_q1_deg"]) < 0.5 and abs(j["final_q3_deg"]) < 0.5
    (npz,) = tmp_path.glob("*.npz")
    with np.load(npz) as data:
        assert data["q"].shape == (5001, 3) and data["t"][-1] == pytest.approx(5.0)


def test_simulate_no_switch_has_no_switch_time(capsys, tmp_path: Path) -> None:
    argv = ["simulate", "--no-switch", "--duration", "1", "--c", "50", "--out", str(tmp_path)]
    j = run_json(capsys, [*argv, "--json"], code=6)  # 1 s of SMC: not upright yet
    assert j["switch_time_s"] is None and j["verdict"]["outcome"] == "not upright"


def test_sweep_json(capsys, monkeypatch) -> None:
    # every 10th degree: the command and its JSON, not the 1801 counts, which
    # test_figures.py::test_section5_sweep holds to the README through the same command
    from wheelarm_sim import sweep

    grid = sweep.sweep_q3_grid
    monkeypatch.setattr(sweep, "sweep_q3_grid", lambda: grid(step_deg=10.0))
    j = run_json(capsys, ["sweep", "--json"])
    assert set(j) == {"runs", "start_in_e", "entered_e", "left_e_after_entry", "wall_s"}
    assert j["runs"] == 19 and j["entered_e"] == 19 and j["left_e_after_entry"] == 0
    assert capsys.readouterr().err == ""  # no progress bar off a terminal


@pytest.mark.slow  # five 10 s simulations
def test_plot_writes_pngs(capsys, tmp_path: Path) -> None:
    assert main(["plot", "--out", str(tmp_path)]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["fig4_region_e.png", "fig5_transformation.png", "fig6_switch.png"]
    for p in tmp_path.iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_errors_exit_1_with_message(capsys, tmp_path: Path) -> None:
    bad = tmp_path / "robot.yaml"
    bad.write_text("m1: 18.0\n")
    assert main(["stability", "--robot", str(bad)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("wheelarm stability: error: ") and "missing key" in err
    assert err.count("\n") == 1
    assert main(["stability", "--robot", str(tmp_path / "none.yaml")]) == 1


def test_usage_errors_exit_2(capsys) -> None:
    assert main(["simulate", "--bogus"]) == 2
    assert main([]) == 2


# -- report: the figure's window ----------------------------------------------------------


def _report_series(t, q, dq, mode):
    from wheelarm_tools.report import ReportSeries

    n = t.size
    return ReportSeries(t, q, dq, np.zeros((n, 2)), np.zeros((n, 2)), q[:, 0], mode, "test")


def test_report_default_window_is_the_transformation_not_the_whole_run(cfg):
    """A 20 s run of the nominal transformation: the window ends a little after it settles."""
    from wheelarm_control import metrics
    from wheelarm_sim.closed_loop import simulate
    from wheelarm_sim.plant import initial_state
    from wheelarm_tools.report import default_window

    res = simulate(cfg, initial_state(math.radians(-120.0)), 20.0, record_every=10)
    series = _report_series(res.t, res.q, res.dq, res.mode)
    m = metrics.transformation_metrics(res.t, res.q, res.dq, res.u, res.mode, r_m=0.2)
    settle = m.settle_time_s
    assert 3.0 < settle < 10.0
    start, end = default_window(series)
    assert start == 0.0
    assert end == pytest.approx(settle + max(1.0, 0.2 * settle), abs=0.011)


def test_report_default_window_of_a_run_that_never_settles_ends_after_the_fault():
    """It falls (FAULT at 8 s) and comes to rest at 10 s on its side, then 50 s of nothing."""
    from wheelarm_control.supervisor import Mode
    from wheelarm_tools.report import default_window

    t = np.arange(0.0, 60.0, 0.01)
    q = np.zeros((t.size, 3))
    q[:, 0] = math.radians(95.0)  # on its side: never upright
    dq = np.zeros((t.size, 3))
    dq[t < 10.0, 0] = 1.0  # moving until 10 s
    mode = np.where(t < 8.0, int(Mode.SMC), int(Mode.FAULT))
    start, end = default_window(_report_series(t, q, dq, mode))
    assert start == 0.0 and end == pytest.approx(1.2 * 9.99)  # the last moving sample + 20 %


def test_report_figure_shows_the_window_and_says_the_summary_is_the_whole_run(
    tmp_path, monkeypatch
):
    from wheelarm_tools import plots, report

    t = np.arange(0.0, 60.0, 0.01)
    q = np.zeros((t.size, 3))
    series = _report_series(t, q, np.zeros_like(q), np.full(t.size, 1))
    drawn = {}

    def fake(runs, out_path, *, title=None):
        drawn["t"], drawn["title"] = runs[0][1].t, title
        Path(out_path).write_bytes(b"png")
        return Path(out_path)

    monkeypatch.setattr(plots, "plot_transformation", fake)
    monkeypatch.setattr(report, "markdown", lambda summary, title: "")
    report.write_report(series, {"x": 1}, tmp_path, "run", figure_window_s=(2.0, 7.5))
    assert drawn["t"][0] == pytest.approx(2.0) and drawn["t"][-1] == pytest.approx(7.5)
    assert "shown: 2.00 to 7.50 s of 59.99 s" in drawn["title"]
    assert "the summary numbers cover the whole run" in drawn["title"]
