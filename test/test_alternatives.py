"""docs/results/ALTERNATIVES.md: the rows of the paper's law with the new estimator and of
the integral design with arm first hold the figures of their JSON files."""

from __future__ import annotations

import json
from pathlib import Path

from conftest import CONFIG_DIR, pooled_worst
from wheelarm_control.params import load_controller_params

RESULTS = Path(__file__).resolve().parents[1] / "docs/results"


def _load(name: str) -> dict:
    return json.loads((RESULTS / name).read_text(encoding="utf-8"))


def _row(prefix: str) -> str:
    text = (RESULTS / "ALTERNATIVES.md").read_text(encoding="utf-8")
    (row,) = [line for line in text.splitlines() if line.startswith(prefix)]
    return row


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def test_the_paper_estimator_row_is_the_measured_files():
    row = _row("| paper's law (11) with the new estimator")
    mean = _load("alternatives/paper_est_seed31.json")
    lo, hi = mean["ci95_wilson"]
    assert (mean["runs"], mean["seed"], mean["mismatch"]) == (1000, 31, 0.1)
    assert f"{_pct(mean['success_rate'])} ({100 * lo:.1f}–{100 * hi:.1f}" in row
    worst = _load("alternatives/worstcase_paper_est.json")
    assert worst["worst_fresh_noise"]["success"] == 0.0 and "**0 %**" in row
    corners = worst["corner_successes"]
    assert f"{sum(c == 0 for c in corners)} of {len(corners)} corners fail every draw" in row
    assert f"{sum(c < 1 for c in corners)} below 100 %" in row
    torque = _load("alternatives/torque_paper_est.json")
    assert f"{torque['successes']}/{torque['runs']}; " in row
    assert f"{torque['outcomes']['not_upright']} not upright" in row
    nominal = (RESULTS / "alternatives/paper_est_torque_nominal.txt").read_text(encoding="utf-8")
    assert "final q1 0.8849 deg, q3 -3.4393 deg, dq2 0.2198 deg/s" in nominal
    assert "0.88°, **−3.44°**, 0.22°/s" in row
    (lim,) = _load("alternatives/limits_paper_est.json")["designs"].values()
    assert f"{lim['upright']} ({_pct(lim['upright_share'])}" in row
    tuned = load_controller_params(CONFIG_DIR / "controller_paper_est.yaml")
    assert (tuned.level1_law, tuned.eso_bandwidth_rad_s, tuned.reaching_i_frac) == ("smc", 0, 0)
    assert (tuned.dq2_source, tuned.q1_filter_tau_s) == ("gyro", 0.1)


def _arm_first_columns(row: str, name: str, mean_of: str, torque_of: str) -> dict:
    """An arm-first row: inside the window its mean and torque runs are the wrapped design's
    (files ``mean_of``, ``torque_of``); the row holds those counts. Returns its limits sweep."""
    mean = _load(f"arm_first/robust_{name}_seed31.json")
    assert mean["outcomes"] == _load(mean_of)["outcomes"]
    assert f"{_pct(mean['success_rate'])}" in row and f"the same {mean['successes']} runs" in row
    torque = _load(f"arm_first/torque_robust_{name}.json")
    assert torque["outcomes"] == _load(torque_of)["outcomes"]
    assert f"({torque['successes']}/{torque['runs']}, the same outcomes" in row
    (lim,) = _load(f"arm_first/limits_robust_{name}.json")["designs"].values()
    assert lim["starts"] == 1801
    assert f"**{lim['upright']} ({_pct(lim['upright_share'])})**" in row
    return lim


def test_the_integral_arm_first_row_is_the_measured_files():
    row = _row("| robust + integral of q3, arm first")
    lim = _arm_first_columns(
        row, "i_af", "alternatives/robust_i_seed31.json",
        "alternatives/torque_controller_robust_i.json",
    )  # fmt: skip
    assert f"{lim['upright_arm_above_floor']} with the arm never under the floor" in row


def _torque_and_limit_columns(row: str, name: str) -> tuple[tuple[float, ...], dict]:
    """The row's nominal 1 N m run, its torque study and its limits sweep are the files'."""
    nominal = _load(f"alternatives/{name}_torque_nominal.json")
    angles = (nominal["final_q1_deg"], nominal["final_q3_deg"], nominal["final_dq2_deg_s"])
    assert "{:.2f}°, {:.2f}°, {:.2f}°/s".format(*angles).replace("-", "−") in row
    torque = _load(f"alternatives/torque_{name}.json")
    assert f"{100 * torque['success_rate']:.0f} % ({torque['successes']}/{torque['runs']}" in row
    (lim,) = _load(f"alternatives/limits_{name}.json")["designs"].values()
    assert f"{lim['upright']} ({_pct(lim['upright_share'])}" in row
    return angles, torque


def test_the_lambda1_row_is_the_measured_files():
    row = _row("| robust, λ1 = 5 (`controller_robust_l5.yaml`)")
    shipped = load_controller_params(CONFIG_DIR / "controller_robust.yaml")
    l5 = load_controller_params(CONFIG_DIR / "controller_robust_l5.yaml")
    assert (shipped.lambda1, l5.lambda1) == (4.0, 5.0)
    assert l5.replace(lambda1=4.0) == shipped  # nothing else changed
    mean = _load("alternatives/robust_l5_seed31.json")
    lo, hi = mean["ci95_wilson"]
    assert (mean["runs"], mean["seed"], mean["mismatch"]) == (1000, 31, 0.1)
    assert f"{_pct(mean['success_rate'])} ({100 * lo:.1f}–{100 * hi:.1f}) on seed 31" in row
    held, held_shipped = (
        _load("alternatives/robust_l5_seed41.json"),
        _load("alternatives/robust_seed41.json"),
    )
    assert held["seed"] == held_shipped["seed"] == 41
    assert held["successes"] == held_shipped["successes"]
    assert f"seed 41: {_pct(held['success_rate'])}, the same as the shipped" in row
    assert f"({held['successes']} runs each)" in row
    worst = _load("alternatives/worstcase_robust_l5/worstcase.json")
    fresh = worst["worst_fresh_noise"]
    assert fresh["factors"] == {"n1": 1.1, "Kt1": 1.1, "m1": 1.1, "l1": 1.1, "J1": 1.1, "n2": 0.9}
    assert f"{100 * fresh['success']:.0f} % at n1 = Kt1 = m1 = l1 = J1 = 1.1, n2 = 0.9" in row
    by_q3 = fresh["success_by_q3_0_deg"]
    assert [by_q3[q] for q in ("-130", "-120", "-110")] == [0.9, 1.0, 0.0]
    corners = worst["corner_successes"]
    assert f"{sum(c < 1 for c in corners)} of {len(corners)} corners below 100 %" in row
    ho, ho_shipped = (
        _load(f"alternatives/worstcase_{name}_seed43.json") for name in ("robust_l5", "robust")
    )
    assert ho["seed"] == ho_shipped["seed"] == 43
    assert ho["worst_fresh_noise"]["factors"] == fresh["factors"]
    below = sum(c < 1 for c in ho["corner_successes"])
    below_shipped = sum(c < 1 for c in ho_shipped["corner_successes"])
    assert (
        f"seed 43: {100 * ho['worst_fresh_noise']['success']:.0f} % at the same corner, "
        f"{below} of 64 corners below 100 %, where the shipped design gets "
        f"{100 * ho_shipped['worst_fresh_noise']['success']:.0f} % and {below_shipped}"
    ) in row
    _, torque = _torque_and_limit_columns(row, "robust_l5")
    assert f"{torque['outcomes']['not_upright']} not upright" in row


def test_the_wheel_angle_row_is_the_measured_files():
    row = _row("| robust + integral of q3, wheel angle weighted")
    integral = load_controller_params(CONFIG_DIR / "controller_robust_i.yaml")
    iw = load_controller_params(CONFIG_DIR / "controller_robust_iw.yaml")
    assert (integral.q_lq[1], iw.q_lq[1]) == (0.1508, 0.8)
    assert iw.replace(q_lq=integral.q_lq) == integral  # nothing else changed
    mean = _load("alternatives/robust_iw_seed31.json")
    lo, hi = mean["ci95_wilson"]
    assert (mean["runs"], mean["seed"], mean["mismatch"]) == (1000, 31, 0.1)
    assert f"{_pct(mean['success_rate'])} ({100 * lo:.1f}–{100 * hi:.1f};" in row
    moving = _load("alternatives/robust_i_seed31.json")["outcomes"]["moving"]
    assert f"{mean['outcomes']['moving']} runs still moving at 15 s, against {moving}" in row
    worst = _load("alternatives/worstcase_robust_iw.json")
    by_q3 = worst["worst_fresh_noise"]["success_by_q3_0_deg"]
    assert f"{100 * worst['worst_fresh_noise']['success']:.0f} % at the same corner" in row
    assert [by_q3[q] for q in ("-130", "-120", "-110")] == [0.0, 0.0, 0.9]
    corners = worst["corner_successes"]
    assert f"{sum(c < 1 for c in corners)} of {len(corners)} corners below 100 %" in row
    angles, torque = _torque_and_limit_columns(row, "robust_iw")
    assert max(abs(angles[0]), abs(angles[1])) < 1.0 and abs(angles[2]) < 1.0  # at rest
    assert f"{torque['outcomes']['moving']} still moving" in row
    seed61 = [_load(f"alternatives/robust_{n}_seed61.json")["success_rate"] for n in ("iw", "i")]
    notes = " ".join((RESULTS / "ALTERNATIVES.md").read_text(encoding="utf-8").split())
    assert f"at seed 61 it is {_pct(seed61[0])} against {_pct(seed61[1])}" in notes


def test_the_two_candidates_together_are_the_measured_files():
    row = _row("| robust, λ1 = 5, integral of q3, wheel angle weighted")
    iw = load_controller_params(CONFIG_DIR / "controller_robust_iw.yaml")
    both = load_controller_params(CONFIG_DIR / "controller_robust_l5_iw.yaml")
    assert both.lambda1 == 5.0 and both.replace(lambda1=4.0) == iw  # nothing else changed
    mean = _load("alternatives/robust_l5_iw_seed31.json")
    lo, hi = mean["ci95_wilson"]
    assert (mean["runs"], mean["seed"], mean["mismatch"]) == (1000, 31, 0.1)
    assert f"{_pct(mean['success_rate'])} ({100 * lo:.1f}–{100 * hi:.1f}) on seed 31" in row
    held, base = (_load(f"alternatives/robust_{n}_seed81.json") for n in ("l5_iw", "i"))
    assert held["seed"] == base["seed"] == 81 and held["successes"] == base["successes"]
    assert f"seed 81: {_pct(held['success_rate'])}, the same as" in row
    assert f"({held['successes']} runs each)" in row
    corner = {"n1": 1.1, "Kt1": 1.1, "m1": 1.1, "l1": 1.1, "J1": 1.1, "n2": 0.9}
    for name, text in (("", "{:.0f} % at n1 = Kt1"), ("_seed83", "seed 83: {:.0f} % at the same")):
        worst = _load(f"alternatives/worstcase_robust_l5_iw{name}.json")
        fresh = worst["worst_fresh_noise"]
        assert fresh["factors"] == corner
        assert text.format(100 * fresh["success"]) in row
        below = sum(c < 1 for c in worst["corner_successes"])
        assert f"{below} of 64 corners below 100 %" in row
    angles, torque = _torque_and_limit_columns(row, "robust_l5_iw")
    assert max(abs(angles[0]), abs(angles[1])) < 1.0 and abs(angles[2]) < 1.0  # at rest
    assert f"{torque['outcomes']['moving']} still moving" in row


def test_the_combined_arm_first_row_is_the_measured_files():
    row = _row("| robust + arm first, λ1 = 5, integral of q3, wheel angle weighted")
    both, af, design = (
        load_controller_params(CONFIG_DIR / f"controller_robust_{name}.yaml").to_mapping()
        for name in ("l5_iw", "af", "l5_iw_af")
    )
    window = {k for k in design if k.startswith("arm_first_")}
    assert {k for k in design if design[k] != both[k]} == window  # nothing else changed
    assert all(design[k] == af[k] for k in window)
    lim = _arm_first_columns(
        row, "l5_iw_af", "alternatives/robust_l5_iw_seed31.json",
        "alternatives/torque_robust_l5_iw.json",
    )  # fmt: skip
    assert lim["clipped_starts"] == 0 and "the most of any design" in row
    others = [
        _load(f"arm_first/{name}.json")["designs"].values()
        for name in ("limits", "limits_robust_i_af")
    ]
    assert all(lim["upright"] > d["upright"] for ds in others for d in ds)
    assert f"{lim['upright_arm_above_floor']} with the arm never under the floor" in row
    spans = [f"{r['from_deg']:g}…{r['to_deg']:g}°".replace("-", "−") for r in lim["failure_ranges"]]
    assert f"fails {spans[0]} and {spans[1]}" in row


def test_the_worst_corner_rows_are_the_measured_files():
    row = _row("| robust, λ1 = 5.5, λ2 = 2.5")
    base, design = (
        load_controller_params(CONFIG_DIR / f"controller_robust_{name}.yaml").to_mapping()
        for name in ("l5_iw", "corner")
    )
    changed = {k for k in design if design[k] != base[k]}
    assert changed == {"lambda1", "lambda2", "p_diag", "p_rotation_rad"}, changed
    assert (design["lambda1"], design["lambda2"]) == (5.5, 2.5)
    means = {n: _load(f"alternatives/robust_corner_seed{n}.json") for n in (31, 41, 81)}
    lo, hi = means[31]["ci95_wilson"]
    assert f"{_pct(means[31]['success_rate'])} ({100 * lo:.1f}–{100 * hi:.1f}) on seed 31" in row
    assert f"{_pct(means[41]['success_rate'])} at seed 41" in row
    assert f"{_pct(means[81]['success_rate'])} at seed 81" in row
    for m in means.values():
        assert m["runs"] == 1000 and m["successes"] + m["outcomes"]["moving"] == 1000
    worst = {
        n: _load(f"alternatives/worstcase_robust_corner{n}.json")
        for n in ("", "_seed43", "_seed83")
    }
    fresh = worst[""]["worst_fresh_noise"]
    assert fresh["factors"] == {"n1": 1.1, "Kt1": 1.1, "m1": 1.1, "l1": 1.1, "J1": 0.9, "n2": 0.9}
    assert f"**{100 * fresh['success']:.0f} %** at n1 = Kt1 = m1 = l1 = 1.1, J1 = n2 = 0.9" in row
    for name, w in worst.items():
        corners = w["corner_successes"]
        lowest = min(min(corners), w["worst_fresh_noise"]["success"])
        assert lowest >= 0.9, name  # the goal of issue 24, held out too
        assert f"{sum(c < 1 for c in corners)} of 64 corners below 100 %" in row
    assert f"seed 83: {100 * worst['_seed83']['worst_fresh_noise']['success']:.0f} %" in row
    angles, torque = _torque_and_limit_columns(row, "robust_corner")
    assert max(abs(angles[0]), abs(angles[1])) < 1.0 and abs(angles[2]) < 1.0  # at rest
    assert f"{torque['outcomes']['moving']} still moving" in row
    af = _row("| robust + arm first, λ1 = 5.5, λ2 = 2.5")
    _arm_first_columns(
        af, "corner_af", "alternatives/robust_corner_seed31.json",
        "alternatives/torque_robust_corner.json",
    )  # fmt: skip


def test_the_worst_corner_design_holds_assumption_1_and_p_is_analysis_only(robot):
    from wheelarm_control import stability

    design = load_controller_params(CONFIG_DIR / "controller_robust_corner.yaml")
    shipped_p = design.replace(p_diag=(40.0, 1.0), p_rotation_rad=0.031415926535897934)
    assert not stability.assumption1_holds(stability.section4(robot, shipped_p))
    sec = stability.section4(robot, design)
    assert stability.assumption1_holds(sec) and round(sec.gamma, 1) == 44.9


def test_the_four_goals_rows_are_the_measured_files():
    row = _row("| robust, LQR velocity low-pass")
    base, design = (
        load_controller_params(CONFIG_DIR / f"controller_robust_{name}.yaml").to_mapping()
        for name in ("corner", "corner_lf")
    )
    assert {k for k in design if design[k] != base[k]} == {"lqr_velocity_filter_tau_s"}
    assert design["lqr_velocity_filter_tau_s"] == 0.1
    means = {n: _load(f"alternatives/robust_corner_lf_seed{n}.json") for n in (31, 41, 61, 81)}
    for n, m in means.items():
        assert (m["runs"], m["seed"], m["mismatch"]) == (1000, n, 0.1)
    lo, hi = means[31]["ci95_wilson"]
    ci = f"({100 * lo:.1f}–{100 * hi:.1f})"
    assert f"**{_pct(means[31]['success_rate'])}** {ci} on seed 31" in row
    for n in (41, 81):
        assert f"**{_pct(means[n]['success_rate'])}** at seed {n}" in row
    assert f"seed 61: {_pct(means[61]['success_rate'])}" in row
    # issue 24's goal, on the seeds the choice did not see
    assert min(means[n]["success_rate"] for n in (31, 41, 81)) >= 0.98
    corner = {n: _load(f"alternatives/robust_corner_seed{n}.json") for n in (31, 41, 81)}
    assert all(means[n]["successes"] > corner[n]["successes"] for n in corner)
    for m in (*means.values(), *corner.values()):  # the misses: wheels still moving at 15 s
        assert m["outcomes"]["moving"] >= m["runs"] - m["successes"] - 1
    true_state = _load("alternatives/robust_corner_seed31_true_state.json")
    assert true_state["sensors"] is None and true_state["successes"] == 1000
    worst = {
        n: _load(f"alternatives/worstcase_robust_corner_lf{n}.json")
        for n in ("", "_seed43", "_seed83")
    }
    for name, w in worst.items():
        won, n_all = pooled_worst(w)
        assert won >= 0.9 * n_all, name  # the goal of issue 24, held out too
        assert f"{won} of its {n_all} draws" in row, name
        assert f"{sum(c < 1 for c in w['corner_successes'])} of 64 corners below 100 %" in row
    fresh = worst[""]["worst_fresh_noise"]
    assert f"**{100 * fresh['success']:.0f} %** on fresh noise" in row
    more = _load("alternatives/worstcase_robust_corner_lf_seed43_n40.json")  # --n-final 40
    assert more["worst"]["factors"] == worst["_seed43"]["worst"]["factors"]
    n_more = 40 * len(more["q3_0_deg"])
    won = round(more["worst_fresh_noise"]["success"] * n_more)
    assert won >= 0.9 * n_more and f"with 40 fresh draws per start, {won} of {n_more}" in row
    angles, torque = _torque_and_limit_columns(row, "robust_corner_lf")
    assert max(abs(angles[0]), abs(angles[1])) < 1.0 and abs(angles[2]) < 1.0  # at rest
    assert f"{torque['outcomes']['moving']} still moving" in row
    af = _row("| robust + arm first, LQR velocity low-pass")
    lim = _arm_first_columns(
        af, "corner_lf_af", "alternatives/robust_corner_lf_seed31.json",
        "alternatives/torque_robust_corner_lf.json",
    )  # fmt: skip
    assert lim["upright_share"] >= 0.75 and lim["clipped_starts"] == 0
