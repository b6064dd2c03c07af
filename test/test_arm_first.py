"""Arm first (wheelarm_control.arm_first): the arm swings into the window, then the law lifts.

Checked: in the window the wrapper commands exactly as the law it wraps; the scalar
form (the 100 Hz tick) equals the batched one (the studies) along a run; from starts
outside the window the body stays on the floor while the arm swings, the law takes
over at the bound, and the robot ends upright within the current limits; bad windows
are refused; and the 1801-start figures of docs/results/ARM_FIRST.md are its JSON's.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from conftest import CONFIG_DIR
from wheelarm_control.arm_first import ARRIVE_TOL_RAD, ArmFirst, arm_first_enabled
from wheelarm_control.controller_config import make_config
from wheelarm_control.errors import ParamError
from wheelarm_control.laws import make_law
from wheelarm_control.outcome import Outcome, SuccessCriterion, evaluate
from wheelarm_control.params import ControllerParams, load_controller_params
from wheelarm_control.robust import RobustSmc
from wheelarm_sim import plant
from wheelarm_sim.closed_loop import closed_loop

RESULTS = Path(__file__).resolve().parents[1] / "docs/results"


@pytest.fixture(scope="module")
def robust():
    return load_controller_params(CONFIG_DIR / "controller_robust.yaml")


@pytest.fixture(scope="module")
def arm_first():
    return load_controller_params(CONFIG_DIR / "controller_robust_af.yaml")


def test_the_shipped_files_differ_only_in_the_window(robust, arm_first):
    a, b = robust.to_mapping(), arm_first.to_mapping()
    changed = {k for k in a if a[k] != b[k]}
    assert changed == {"arm_first_q3_min_deg", "arm_first_q3_max_deg", "arm_first_i_max_a"}
    assert not arm_first_enabled(robust) and arm_first_enabled(arm_first)


def test_the_default_window_leaves_the_law_unwrapped(robot, robust, arm_first):
    assert type(make_law("robust", robot, robust, 1e-3)) is RobustSmc
    law = make_law("robust", robot, arm_first, 1e-3)
    assert isinstance(law, ArmFirst) and law.name == "robust" and law.stateful


def test_inside_the_window_it_commands_as_the_law_it_wraps(robot, robust, arm_first):
    q3 = np.radians([-130.0, -124.5, -120.0, -113.0, -110.0])
    x0 = plant.initial_state(q3)
    a = closed_loop(make_config(robot, robust), x0, 4.0)
    b = closed_loop(make_config(robot, arm_first), x0, 4.0)
    np.testing.assert_array_equal(a.final_x, b.final_x)
    np.testing.assert_array_equal(a.peak_u_a, b.peak_u_a)


def _along_a_run(robot, ctrl, q3_0_deg, seconds=6.0):
    """The true states at the ticks of a run from q3_0_deg (recorded every tick)."""
    res = closed_loop(
        make_config(robot, ctrl),
        plant.initial_state(np.radians([q3_0_deg])),
        seconds,
        record_every=1,
    )
    return res.x[0]


@pytest.mark.parametrize("q3_0_deg", [-170.0, -60.0])
def test_scalar_and_batched_forms_agree_along_a_run(robot, arm_first, q3_0_deg):
    law = make_law("robust", robot, arm_first, 1e-3)
    xs = _along_a_run(robot, arm_first, q3_0_deg)
    z_scalar: tuple = ()
    z_batch = np.full((1, law.state_size), math.nan)
    phases = set()
    for x in xs:
        res, z_scalar = law.step_z(tuple(map(float, x)), z_scalar)
        u, _, valid, z_batch = law.step_batch_z(x[None, :], z_batch)
        assert valid[0] and not res.reason
        np.testing.assert_allclose(u[0], [res.u1, res.u2], rtol=1e-12, atol=1e-12)
        n = len(z_scalar)
        np.testing.assert_allclose(z_batch[0, :n], z_scalar, rtol=1e-12, atol=1e-12)
        phases.add(z_scalar[0])
    assert phases == {0.0, 1.0}  # both the swing and the law were compared


#: Starts outside the window and the bound each swings to [deg].
SWINGS = {-160.0: -130.0, -60.0: -110.0, 0.0: -110.0}


@pytest.fixture(scope="module")
def swung(robot, arm_first):
    """The runs from the SWINGS starts, one batch (the rows are independent runs)."""
    cfg = make_config(robot, arm_first)
    return cfg, closed_loop(
        cfg, plant.initial_state(np.radians(list(SWINGS))), 15.0, record_every=1
    )


@pytest.mark.parametrize("q3_0_deg", list(SWINGS))
def test_the_arm_swings_on_the_floor_then_the_law_lifts_it_upright(swung, arm_first, q3_0_deg):
    bound_deg = SWINGS[q3_0_deg]
    cfg, batch = swung
    i = list(SWINGS).index(q3_0_deg)
    res = batch._replace(**{f: getattr(batch, f)[i : i + 1] for f in batch._fields if f != "t"})
    x = res.x[0]
    law = cfg.law
    z: tuple = ()
    handover = None
    for k, xk in enumerate(x):
        _, z = law.step_z(tuple(map(float, xk)), z)
        if z[0] == 1.0:
            handover = k
            break
    assert handover is not None and handover > 10
    on_floor = x[:handover, 0]
    assert np.all(on_floor > math.pi / 2 - math.radians(0.1))  # the swing did not lift it
    assert abs(x[handover, 2] - math.radians(bound_deg)) < ARRIVE_TOL_RAD
    assert np.all(np.abs(res.u[0, :handover, 0]) <= arm_first.i_max_arm_a)
    out = evaluate(
        res.final_x, res.clipped_ticks, res.faulted, SuccessCriterion(allow_clipping=True),
        res.nonfinite, res.fell,
    )  # fmt: skip
    assert out[0] == Outcome.SUCCESS
    assert res.min_arm_clearance[0] >= 0.0  # the front wheels never went under the floor


def test_a_window_upside_down_is_refused(arm_first):
    with pytest.raises(ParamError, match=r"arm_first_q3_min_deg = -100\.0: must be <= arm_first"):
        arm_first.replace(arm_first_q3_min_deg=-100.0, arm_first_q3_max_deg=-120.0)


def test_a_law_that_cannot_swing_first_is_refused(robot, arm_first):
    with pytest.raises(ParamError, match="the law 'baseline' cannot swing its arm first"):
        make_law("baseline", robot, arm_first, 1e-3)


def test_the_swing_current_is_at_most_the_arm_limit(robot, arm_first):
    low = arm_first.replace(i_max_arm_a=1.0)
    law = make_law("robust", robot, low, 1e-3)
    assert law.i_up == 1.0 and law.i_down == 1.0


def test_default_controller_params_have_no_window():
    assert not arm_first_enabled(ControllerParams.defaults())


def test_the_documented_start_counts_are_the_json(arm_first):
    data = json.loads((RESULTS / "arm_first/limits.json").read_text(encoding="utf-8"))
    af = data["designs"]["controller_robust_af"]
    shipped = data["designs"]["controller_robust"]
    doc = (RESULTS / "ARM_FIRST.md").read_text(encoding="utf-8")
    for d in (af, shipped):
        assert f"{d['upright']} of 1801" in doc
        assert f"{d['upright_arm_above_floor']} of 1801" in doc
    assert af["upright_arm_above_floor"] >= 0.75 * 1801  # issue 24's goal, counted strictly


def test_the_alternatives_row_is_the_measured_files():
    data = json.loads((RESULTS / "arm_first/limits.json").read_text(encoding="utf-8"))
    af = data["designs"]["controller_robust_af"]
    mean = json.loads((RESULTS / "arm_first/robust_af_seed31.json").read_text(encoding="utf-8"))
    shipped = json.loads((RESULTS / "alternatives/robust_seed31.json").read_text(encoding="utf-8"))
    row = next(
        line
        for line in (RESULTS / "ALTERNATIVES.md").read_text(encoding="utf-8").splitlines()
        if line.startswith("| robust, arm first")
    )
    n = af["starts"]
    assert f"**{af['upright']} ({100 * af['upright'] / n:.1f} %)**" in row
    assert (
        f"{af['upright_arm_above_floor']} ({100 * af['upright_arm_above_floor'] / n:.1f} %)" in row
    )
    assert f"{100 * mean['success_rate']:.1f} % (the same {mean['successes']} runs" in row
    assert mean["outcomes"] == shipped["outcomes"]  # the study's starts are all in the window


@pytest.mark.slow  # a 15 s lockstep run of the controller and simulator nodes over DDS
def test_the_nodes_swing_the_arm_first_and_stand_up_from_minus_40(ros):
    """The paper's law falls from q3(0) = -40 deg (test_limits_sweep: it fails above about
    -63 deg); with the window -130...-110 deg set as node parameters, the controller node
    swings the arm back on the floor and the simulator node ends upright."""
    from ros_helpers import run_loop

    window = {"arm_first_q3_min_deg": -130.0, "arm_first_q3_max_deg": -110.0}
    sim, _ctrl, u = run_loop(
        ros,
        15.0,
        sim_params={"initial_q3_deg": -40.0},
        ctrl_params={**window, "arm_first_i_max_a": 1.85},
    )
    assert sim.summary["upright"], sim.summary
    assert np.max(np.abs(u[:, 0])) <= 4.0 and np.max(np.abs(u[:, 1])) <= 12.0
