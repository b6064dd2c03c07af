"""Tests of wheelarm_tools.roa and wheelarm_tools.compare, and their CLI subcommands."""

import json
import math

import numpy as np
import pytest

from wheelarm_control import model, stability
from wheelarm_control.errors import ParamError
from wheelarm_control.outcome import Outcome
from wheelarm_tools import roa
from wheelarm_tools.cli import main


def test_initial_states_grid():
    x0 = roa.initial_states(np.radians([-120.0, -60.0]), np.array([-1.0, 0.0, 1.0]))
    assert x0.shape == (3, 2, 6)
    assert np.all(x0[..., 0] == math.pi / 2)
    np.testing.assert_allclose(x0[:, 1, 2], math.radians(-60.0))
    np.testing.assert_allclose(x0[2, :, 3], 1.0)


def test_small_grid_inside_and_outside_e(robot, ctrl):
    # -120 deg at rest is inside E (Fig. 4) and is brought up; a start far outside
    # E with a large body rate towards the front is not, with the current limits
    res = roa.region_of_attraction(
        robot,
        ctrl,
        np.radians([-120.0, -10.0]),
        np.array([0.0, 3.0]),
        duration_s=10.0,
        variants=("smc+switch", "smc+switch+limits"),
    )
    assert res.start_in_e[0, 0] and not res.start_in_e[1, 1]
    assert res.success["smc+switch"][0, 0]
    assert res.success["smc+switch+limits"][0, 0]
    assert res.outcome["smc+switch+limits"][1, 1] != Outcome.SUCCESS
    sec = stability.section4(robot, ctrl)
    x0 = roa.initial_states(res.q3_0_rad, res.dq1_0_rad_s)
    th = model.theta_g(robot, x0[..., :3])
    np.testing.assert_allclose(res.theta_g0_rad, th)
    np.testing.assert_array_equal(res.start_in_e, stability.in_E(sec, th, x0[..., 3]))
    s = res.summary()
    assert s["points"] == 4 and set(s["variants"]) == {"smc+switch", "smc+switch+limits"}


def test_unknown_variant_is_rejected(robot, ctrl):
    with pytest.raises(ParamError, match="variant"):
        roa.region_of_attraction(robot, ctrl, [0.0], [0.0], duration_s=0.1, variants=("pid",))


def test_roa_figure(tmp_path, robot, ctrl):
    res = roa.region_of_attraction(
        robot, ctrl, np.radians([-150.0, -120.0, -90.0]), [-1.0, 0.0, 1.0], duration_s=0.5
    )
    out = roa.plot_roa(res, robot, ctrl, tmp_path / "roa.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_figures_are_written_world_readable(tmp_path):
    """PNGs go through a 0600 temporary file but end up 0644, with no temporary left."""
    import stat

    import matplotlib.pyplot as plt

    from wheelarm_tools.plots import save_png

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    out = save_png(fig, tmp_path / "sub" / "f.png", dpi=50)
    assert stat.S_IMODE(out.stat().st_mode) == 0o644
    assert out.read_bytes().startswith(b"\x89PNG")
    assert [p.name for p in out.parent.iterdir()] == ["f.png"]


def test_compare_cli_json_and_outputs(tmp_path, capsys, robot):
    assert main(["compare", "--json", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    rows = {r["method"]: r for r in out["rows"]}
    assert rows["baseline"]["max_q2_deg"] > 2 * rows["smc"]["max_q2_deg"]
    assert rows["smc"]["outcome"] == "success"
    assert rows["smc"]["max_q2_m"] == pytest.approx(
        math.radians(rows["smc"]["max_q2_deg"]) * robot.r
    )
    assert (tmp_path / "compare_q2.png").is_file()
    assert "| SMC + LQR" in (tmp_path / "compare.md").read_text()


def test_robustness_cli_json(capsys):
    argv = ["robustness", "--n", "2", "--workers", "1", "--seed", "1", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["runs"] == 2 and 0 <= out["successes"] <= 2
    lo, hi = out["ci95_wilson"]
    assert 0.0 <= lo <= out["success_rate"] <= hi <= 1.0


def test_robustness_cli_usage_error():
    assert main(["robustness", "--engine", "ray"]) == 2
