"""``wheelarm tune``: the optimiser on problems with a known optimum, the search-space
parser and its one-line errors, the Monte Carlo objective's terms, and a tiny run of
the command end to end (reproducible, loadable, only the searched names changed)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import CONFIG_DIR
from wheelarm_control.errors import WheelarmError
from wheelarm_control.outcome import Outcome
from wheelarm_control.params import ControllerParams, load_controller_params
from wheelarm_tools import cli
from wheelarm_tools.optimise import minimise
from wheelarm_tools.robustness import ChunkResult
from wheelarm_tools.tune import ObjectiveWeights, TuneSettings, estimate_wall_s, objective_terms
from wheelarm_tools.tune_space import (
    DEFAULT_SPACE,
    Dimension,
    build_space,
    changed_values,
    controller_at,
    parse_param_option,
    start_point,
)

CONFIG_ARGS = [
    "--robot",
    str(CONFIG_DIR / "robot.yaml"),
    "--controller",
    str(CONFIG_DIR / "controller.yaml"),
]
#: A tiny tuning run: two parameters, 3 x 5 designs x 8 runs of 1 s, 16 held out.
TINY = [
    "tune",
    *CONFIG_ARGS,
    "--n", "8", "--iterations", "2", "--popsize", "5", "--n-final", "16",
    "--duration", "1", "--workers", "1",
    "--only-params", "--param", "lambda1=2:8", "--param", "q_lq[1]=1:20:log",
]  # fmt: skip


# -- the optimiser ------------------------------------------------------------------------


def quadratic(points: np.ndarray) -> np.ndarray:
    return (points[:, 0] - 0.3) ** 2 + 10.0 * (points[:, 1] + 1.2) ** 2


def test_minimise_finds_the_optimum_of_a_quadratic():
    res = minimise(quadratic, [(-2, 2), (-3, 3)], x0=[1.5, 2.0], iterations=40, popsize=10)
    assert res.x == pytest.approx([0.3, -1.2], abs=1e-3)
    assert res.objective < 1e-5
    assert len(res.history) == 41  # the initial population and 40 generations
    assert res.evaluations == 41 * 10
    best = [h.best_objective for h in res.history]
    assert best == sorted(best, reverse=True)  # the best so far never gets worse


def test_minimise_on_a_rugged_objective_is_near_the_optimum_and_reproducible():
    # a quadratic bowl under a fixed ripple: many local minima, as the step-like
    # Monte Carlo objective has; common random numbers make it deterministic
    def rugged(p: np.ndarray) -> np.ndarray:
        return quadratic(p) + 0.02 * np.sin(40 * p[:, 0]) * np.sin(40 * p[:, 1]) + 0.02

    kw = {"x0": [1.5, 2.0], "iterations": 30, "popsize": 12, "seed": 7}
    a = minimise(rugged, [(-2, 2), (-3, 3)], **kw)
    b = minimise(rugged, [(-2, 2), (-3, 3)], **kw)
    assert np.array_equal(a.x, b.x) and a.objective == b.objective
    assert a.x == pytest.approx([0.3, -1.2], abs=0.1)
    assert a.objective <= float(rugged(np.array([[1.5, 2.0]]))[0])


def test_minimise_never_returns_worse_than_the_start():
    # a start at the optimum is a member of the first population, and is kept
    res = minimise(quadratic, [(-2, 2), (-3, 3)], x0=[0.3, -1.2], iterations=2, popsize=5)
    assert res.objective == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    "kw", [{"popsize": 4}, {"iterations": 0}, {"bounds": [(1.0, 1.0)]}, {"bounds": []}]
)
def test_minimise_refuses_a_bad_budget_or_box(kw):
    bounds = kw.pop("bounds", [(-1.0, 1.0)])
    with pytest.raises(ValueError):
        minimise(quadratic, bounds, **kw)


# -- the search space ---------------------------------------------------------------------


def test_the_default_space_is_the_documented_one():
    labels = [d.label for d in DEFAULT_SPACE]
    assert labels[:9] == [
        "lambda1", "lambda2", "lambda3", "k1", "k2", "c",
        "switch_theta_g_deg", "switch_q3_deg", "switch_dq2_deg_s",
    ]  # fmt: skip
    assert labels[9:] == [f"q_lq[{i}]" for i in range(6)] + ["r_lq[0]", "r_lq[1]"]
    assert all(d.log for d in DEFAULT_SPACE[9:]) and not any(d.log for d in DEFAULT_SPACE[:9])
    lam2 = DEFAULT_SPACE[1]
    assert lam2.lo >= 2.0  # Proposition 1
    for d in DEFAULT_SPACE:  # every default bound is accepted by the parser too
        assert parse_param_option(f"{d.label}={d.lo}:{d.hi}{':log' if d.log else ''}") == d


def test_parse_param_option():
    assert parse_param_option("lambda1=1:5") == Dimension("lambda1", None, 1.0, 5.0)
    assert parse_param_option("q_lq[2]=0.1:10:log") == Dimension("q_lq", 2, 0.1, 10.0, True)
    assert parse_param_option("p_rotation_rad=-0.1:0.1:lin").log is False
    # a schema parameter outside the default space can be searched too
    assert parse_param_option("velocity_filter_tau_s=0:0.05").name == "velocity_filter_tau_s"


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("lambda1", "expected NAME=LO:HI"),
        ("lambda1=1-5", "expected NAME=LO:HI"),
        ("lambda1=a:5", "'a' is not a number"),
        ("lambda1=1:inf", "not a finite number"),
        ("no_such=1:2", "no_such is not a controller parameter"),
        ("switch_enabled=0:1", "switch_enabled is a bool, not a number"),
        ("q_lq=1:2", "is a list of 6; name an element"),
        ("lambda1[0]=1:2", "lambda1 is not a list"),
        ("r_lq[2]=1:2", "r_lq has 2 elements (0..1)"),
        ("lambda1=5:1", "need LO < HI"),
        ("lambda2=1:5", "must be >= 2 (Proposition 1)"),
        ("k1=0:5", "must be > 0"),
        ("lambda1=1:2000", "must be <= 1000"),
        ("c=0:5:log", "a log scale needs LO > 0"),
        ("i_max_wheel_a=5:20", "hardware, not a design parameter"),
    ],
)
def test_a_bad_param_option_is_one_line_naming_it(text, why):
    with pytest.raises(WheelarmError) as err:
        parse_param_option(text)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"--param {text}: "), msg
    assert why in msg, msg


def test_build_space_adds_and_replaces():
    space = build_space(["lambda1=1:3", "velocity_filter_tau_s=0:0.05"])
    assert len(space) == len(DEFAULT_SPACE) + 1
    assert next(d for d in space if d.label == "lambda1").hi == 3.0
    only = build_space(["k2=1:4"], defaults=False)
    assert [d.label for d in only] == ["k2"]
    with pytest.raises(WheelarmError, match="nothing to search"):
        build_space([], defaults=False)


def test_a_point_sets_only_the_searched_values_rounded():
    start = ControllerParams.defaults()
    space = build_space(["lambda1=1:8", "q_lq[1]=1:20:log"], defaults=False)
    x0 = start_point(start, space)
    assert x0 == pytest.approx([4.0, math.log(8.0)])
    x = [3.14159265, math.log(2.718281828)]
    changes = changed_values(start, space, x)
    assert changes == {"lambda1": 3.142, "q_lq": [5.0, 2.718, 3.0, 5.0, 1.0, 1.0]}
    tuned = controller_at(start, space, x).to_mapping()
    differs = {k for k, v in start.to_mapping().items() if tuned[k] != v}
    assert differs == {"lambda1", "q_lq"}
    # a start outside the bounds is clipped into them
    assert start_point(start, build_space(["lambda1=5:8"], defaults=False)) == [5.0]


# -- the objective ------------------------------------------------------------------------


def test_objective_terms_weigh_success_travel_and_current():
    ctrl = ControllerParams.defaults()  # limits 4 A arm, 12 A wheel
    n = 4
    runs = ChunkResult(
        index=np.arange(n),
        factors=np.ones((n, 1)),
        q3_0_rad=np.zeros(n),
        outcome=np.array([Outcome.SUCCESS, Outcome.SUCCESS, Outcome.FAULT, Outcome.NONFINITE]),
        score=np.zeros(n),
        final_x=np.zeros((n, 6)),
        peak_u_a=np.array([[2.0, 6.0], [4.0, 3.0], [1.0, 12.0], [np.nan, np.nan]]),
        clipped_ticks=np.zeros(n, dtype=np.int64),
        max_abs_q2_rad=np.array([2 * math.pi, math.pi, 100.0, np.nan]),
        switch_time_s=np.zeros(n),
    )
    t = objective_terms(runs, ctrl)
    w = ObjectiveWeights()
    assert t.success_rate == 0.5
    assert t.travel_rev == pytest.approx((1.0 + 0.5 + 4.0 + 4.0) / 4)  # capped at 4 rev
    assert t.current_fraction == pytest.approx((0.5 + 1.0 + 1.0 + 1.0) / 4)
    assert t.objective == pytest.approx(0.5 + 0.005 * t.travel_rev + 0.01 * 0.875)
    assert w.w_travel_per_rev * w.travel_cap_rev + w.w_current < 0.05  # secondary terms stay small
    other = objective_terms(runs, ctrl, ObjectiveWeights(w_travel_per_rev=0.0, travel_cap_rev=1.0))
    assert other.travel_rev == pytest.approx((1.0 + 0.5 + 1.0 + 1.0) / 4)  # capped at 1 rev
    assert other.objective == pytest.approx(0.5 + 0.01 * 0.875)


def test_the_wall_time_estimate_grows_with_the_budget():
    small = estimate_wall_s(TuneSettings(), 2)
    assert 300 < small < 900  # the documented default: under 15 minutes on 2 cores
    assert estimate_wall_s(TuneSettings(iterations=40), 2) > 1.8 * small - 60
    assert estimate_wall_s(TuneSettings(duration_s=1.0), 2) < small / 10


def test_the_nominal_travel_bound_refuses_designs_that_travel_further(cfg, robot, ctrl):
    """--max-nominal-wheel-deg: the paper design's nominal run is the README's 212.8 deg."""
    from wheelarm_tools.tune import MonteCarloObjective, nominal_wheel_deg

    assert nominal_wheel_deg(cfg) == pytest.approx(212.8, abs=0.05)
    space = build_space(["k1=1:10"], defaults=False)
    point = [ctrl.k1]

    def objective(bound):
        settings = TuneSettings(max_nominal_wheel_deg=bound)
        return MonteCarloObjective(robot, ctrl, space, settings, runner=None)

    assert objective(None).design(point) == ctrl
    assert objective(213.0).design(point) == ctrl
    assert objective(212.0).design(point) is None  # refused: scored as invalid


# -- the command --------------------------------------------------------------------------


def run_tiny(out: Path, capsys, *extra: str) -> tuple[str, str]:
    assert cli.main([*TINY, "--out", str(out), *extra]) == 0
    cap = capsys.readouterr()
    return cap.out, cap.err


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> tuple[Path, str, str]:
    """One tiny tuning run for the tests that read it: (its --out, stdout, stderr)."""
    import contextlib
    import io

    out, stdout, stderr = tmp_path_factory.mktemp("tiny") / "a", io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        assert cli.main([*TINY, "--out", str(out)]) == 0, stderr.getvalue()
    return out, stdout.getvalue(), stderr.getvalue()


def test_tiny_tuning_run_is_reproducible_loadable_and_changes_only_the_searched(
    tiny_run, tmp_path, capsys
):
    a_dir, out, err = tiny_run
    assert "start: " in out and "tuned: " in out
    lines = [ln for ln in err.splitlines() if ln.startswith("tune: iteration")]
    assert [ln.split()[2] for ln in lines] == ["0/2", "1/2", "2/2"]
    assert all("best objective" in ln and "success" in ln and "elapsed" in ln for ln in lines)
    run_tiny(tmp_path / "b", capsys)
    a = (a_dir / "controller_tuned.yaml").read_text()
    assert a == (tmp_path / "b" / "controller_tuned.yaml").read_text()
    assert a.count("/**:") == 1 and "ros__parameters:" in a

    start = load_controller_params(CONFIG_DIR / "controller.yaml").to_mapping()
    tuned = load_controller_params(a_dir / "controller_tuned.yaml").to_mapping()
    differs = {k for k, v in start.items() if tuned[k] != pytest.approx(v)}
    assert differs <= {"lambda1", "q_lq"}
    assert [tuned["q_lq"][i] for i in (0, 2, 3, 4, 5)] == [
        start["q_lq"][i] for i in (0, 2, 3, 4, 5)
    ]
    assert 2.0 <= tuned["lambda1"] <= 8.0 and 1.0 <= tuned["q_lq"][1] <= 20.0

    report = json.loads((a_dir / "tune.json").read_text())
    assert [r["iteration"] for r in report["iterations"]] == [0, 1, 2]
    assert report["settings"]["seed"] != report["final"]["holdout_seed"]
    weights = {k: v for k, v in report["objective"].items() if k != "formula"}
    assert weights == {"w_travel_per_rev": 0.005, "travel_cap_rev": 4.0, "w_current": 0.01}
    for design in ("start", "tuned"):
        fin = report["final"][design]
        assert fin["runs"] == 16 and len(fin["ci95_wilson"]) == 2
    assert (a_dir / "tune.png").stat().st_size > 10_000
    assert "| tuned |" in (a_dir / "tune.md").read_text()

    # the tuned file is a controller file for the other commands too
    tuned_file = str(a_dir / "controller_tuned.yaml")
    argv = ["stability", "--robot", CONFIG_ARGS[1], "--controller", tuned_file, "--json"]
    assert cli.main(argv) == 0
    assert "proposition1_margin" in json.loads(capsys.readouterr().out)


def tool(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path), PYTHONUNBUFFERED="1")
    env.pop("WHEELARM_DEBUG", None)
    cmd = [sys.executable, "-m", "wheelarm_tools.cli", *args]
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, timeout=120)


USER_ERRORS = {
    "bad-param": (["--param", "lambda2=1:5"], "--param lambda2=1:5: bound 1 outside"),
    "equal-seeds": (["--seed", "3", "--holdout-seed", "3"], "must differ from --seed"),
    "existing-out": ([], "exists already (--force replaces it)"),
    "popsize": (["--popsize", "3"], "--popsize 3: must be >= 5"),
    "absurd-budget": (["--iterations", "100000000"], "h on 1 worker(s), more than 24 h"),
    "no-out": (["--no-out"], "--out DIR: needed"),
}


def snapshot(d: Path) -> list[tuple[str, bytes | None]]:
    return sorted(
        (str(p.relative_to(d)), p.read_bytes() if p.is_file() else None) for p in d.rglob("*")
    )


def error_case(case: str, d: Path) -> list[str]:
    """Make the case's directory; return the command's arguments (run in d)."""
    extra, _ = USER_ERRORS[case]
    if case == "existing-out":
        (d / "out").mkdir()
        (d / "out" / "tune.json").write_text("{}\n")
    if "--no-out" in extra:
        return [*TINY, *(a for a in extra if a != "--no-out")]
    return [*TINY, *extra, "--out", str(d / "out")]


@pytest.mark.parametrize("case", list(USER_ERRORS))
def test_a_user_error_is_one_line_nonzero_and_leaves_nothing(case, tmp_path, capsys):
    args = error_case(case, tmp_path)
    before = snapshot(tmp_path)
    code = cli.main(args)
    cap = capsys.readouterr()
    assert code == 1, cap.err
    assert len(cap.err.splitlines()) == 1 and "Traceback" not in cap.err, cap.err
    assert cap.err.startswith("wheelarm tune: error: "), cap.err
    assert USER_ERRORS[case][1] in cap.err, cap.err
    assert cap.out == ""
    assert snapshot(tmp_path) == before  # nothing made, removed or changed


def test_a_user_error_as_a_process_is_one_line_and_no_traceback(tmp_path):
    args = error_case("existing-out", tmp_path)
    before = snapshot(tmp_path)
    proc = tool(args, tmp_path)
    err = proc.stderr.decode(errors="replace")
    assert proc.returncode == 1 and proc.stdout == b"", err
    assert err.splitlines() == [
        f"wheelarm tune: error: {tmp_path / 'out' / 'tune.json'}: exists already "
        "(--force replaces it)"
    ], err
    assert snapshot(tmp_path) == before


def test_every_argument_error_is_reported_at_once(tmp_path, capsys):
    """Four bad arguments: one line that names all four, exit 1, nothing run or made."""
    before = snapshot(tmp_path)
    args = [*TINY, "--n", "0", "--popsize", "3", "--param", "lambda2=1:5", "--seed", "0"]
    assert cli.main(args) == 1
    cap = capsys.readouterr()
    assert cap.out == "" and len(cap.err.splitlines()) == 1, cap.err
    line = cap.err
    assert line.startswith("wheelarm tune: error: 5 problems: "), line
    for why in (
        "--n 0: must be >= 1",
        "--popsize 3: must be >= 5",
        "--param lambda2=1:5: bound 1 outside",
        "--holdout-seed 0: must differ from --seed",
        "--out DIR: needed",
    ):
        assert why in line, line
    assert snapshot(tmp_path) == before


def test_an_existing_output_is_listed_with_the_other_argument_errors(tmp_path, capsys):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "tune.json").write_text("{}\n")
    assert cli.main([*TINY, "--iterations", "0", "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert "2 problems: --iterations 0: must be >= 1; " in err, err
    assert "tune.json: exists already" in err, err


#: A search that can only make the design worse: k1 (the first reaching gain, 2 in the
#: paper's design) confined to [0.001, 0.002], where the reaching phase is far too slow
#: to stand up by the deadline: 1 of the 24 held-out runs against 6 for the start
#: (deadline 5 s: 7 at 8 s, for half again the time).
WORSE = [
    "tune",
    *CONFIG_ARGS,
    "--n", "2", "--iterations", "1", "--popsize", "5", "--n-final", "24",
    "--duration", "5", "--workers", "1",
    "--only-params", "--param", "k1=0.001:0.002",
]  # fmt: skip


@pytest.mark.slow  # a tuning run with 5 s deadlines
def test_a_worse_tuned_design_is_said_in_one_line_and_not_written(tmp_path, capsys, monkeypatch):
    from wheelarm_tools import tune

    searched = []  # the first search's result, which the --keep-worse run below reuses
    run_tune = tune.run_tune

    def search_once(*args, **kwargs):
        if not searched:
            searched.append(run_tune(*args, **kwargs))
        return searched[0]

    monkeypatch.setattr(tune, "run_tune", search_once)
    out = tmp_path / "out"
    code = cli.main([*WORSE, "--out", str(out)])
    cap = capsys.readouterr()
    assert code == 3, cap.err
    worse = [ln for ln in cap.err.splitlines() if "WORSE" in ln]
    assert len(worse) == 1, cap.err
    assert worse[0].startswith("wheelarm tune: WORSE: the tuned design succeeds in "), worse
    assert "controller_tuned.yaml not written (--keep-worse writes it)" in worse[0]
    assert sorted(p.name for p in out.iterdir()) == ["tune.json", "tune.md", "tune.png"]
    report = json.loads((out / "tune.json").read_text())
    fin = report["final"]
    assert fin["worse_than_start"] is True and report["params_file_written"] is False
    # the start stands up in about a third of the runs, the confined design in hardly any
    assert fin["start"]["successes"] >= fin["tuned"]["successes"] + 3, fin
    assert "Worse than the start" in (out / "tune.md").read_text()
    assert "start: " in cap.out and "tuned: " in cap.out  # the figures are still printed

    # the same search with --keep-worse (its result reused: the search is deterministic,
    # test_tiny_tuning_run_is_reproducible...; what differs is the writing and the exit)
    code = cli.main([*WORSE, "--out", str(out), "--force", "--keep-worse", "--json"])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    assert "controller_tuned.yaml written all the same (--keep-worse)" in cap.err
    assert json.loads(cap.out)["params_file_written"] is True
    tuned = load_controller_params(out / "controller_tuned.yaml")
    assert 0.001 <= tuned.k1 <= 0.002


def test_a_tuned_design_not_worse_exits_0_and_writes_its_file(tiny_run):
    # the tiny run's deadline of 1 s: no design stands up, so start and tuned are equal
    out_dir, _, err = tiny_run
    assert "WORSE" not in err
    assert json.loads((out_dir / "tune.json").read_text())["final"]["worse_than_start"] is False
    assert (out_dir / "controller_tuned.yaml").is_file()


def test_the_help_says_what_n_final_and_keep_worse_do(capsys):
    assert cli.main(["tune", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--keep-worse" in text and "exit 3" in text
    assert "the tuned design (1000); these 2 x N runs come after the search" in text
    assert "smallest useful search" in text


@pytest.mark.parametrize(
    "rates",
    [[0.0, 0.0, 0.0], [100.0, 100.0], [94.5, 95.5, 99.0], [12.0, 60.0, 44.6], [50.0]],
)
def test_the_success_axis_of_tune_png_is_a_sensible_percent_range(rates):
    from wheelarm_tools.plots import rate_limits

    lo, hi = rate_limits(rates)
    assert lo >= -2.0 and hi <= 102.0  # percent, never the +/- 0.04 of a flat line
    assert hi - lo >= 10.0 - 1e-9  # at least ten percentage points
    assert lo < min(rates) and max(rates) < hi  # every point inside, none on the edge
    assert lo > min(rates) - 10.0  # a search from 95 % to 99 % is not flattened into 0...100


def _fake_result(start_ok: int, tuned_ok: int, start_objective: float):
    from types import SimpleNamespace

    from wheelarm_tools.tune import TuneResult

    def study(k):
        return SimpleNamespace(n_success=k, spec=SimpleNamespace(n_runs=1000))

    r = SimpleNamespace(
        settings=TuneSettings(n=1, iterations=1, popsize=5),
        final_start=study(start_ok),
        final_tuned=study(tuned_ok),
        start_terms=SimpleNamespace(objective=start_objective),
    )
    r.worse_than_start = TuneResult.worse_than_start.fget(r)
    r.start_refused = TuneResult.start_refused.fget(r)
    return r


def test_worse_means_fewer_held_out_successes_and_a_refused_start_is_no_fallback():
    from wheelarm_tools.cli_tune import worse_line
    from wheelarm_tools.tune import INVALID_OBJECTIVE

    user = _fake_result(446, 184, 0.6)  # the new user's run: 44.6 % -> 18.4 %
    assert user.worse_than_start and not user.start_refused
    line = worse_line(user, params_written=False, kept_old=True)
    assert line.startswith(
        "wheelarm tune: WORSE: the tuned design succeeds in 18.4 % of the held-out runs "
        "(seed 0, N = 1000), the start in 44.6 %; controller_tuned.yaml not written"
    ), line
    assert "the one already in --out is left as it was" in line and "(--n 1)" in line
    assert not _fake_result(446, 446, 0.6).worse_than_start  # equal is not worse
    # stage 2 of the robust design: its start breaks --max-nominal-wheel-deg
    stage2 = _fake_result(975, 974, INVALID_OBJECTIVE)
    assert stage2.worse_than_start and stage2.start_refused
    note = worse_line(stage2, params_written=True, kept_old=False)
    assert note.startswith("wheelarm tune: note: ") and "is written" in note, note


def test_the_committed_tune_figures_draw_from_their_json(tmp_path):
    from conftest import REPO_ROOT
    from wheelarm_tools.plots import plot_tune

    for stage in ("stage1", "stage2"):
        summary = json.loads(
            (REPO_ROOT / "docs" / "results" / "tune" / f"{stage}.json").read_text()
        )
        assert plot_tune(summary, tmp_path / f"{stage}.png").stat().st_size > 10_000
