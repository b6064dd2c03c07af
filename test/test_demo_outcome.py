"""The main job tells the truth: its verdict line and exit code, partial parameter files,
and the ROS domain from the environment.

The end-to-end run (controller, simulator, recorder as processes, lockstep) with the
mismatched simulator: the paper's design falls, and the demo says so and exits non-zero.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from wheelarm_control.errors import ParamError
from wheelarm_control.metrics import EXIT_CODES
from wheelarm_tools import demo

DEMO = Path(sys.prefix) / "lib" / "wheelarm_tools" / "demo"


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


# ---------------------------------------------------------------- partial parameter files


def test_a_partial_controller_file_goes_on_top_of_the_shipped_one(tmp_path):
    from wheelarm_control.share import config_file

    partial = write(
        tmp_path / "c.yaml", "/**:\n  ros__parameters:\n    k1: 3.0\n    c: 2.0\n    lambda1: 5.0\n"
    )
    merged = demo.merged_params(config_file("controller.yaml", "wheelarm_control"), partial)
    params = merged["/**"]["ros__parameters"]
    assert (params["k1"], params["c"], params["lambda1"]) == (3.0, 2.0, 5.0)
    assert params["lambda2"] == 2.0 and params["q_lq"] == [5.0, 8.0, 3.0, 5.0, 1.0, 1.0]
    sources = {"controller.yaml": partial}
    demo.check_param_files(sources, {"controller.yaml": merged})  # complete: accepted


def test_a_partial_simulator_file_merges_plant_scale_key_by_key(tmp_path):
    from wheelarm_control.share import config_file

    partial = write(
        tmp_path / "s.yaml",
        "simulator:\n  ros__parameters:\n    plant_scale:\n      m1: 1.2\n    seed: 7\n",
    )
    merged = demo.merged_params(config_file("simulator.yaml", "wheelarm_sim"), partial)
    params = merged["/**"]["ros__parameters"]
    assert params["plant_scale"]["m1"] == 1.2 and params["plant_scale"]["Kt1"] == 1.0
    assert params["seed"] == 7 and params["physics_rate_hz"] == 1000.0


def test_run_demo_takes_a_three_key_params_file(tmp_path, monkeypatch):
    """Before: '28 missing keys'. Now the run gets the shipped file with the three on top."""
    got = {}

    def fake_run(run, sources, duration_s, domain_id, timeout_s, merged=None, *_rest):
        got.update(merged or {})
        return {"run_dir": str(run)}

    monkeypatch.setattr(demo, "_run", fake_run)
    partial = write(
        tmp_path / "c.yaml", "/**:\n  ros__parameters:\n    k1: 3.0\n    k2: 3.0\n    c: 2.0\n"
    )
    demo.run_demo(1.0, tmp_path / "runs", 150, files={"controller.yaml": partial})
    assert got["controller.yaml"]["/**"]["ros__parameters"]["k2"] == 3.0


def test_a_partial_file_with_a_bad_value_is_refused_naming_it(tmp_path):
    partial = write(tmp_path / "c.yaml", "/**:\n  ros__parameters:\n    lambda2: 1.0\n")
    with pytest.raises(ParamError, match="lambda2"):
        demo.run_demo(1.0, tmp_path / "runs", 150, files={"controller.yaml": partial})


def test_the_run_writes_the_merged_file_into_params(tmp_path, monkeypatch):
    """params/controller.yaml of the run is complete, with the override, as the node gets it."""
    from wheelarm_bag.errors import BagError
    from wheelarm_control.params import load_controller_params

    def no_executable(package, name):
        raise BagError("stop before the first process")

    monkeypatch.setattr(demo, "executable", no_executable)
    partial = write(tmp_path / "c.yaml", "/**:\n  ros__parameters:\n    k1: 3.5\n")
    sources = {name: demo.config_file(name, None) for name in demo.PARAM_FILES}
    merged = {"controller.yaml": demo.merged_params(sources["controller.yaml"], partial)}
    run = tmp_path / "run"
    run.mkdir()
    with pytest.raises(BagError, match="stop before"):
        demo._run(run, sources, 1.0, 150, 1.0, merged)
    written = load_controller_params(run / "params" / "controller.yaml")
    assert written.k1 == 3.5 and written.lambda1 == 4.0


# ---------------------------------------------------------------- the ROS domain


def test_the_domain_comes_from_ros_domain_id_unless_given():
    assert demo.domain_id_of(None, {"ROS_DOMAIN_ID": "42"}) == 42
    assert demo.domain_id_of(7, {"ROS_DOMAIN_ID": "42"}) == 7  # --domain-id wins
    own = demo.domain_id_of(None, {})
    assert 100 <= own < 200
    assert demo.domain_id_of(None, {"ROS_DOMAIN_ID": " "}) == own  # set but empty: unset
    with pytest.raises(ParamError, match="ROS_DOMAIN_ID"):
        demo.domain_id_of(None, {"ROS_DOMAIN_ID": "abc"})
    with pytest.raises(ParamError, match=r"ROS_DOMAIN_ID=500: must be in \[0, 232\]"):
        demo.domain_id_of(None, {"ROS_DOMAIN_ID": "500"})


def test_the_main_job_runs_on_ros_domain_id(tmp_path, monkeypatch):
    seen = {}

    def fake_run_demo(duration_s, runs_dir, domain_id, *args):
        seen["domain"] = domain_id
        raise ParamError("stop here")

    monkeypatch.setattr(demo, "run_demo", fake_run_demo)
    monkeypatch.setenv("ROS_DOMAIN_ID", "37")
    assert demo.main(["--runs-dir", str(tmp_path)]) == 1
    assert seen["domain"] == 37


# ---------------------------------------------------------------- end to end


@pytest.mark.slow  # a whole main-job run
def test_the_paper_design_on_the_mismatched_plant_says_fault_and_fell_exits_non_zero(tmp_path):
    """The arm swings past its encoder's plausible range (a FAULT at 0.80 s), then the body
    falls back to the floor; before, the demo exited 0 and said "faults: 1"."""
    from conftest import next_domain_id
    from wheelarm_control.share import config_file

    simulator = config_file("simulator_mismatch.yaml", "wheelarm_sim")
    out = subprocess.run(
        [str(DEMO), "--duration-s", "3", "--runs-dir", str(tmp_path),
         "--domain-id", str(next_domain_id()), "--sim-params-file", str(simulator)],
        capture_output=True, timeout=240, check=False, text=True,
    )  # fmt: skip
    last = out.stdout.strip().splitlines()[-1]
    assert out.returncode == EXIT_CODES["fault"], (out.returncode, out.stdout, out.stderr[-2000:])
    assert last.startswith("verdict: fault at 0.") and "fell to the floor at" in last
    summary = json.loads(next(tmp_path.glob("*/summary.json")).read_text())
    v = summary["verdict"]
    assert v["outcome"] == "fault" and v["t_s"] == pytest.approx(0.8, abs=0.1)
    assert v["t_s"] == summary["faults"][0]["t_s"]
