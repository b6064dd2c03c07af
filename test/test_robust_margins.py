"""The stability argument of docs/ROBUST_DESIGN.md against the code that computes it.

Every row of the section's figures table is recomputed here from
:mod:`wheelarm_control.robust_margins` (the measured rates are the table's inputs; what is
derived from them is recomputed), so the document and the code cannot drift; the discrete
observer's polynomial is checked against the law's own error recursion; configure
refuses an unstable observer and logs the margins; and the observer is run on a plant
that is not its own Euler model (RK4 of the nonlinear plant, mismatched).
"""

import dataclasses
import math
import re

import numpy as np
import pytest

from conftest import CONFIG_DIR, REPO_ROOT
from wheelarm_control.controller_config import make_config
from wheelarm_control.errors import ParamError
from wheelarm_control.node_params import all_defaults, build_runtime, design_lines
from wheelarm_control.params import load_controller_params
from wheelarm_control.robust_margins import (
    ESO_WT_STABLE,
    boundary_layer,
    check_robust_design,
    eso_mu_max,
    eso_poles,
    eso_radius,
    eso_steady_error,
    margin_lines,
    robust_margins,
    start_state,
    u_eq,
)

DOC = REPO_ROOT / "docs" / "ROBUST_DESIGN.md"


#: The doc rounds to the digits it prints: half a unit of the last one, and no more.
def _close(doc_value: str, computed: float) -> bool:
    digits = len(doc_value.split(".")[1]) if "." in doc_value else 0
    return abs(float(doc_value) - computed) <= 0.5 * 10.0**-digits + 1e-9


def _table() -> dict[str, list[str]]:
    text = DOC.read_text()
    section = text[text.index("## The stability argument") : text.index("## Parameters")]
    rows = re.findall(r"^\|[^|]*\| `(\w+)` \|\s*([^|]+?)\s*\|$", section, re.M)
    return {k: [v.strip() for v in val.split(",")] for k, val in rows}


@pytest.fixture(scope="module")
def shipped():
    return load_controller_params(CONFIG_DIR / "controller_robust.yaml")


@pytest.fixture(scope="module")
def table():
    t = _table()
    assert len(t) >= 15, f"the figures table has {len(t)} rows"
    return t


def _real(p: complex) -> float:
    assert abs(p.imag) < 1e-12
    return p.real


def _derived(robot, design, d95: list[float], dmax: list[float], mu_low: float) -> dict:
    """The figures the section derives for one design from its measured rates and mu."""
    w = design.eso_bandwidth_rad_s
    wT = w / design.rate_hz
    k = (design.k1, design.k2)
    ebar95 = [eso_steady_error(d, w) for d in d95]
    q3 = np.radians(np.linspace(-180.0, 0.0, 1801))
    x = np.zeros((q3.size, 6))
    x[:, 0] = math.pi / 2
    x[:, 2] = q3
    ue = u_eq(robot, design, x)
    inside = (np.abs(ue[:, 0]) <= design.i_max_arm_a) & (np.abs(ue[:, 1]) <= design.i_max_wheel_a)
    return {
        "radius_mu_low": [eso_radius(wT, mu_low)],
        "ebar_p95": ebar95,
        "ebar_p95_mu_low": [eso_steady_error(d95[0], w, mu_low)],
        "ebar_max": [eso_steady_error(d, w) for d in dmax],
        "layer_p95": [boundary_layer(e, ki, design.c) for e, ki in zip(ebar95, k, strict=True)],
        "alpha_min_mu_low": [eso_steady_error(d95[0], w, mu_low) / k[0]],
        "u_eq_start": list(u_eq(robot, design, start_state(math.radians(-120.0)))),
        "u_eq_inside_starts": [float(np.count_nonzero(inside))],
    }


def _holds(table: dict[str, list[str]], computed: dict[str, list[float]]) -> None:
    for key, values in computed.items():
        doc = table[key]
        assert len(doc) == len(values), key
        for dv, cv in zip(doc, values, strict=True):
            if key == "mu_max_shipped":
                assert abs(float(dv) - cv) < 0.5, (key, dv, cv)
            else:
                assert _close(dv, cv), (key, dv, cv)


def test_every_figure_of_the_stability_section_is_what_the_code_computes(table, robot, shipped):
    T = 1.0 / shipped.rate_hz
    w = shipped.eso_bandwidth_rad_s
    k = (shipped.k1, shipped.k2)
    mu_low = 0.649  # the smallest real part of the measured mu (the table's text)
    d95 = [float(v) for v in table["delta_p95"]]
    dmax = [float(v) for v in table["delta_max"]]
    computed = {
        "wT_limit": [ESO_WT_STABLE],
        "poles_w25": [_real(p) for p in eso_poles(25.0 * T)],
        "poles_shipped": [_real(p) for p in eso_poles(w * T)],
        "poles_cap": [_real(p) for p in eso_poles(0.4)],
        "mu_max_shipped": [eso_mu_max(w * T)],
        **_derived(robot, shipped, d95, dmax, mu_low),
    }
    _holds(table, computed)
    # what the text says of them: the peak rate breaks the margin of channel 1 only
    assert computed["ebar_max"][0] > k[0] and computed["ebar_max"][1] < k[1]


def test_the_four_goals_designs_figures_are_what_the_code_computes(table, robot, shipped):
    from wheelarm_control import stability

    design = load_controller_params(CONFIG_DIR / "controller_robust_corner_lf.yaml")
    # the observer's own figures (poles, limits) are the shipped design's: same w, T, k, c
    for name in ("eso_bandwidth_rad_s", "rate_hz", "k1", "k2", "c"):
        assert getattr(design, name) == getattr(shipped, name), name
    mu_low = float(table["mu_real_lf"][0])
    d95 = [float(v) for v in table["delta_p95_lf"]]
    dmax = [float(v) for v in table["delta_max_lf"]]
    computed = _derived(robot, design, d95, dmax, mu_low)
    computed["gamma"] = [stability.section4(robot, design).gamma]
    _holds(table, {f"{key}_lf": values for key, values in computed.items()})
    assert computed["ebar_max"][0] > design.k1 and computed["ebar_max"][1] < design.k2


@pytest.mark.parametrize("wT", [0.05, 0.159, 0.25, 0.4, 0.7])
@pytest.mark.parametrize("mu", [1.0, 0.649, 1.445])
def test_the_polynomial_is_the_observer_error_recursion(wT, mu):
    """The error of the law's update (e, d_hat, s_hat, prediction) on a plant whose input
    gain is mu times the model's: its transition matrix has the polynomial's poles."""
    T = 0.01
    w = wT / T

    def step(es, ed):  # one tick of robust.py's observer on ds/dt = A + mu B u + d0
        # u = -(A + d_hat + r)/B: the plant's s moves by T (d0 - mu d_hat - (mu - 1)(A + r));
        # the fixed point is d_hat = d0/mu, e_d = d0/mu - d_hat
        ed_new = ed - w * w * T * es
        es_new = es - 2.0 * wT * es + T * mu * ed_new
        return es_new, ed_new

    M = np.column_stack([step(1.0, 0.0), step(0.0, 1.0)])
    got = sorted(np.linalg.eigvals(M), key=abs)
    want = sorted(eso_poles(wT, mu), key=abs)
    np.testing.assert_allclose(np.abs(got), np.abs(want), rtol=1e-9)


def test_the_stability_limit_is_where_the_radius_crosses_one():
    assert pytest.approx(0.8284, abs=1e-4) == ESO_WT_STABLE
    assert eso_radius(ESO_WT_STABLE - 1e-3) < 1.0 < eso_radius(ESO_WT_STABLE + 1e-3)
    wT = 0.159
    assert eso_radius(wT, eso_mu_max(wT) * 0.99) < 1.0 < eso_radius(wT, eso_mu_max(wT) * 1.01)
    assert eso_radius(wT, 1e-3) < 1.0 < eso_radius(wT, -1e-3)


def test_steady_error_of_a_ramp_is_two_delta_over_mu_w():
    """Integrate the continuous error loop with d' = delta: e_d -> 2 delta / (mu w)."""
    w, delta, mu, h = 15.9, 6.5, 0.649, 1e-4
    es = ed = 0.0
    for _ in range(int(3.0 / h)):
        es, ed = es + h * (-2.0 * w * es + mu * ed), ed + h * (-w * w * es + delta)
    assert ed == pytest.approx(eso_steady_error(delta, w, mu), rel=1e-3)


def test_configure_refuses_an_unstable_observer_and_only_that(robot, shipped):
    m = robust_margins(robot, shipped)
    check_robust_design(m)  # the shipped design passes
    check_robust_design(dataclasses.replace(m, u_eq_a=(40.0, 120.0)))  # logged, not refused
    bad = dataclasses.replace(m, wT=0.9, poles=eso_poles(0.9), radius=eso_radius(0.9))
    with pytest.raises(ParamError, match=r"pole of modulus 1\.25"):
        check_robust_design(bad)


def test_configure_logs_the_margins_and_warns_of_u_eq_beyond_the_limits(robot, shipped):
    lines = margin_lines(robust_margins(robot, shipped))
    assert all(ok for ok, _ in lines)
    assert "radius 0.8930" in lines[0][1] and "(0, 133)" in lines[0][1]
    warn = margin_lines(robust_margins(robot, shipped, math.radians(-60.0)))
    assert not warn[1][0] and "BEYOND" in warn[1][1]
    values = all_defaults() | dict(
        level1_law="robust", eso_bandwidth_rad_s=15.9, reaching_i_frac=0.95
    )
    logged = [line for _, line in design_lines(build_runtime(values))]
    assert any("observer w T = 0.159" in line for line in logged)
    paper = [line for _, line in design_lines(build_runtime(all_defaults()))]
    assert not any("robust law" in line for line in paper)


def test_observer_tracks_the_lumped_error_on_the_rk4_plant(robot, shipped):
    """Not its own Euler model: RK4 of the nonlinear plant, arm drive 19 % weaker, body
    heavier and longer. d is measured from the trajectory; d_hat must remove most of it
    (measured: 24 % and 23 % of its rms left; 100 % without the observer)."""
    from wheelarm_sim.closed_loop import run
    from wheelarm_sim.lumped import LumpedRecorder, lumped_error
    from wheelarm_sim.plant import PlantOptions, initial_state

    cfg = make_config(robot, shipped)
    plant = robot.scaled({"n1": 0.9, "Kt1": 0.9, "m1": 1.1, "l1": 1.1})
    rec = LumpedRecorder()
    opts = PlantOptions(robot=plant, i_max_arm_a=4.0, i_max_wheel_a=12.0)
    run(cfg, initial_state(np.radians([-120.0])), 3.0, plant=opts, observers=[rec])
    lum = lumped_error(cfg, rec)
    sel = lum.in_smc[0].copy()
    sel[:50] = False  # after the observer's first 0.5 s
    assert np.count_nonzero(sel) > 100
    d = lum.d[0][sel]
    e = d - lum.d_hat[0][sel]
    rms_d = np.sqrt(np.mean(d**2, axis=0))
    rms_e = np.sqrt(np.mean(e**2, axis=0))
    assert np.all(rms_d > 5.0)  # a real model error, not a near-nominal plant
    assert np.all(rms_e < 0.35 * rms_d), (rms_e, rms_d)
