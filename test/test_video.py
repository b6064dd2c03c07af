"""Pictures of a run (issue 22 item 6): key frames, the writers, the offscreen renderer,
the main job with ``--physics mujoco_ideal``, and a machine without EGL.

The renderer needs offscreen OpenGL (``MUJOCO_GL=egl`` over Mesa, as on the project's
machines); the no-EGL tests force EGL off (``PYOPENGL_PLATFORM=osmesa`` makes mujoco's
EGL backend refuse to load) in a subprocess.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from ros_helpers import demo_failure

from wheelarm_control import share
from wheelarm_control.params import load_robot_params
from wheelarm_control.supervisor import Mode
from wheelarm_tools import video
from wheelarm_tools.video import VideoSeries, frame_times, key_frames, states_at

ROBOT = load_robot_params(share.config_file("robot.yaml", "wheelarm_control"))
DEG = math.pi / 180.0

#: What forces the no-EGL path here: mujoco's EGL backend refuses this platform.
NO_EGL = {"MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "osmesa"}


def synthetic(dt: float = 0.01) -> VideoSeries:
    """A transformation in outline: rest until 0, arms lifting (still IDLE here) to
    0.3 s, SMC from 0.3 s, the body leaving 90 deg from 0.8 s to upright at 3 s,
    LQR from 3.2 s, to 5 s."""
    t = np.round(np.arange(-0.5, 5.0 + dt / 2, dt), 9)
    q1 = np.where(t < 0.8, 90.0, np.maximum(0.0, 90.0 - 90.0 * (t - 0.8) / 2.2)) * DEG
    q2 = np.maximum(0.0, t) * 0.5
    q3 = np.where(t < 0.0, 0.0, np.maximum(-120.0, -400.0 * t)) * DEG
    mode = np.full(t.size, int(Mode.IDLE))
    mode[t >= 0.3] = int(Mode.SMC)
    mode[t >= 3.2] = int(Mode.LQR)
    return VideoSeries(t=t, q=np.stack([q1, q2, q3], axis=1), mode=mode)


def test_key_frames_of_a_synthetic_transformation():
    keys = key_frames(synthetic(), upright_s=4.0)
    assert [k.name for k in keys] == ["rest", "arms up", "lift-off", "switch", "upright"]
    t = dict(keys)
    assert t["rest"] == pytest.approx(-0.5)
    assert t["arms up"] == pytest.approx(0.3)
    # 5 deg below 90 deg: 0.8 s + 5/90 of 2.2 s, within one sample
    assert t["lift-off"] == pytest.approx(0.8 + 2.2 * 5.0 / 90.0, abs=0.011)
    assert t["switch"] == pytest.approx(3.2)
    assert t["upright"] == pytest.approx(4.0)


def test_a_run_that_never_lifts_ends_the_strip_with_its_end():
    s = synthetic()
    flat = VideoSeries(s.t, np.column_stack([np.full(s.t.size, 90 * DEG), s.q[:, 1:]]), s.mode)
    flat.mode[flat.mode == int(Mode.LQR)] = int(Mode.SMC)
    keys = key_frames(flat, upright_s=None)
    assert [k.name for k in keys] == ["rest", "arms up", "end"]
    assert keys[-1].t_s == pytest.approx(5.0)
    # a small wobble of the lying body is not a lift-off
    wobble = flat.q.copy()
    wobble[:, 0] -= 4.0 * DEG * np.sin(flat.t) ** 2
    assert "lift-off" not in [k.name for k in key_frames(flat._replace(q=wobble), None)]


def test_frame_times_and_the_states_between_samples():
    s = synthetic()
    times = frame_times(-0.5, 1.0, 30.0)
    assert times.size == 46 and times[0] == -0.5 and times[-1] == pytest.approx(1.0)
    q, mode = states_at(s, np.array([0.105, 3.25]))
    assert q[0, 1] == pytest.approx(0.5 * 0.105)  # linear between samples
    assert list(mode) == [int(Mode.IDLE), int(Mode.LQR)]
    # the frame's label: the plant held before the first command, a mode unknown here
    assert [video._label(m) for m in (0, 1, 2, 9)] == ["hold", "SMC", "LQR", "mode 9"]


def _frames(n: int, size: tuple[int, int] = (64, 48)) -> list[np.ndarray]:
    w, h = size
    out = []
    for i in range(n):
        img = np.zeros((h, w, 3), dtype=np.uint8)
        img[:, : (i + 1) * w // n] = (200, 40, 40)  # a bar that grows frame by frame
        out.append(img)
    return out


def test_write_gif_and_mp4_frame_counts_and_sizes(tmp_path):
    frames = _frames(12)
    gif = video.write_video(frames, tmp_path / "v.gif", fps=20.0)
    with Image.open(gif) as im:
        assert im.n_frames == 12 and im.size == (64, 48)
        assert im.info["duration"] == 50
    assert video.ffmpeg_exe() is not None  # imageio-ffmpeg is pinned in requirements/
    mp4 = video.write_video(frames, tmp_path / "v.mp4", fps=30.0)
    import imageio_ffmpeg

    n, secs = imageio_ffmpeg.count_frames_and_secs(str(mp4))
    assert n == 12 and secs == pytest.approx(12 / 30.0, abs=0.05)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.gif", "v.mp4"]  # no temp files
    assert video.video_name(encoder=None) == "video.gif"


def test_an_encoder_that_fails_leaves_no_file(tmp_path):
    with pytest.raises(video.BagError, match="even frame sizes"):
        video.write_video(_frames(3, (63, 48)), tmp_path / "v.mp4", fps=30.0)
    with pytest.raises(video.BagError, match="ffmpeg failed"):
        video.write_video(_frames(3), tmp_path / "v.mp4", fps=30.0, encoder="/bin/false")
    assert list(tmp_path.iterdir()) == []


def _robot_pixels(img: np.ndarray) -> np.ndarray:
    """The body's blue and the arms' orange (the backdrop and floor are neither)."""
    r, b = img[..., 0].astype(int), img[..., 2].astype(int)
    return ((b - r) > 80) | ((r - b) > 80)


@pytest.fixture(scope="module")
def renderer():
    from wheelarm_sim.render import RobotRenderer

    with RobotRenderer(ROBOT, 320, 180) as r:
        yield r


def test_the_renderer_draws_the_robot_and_follows_it(renderer):
    lying = renderer.render((90 * DEG, 0.0, -120 * DEG))
    upright = renderer.render((0.0, 0.0, 0.0))
    moved = renderer.render((0.0, 10.0, 0.0))  # 2 m further along the floor
    assert lying.shape == (180, 320, 3) and lying.dtype == np.uint8
    for img in (lying, upright, moved):
        assert np.count_nonzero(_robot_pixels(img)) > 300
    assert np.mean(np.abs(lying.astype(int) - upright.astype(int))) > 2.0
    # the camera tracks the axle: the upright robot is in the middle wherever it is
    for img in (upright, moved):
        cols = np.flatnonzero(_robot_pixels(img).any(axis=0))
        assert abs(0.5 * (cols[0] + cols[-1]) - 160) < 20
    # the floor moves under it (the checker), the robot does not
    assert np.any(upright[150:] != moved[150:])


def test_render_run_writes_the_video_and_the_strip(tmp_path):
    s = synthetic()
    out = video.render_run(
        s, ROBOT, tmp_path, end_s=0.5, upright_s=4.0, size=(160, 90), panel=(100, 90)
    )
    files = out["files"]
    assert out["frames"] == 31 and out["fps"] == 30.0  # -0.5 s to 0.5 s at 30/s
    import imageio_ffmpeg

    assert imageio_ffmpeg.count_frames_and_secs(str(files["video"]))[0] == 31
    assert [k["name"] for k in out["key_frames"]] == list(video.KEY_EVENTS)
    with Image.open(files["frames"]) as strip:
        assert strip.size == (5 * 100, 90 + video.LABEL_BAND_PX)
        a = np.asarray(strip.convert("RGB"))
    panels = [a[:90, i * 100 : (i + 1) * 100] for i in range(5)]
    for p in panels:
        assert np.count_nonzero(_robot_pixels(p)) > 50
    # rest and upright are different pictures
    assert np.mean(np.abs(panels[0].astype(int) - panels[4].astype(int))) > 2.0


def test_the_gif_where_no_ffmpeg(tmp_path, monkeypatch):
    monkeypatch.setattr(video, "ffmpeg_exe", lambda: None)
    out = video.render_run(synthetic(), ROBOT, tmp_path, end_s=0.0, size=(160, 90), panel=(80, 90))
    assert Path(out["files"]["video"]).name == "video.gif"
    with Image.open(out["files"]["video"]) as im:
        assert im.n_frames == out["frames"] == 11 and im.size == (160, 90)  # 0.5 s at 20/s


def _demo(runs: Path, *args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    from conftest import next_domain_id

    return subprocess.run(
        [str(Path(sys.prefix) / "lib" / "wheelarm_tools" / "demo"), "--runs-dir", str(runs),
         "--domain-id", str(next_domain_id()), "--json", "--keep-failed", *args],
        capture_output=True, timeout=300, check=False, env={**os.environ, **(env or {})},
    )  # fmt: skip


@pytest.fixture(scope="module")
def mujoco_run(tmp_path_factory):
    runs = tmp_path_factory.mktemp("runs")
    out = _demo(runs, "--duration-s", "8", "--physics", "mujoco_ideal")
    assert out.returncode == 0, demo_failure(out, runs)
    return json.loads(out.stdout)


def test_the_main_job_on_mujoco_writes_the_video_and_the_strip(mujoco_run):
    run = Path(mujoco_run["run_dir"])
    assert mujoco_run["physics"] == "mujoco_ideal"
    # the simulator's log names the plant it steps (not the model's RK4)
    log = (run / "logs" / "simulator.log").read_text()
    assert "lockstep simulation, idealised MuJoCo (implicitfast) at 1000 Hz" in log, log[:500]
    files = mujoco_run["files"]
    assert Path(files["video"]) == run / "video.mp4"
    assert Path(files["frames"]) == run / "frames.png"
    v = mujoco_run["video"]
    import imageio_ffmpeg

    assert imageio_ffmpeg.count_frames_and_secs(files["video"])[0] == v["frames"]
    # from 0.5 s before the first command to a little after it stood up, at 30/s
    assert v["frames"] >= round(30 * (0.5 + mujoco_run["settle_time_s"]))
    names = [k["name"] for k in v["key_frames"]]
    assert names == list(video.KEY_EVENTS)
    t = {k["name"]: k["t_s"] for k in v["key_frames"]}
    assert t["switch"] == pytest.approx(mujoco_run["switch_time_s"], abs=0.011)
    with Image.open(files["frames"]) as strip:
        assert strip.size == (
            len(names) * video.PANEL_SIZE[0],
            video.PANEL_SIZE[1] + video.LABEL_BAND_PX,
        )


def test_report_video_again_without_ffmpeg_is_a_gif(mujoco_run, tmp_path, monkeypatch):
    from wheelarm_tools.report_cli import make_report

    monkeypatch.setattr(video, "ffmpeg_exe", lambda: None)
    # to 1 s after the first command: the GIF path whole (the run's whole video is the mp4's)
    bag = Path(mujoco_run["files"]["bag"])
    summary, paths = make_report(bag, tmp_path, video=True, end_s=1.0)
    assert paths["video"] == tmp_path / "video.gif"
    with Image.open(paths["video"]) as im:
        assert im.n_frames == summary["video"]["frames"] and im.size == video.VIDEO_SIZE
    assert {"figure", "json", "markdown", "frames"} <= set(paths)


def test_report_video_without_egl_is_one_line_and_the_report(mujoco_run, tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "wheelarm_tools.report_cli", mujoco_run["files"]["bag"],
         "-o", str(tmp_path / "r"), "--video"],
        capture_output=True, text=True, timeout=120, check=False, env={**os.environ, **NO_EGL},
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    lines = out.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("report: no video: no offscreen OpenGL")
    names = sorted(p.name for p in (tmp_path / "r").iterdir())
    assert names == ["summary.json", "summary.md", "transformation.png"]


def test_the_main_job_without_egl_says_so_in_one_line_and_goes_on(tmp_path):
    from wheelarm_control.metrics import EXIT_CODES

    # 2 s: the run goes to its end and is reported (too short to stand up: mujoco_run does)
    out = _demo(tmp_path, "--duration-s", "2", "--physics", "mujoco_ideal", env=NO_EGL)
    assert out.returncode == EXIT_CODES["not upright"], demo_failure(out, tmp_path)
    lines = out.stderr.decode().splitlines()
    assert len(lines) == 1 and lines[0].startswith("demo: no video: no offscreen OpenGL"), lines
    summary = json.loads(out.stdout)
    run = Path(summary["run_dir"])
    assert "video" not in summary["files"] and not (run / "frames.png").exists()
    assert not list(run.glob("video.*"))
    for key in ("figure", "json", "markdown", "bag"):
        assert Path(summary["files"][key]).exists(), key
    assert summary["physics"] == "mujoco_ideal"
    assert summary["verdict"]["outcome"] == "not upright"  # judged at its end, 2 s


def test_the_video_starts_before_an_arm_lift_so_rest_is_on_four_wheels():
    """An arm lift before the first command (the simulator's start on four wheels): the
    series starts before it, so "rest" is the robot on its four wheels; without one, it
    starts PRE_ROLL_S before the first command."""
    from types import SimpleNamespace

    stamps = np.arange(0, 6_000_000_000, 10_000_000, dtype=np.int64)  # 6 s at 100 Hz
    t = stamps * 1e-9
    q = np.zeros((stamps.size, 6))
    q[:, 0] = math.pi / 2
    q[:, 2] = np.where(t < 1.0, 0.0, np.where(t < 3.0, -(t - 1.0) / 2.0 * 2.0, -2.0))
    mode = np.where(t < 3.5, int(Mode.IDLE), int(Mode.SMC))
    state = SimpleNamespace(stamp_ns=stamps, mode=mode)
    with_lift = video.video_series(
        SimpleNamespace(true=SimpleNamespace(stamp_ns=stamps, q=q), state=state)
    )
    assert with_lift.t[0] == pytest.approx(-3.5, abs=0.011)  # the bag's first sample
    rest = video.key_frames(with_lift, None)[0]
    assert rest.name == "rest" and with_lift.q[0, 2] == 0.0  # arms down at rest
    q[:, 2] = -2.0  # no lift: the arms at q3(0) all along
    without = video.video_series(
        SimpleNamespace(true=SimpleNamespace(stamp_ns=stamps, q=q), state=state)
    )
    assert without.t[0] == pytest.approx(-video.PRE_ROLL_S, abs=0.011)
