"""The video of a run and its strip of key frames, from ``sim/true_state``.

``report --video`` and the main job with ``--physics mujoco`` (or ``--video``) write
``video.mp4`` (H.264 through an ffmpeg executable: imageio-ffmpeg's, else one on the
PATH) or ``video.gif`` (Pillow) where there is no ffmpeg, and ``frames.png``: the key
frames side by side (:data:`KEY_EVENTS`). Any recorded run can be drawn, the numpy
plant's too: the pictures put the MuJoCo model of the robot file at the recorded q1,
q2, q3 (:mod:`wheelarm_sim.render`, imported only here, lazily).

Pure parts (no OpenGL): the run's series on the video's time base (:func:`video_series`),
the key frames (:func:`key_frames`), the frame times and states (:func:`frame_times`,
:func:`states_at`), the writers (:func:`write_video`, :func:`write_strip`). A machine
without offscreen OpenGL (EGL) gets :class:`~wheelarm_sim.render.RenderUnavailableError`
from :func:`render_run`'s caller's point of view as ``{"unavailable": reason}``; the
run goes on without the pictures. docs/VIDEO.md has the commands and the costs.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from wheelarm_bag.errors import BagError
from wheelarm_bag.series import BagRun, run_robot
from wheelarm_control.params import RobotParams
from wheelarm_control.supervisor import Mode

#: The key frames of the strip, in order (docs/VIDEO.md says how each is found).
KEY_EVENTS = ("rest", "arms up", "lift-off", "switch", "upright")
#: The files a video adds to a report (one of the first two).
VIDEO_NAMES = ("video.mp4", "video.gif")
STRIP_NAME = "frames.png"

#: Video: frame size [pixels] and rate [1/s]; GIF at a rate whose period is whole
#: hundredths of a second (GIF's unit).
VIDEO_SIZE = (640, 360)
VIDEO_FPS = 30.0
GIF_FPS = 20.0
#: A strip panel [pixels]: drawn at twice this and scaled down (no multisampling),
#: the camera nearer than the video's (the panel is narrower).
PANEL_SIZE = (400, 360)
PANEL_DISTANCE_M = 1.7
#: The band under the panels that holds their labels [pixels].
LABEL_BAND_PX = 34
#: The video starts this long before the first command (the resting robot) [s].
PRE_ROLL_S = 0.5
#: Lift-off: |q1| below its resting value by this much (docs/MUJOCO.md's "q1 < 85 deg").
LIFT_OFF_RAD = math.radians(5.0)
#: The arms moved before the first command (an arm lift): q3 off its start by this much.
ARM_LIFT_RAD = math.radians(1.0)


class VideoSeries(NamedTuple):
    """The plant's true state on the video's time base: s from the first command."""

    t: np.ndarray  # (T,) s (negative before the first command)
    q: np.ndarray  # (T, 3) rad
    mode: np.ndarray  # (T,) the controller's mode at each sample (IDLE before any)


class KeyFrame(NamedTuple):
    """One panel of the strip."""

    name: str  # one of KEY_EVENTS, or the end's name when the run did not end upright
    t_s: float  # on the video's time base


def video_series(run: BagRun, pre_roll_s: float = PRE_ROLL_S) -> VideoSeries:
    """``sim/true_state`` from ``pre_roll_s`` before the first command, with the mode;
    where the arms were off their start angle before it (the simulator's arm lift from
    four wheels, docs/MUJOCO.md), from ``pre_roll_s`` before the first such sample, so
    that "rest" is the robot on its four wheels.

    Raises
    ------
    BagError
        No ``sim/true_state`` or ``controller/state`` in the bag, or no command.
    """
    if run.true is None or run.true.stamp_ns.size < 2:
        raise BagError("no sim/true_state in the bag: nothing to draw (the simulator records it)")
    if run.state is None:
        raise BagError("no controller/state in the bag")
    live = np.flatnonzero(run.state.mode != int(Mode.IDLE))
    if live.size == 0:
        raise BagError("controller/state: the controller never left IDLE")
    t0 = int(run.state.stamp_ns[live[0]])
    t = (run.true.stamp_ns - t0) * 1e-9
    q3_at_start = run.true.q[min(int(np.searchsorted(t, 0.0)), t.size - 1), 2]
    lifting = np.flatnonzero((t < 0.0) & (np.abs(run.true.q[:, 2] - q3_at_start) > ARM_LIFT_RAD))
    keep_from = -pre_roll_s
    if lifting.size:
        keep_from = min(keep_from, float(t[lifting[0]]) - pre_roll_s)
    keep = t >= keep_from
    if np.count_nonzero(keep) < 2:
        raise BagError("sim/true_state: fewer than two samples after the first command")
    stamps = run.true.stamp_ns[keep]
    k = np.searchsorted(run.state.stamp_ns, stamps, side="right") - 1
    mode = np.where(k >= 0, run.state.mode[np.maximum(k, 0)], int(Mode.IDLE))
    return VideoSeries(t=t[keep], q=run.true.q[keep], mode=mode.astype(np.int64))


def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def key_frames(
    series: VideoSeries, upright_s: float | None, end_name: str = "end"
) -> list[KeyFrame]:
    """The strip's frames: those of :data:`KEY_EVENTS` that happened, in time order.

    * rest: the first sample (the robot on its four wheels, before the first command);
    * arms up: the first tick in SMC (the SMC starts once the arms are at q3(0));
    * lift-off: the first sample from arms up on with |q1| below its resting value by
      :data:`LIFT_OFF_RAD` (the body left the floor);
    * switch: the first tick in LQR;
    * upright: ``upright_s`` (the run's "upright from", None if it never was), else the
      last sample, named ``end_name`` (e.g. "end: not upright").
    """
    t, q1, mode = series.t, series.q[:, 0], series.mode
    frames = [KeyFrame("rest", float(t[0]))]
    k_smc = _first(mode == int(Mode.SMC))
    if k_smc is not None:
        frames.append(KeyFrame("arms up", float(t[k_smc])))
        lifted = np.abs(q1) < abs(q1[0]) - LIFT_OFF_RAD
        lifted[:k_smc] = False
        k_lift = _first(lifted)
        if k_lift is not None:
            frames.append(KeyFrame("lift-off", float(t[k_lift])))
    k_lqr = _first(mode == int(Mode.LQR))
    if k_lqr is not None:
        frames.append(KeyFrame("switch", float(t[k_lqr])))
    if upright_s is not None and math.isfinite(upright_s):
        frames.append(KeyFrame("upright", float(np.clip(upright_s, t[0], t[-1]))))
    else:
        frames.append(KeyFrame(end_name, float(t[-1])))
    return sorted(frames, key=lambda f: f.t_s)


def frame_times(t_start_s: float, t_end_s: float, fps: float) -> np.ndarray:
    """The frame times [s] from ``t_start_s`` to ``t_end_s`` at ``fps`` (at least one)."""
    n = max(1, math.floor((t_end_s - t_start_s) * fps + 1e-9) + 1)
    return t_start_s + np.arange(n) / fps


def states_at(series: VideoSeries, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """q at ``times`` (linear between samples) and the mode (the last tick's) there."""
    q = np.stack([np.interp(times, series.t, series.q[:, i]) for i in range(3)], axis=1)
    k = np.clip(np.searchsorted(series.t, times, side="right") - 1, 0, series.t.size - 1)
    return q, series.mode[k]


def _font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # a Pillow without FreeType: the small bitmap font
        return ImageFont.load_default()


def annotate(img: np.ndarray, text: str, size: int = 18) -> np.ndarray:
    """``img`` with ``text`` in its top left corner on a light band."""
    pic = Image.fromarray(img)
    draw = ImageDraw.Draw(pic)
    font = _font(size)
    box = draw.textbbox((8, 6), text, font=font)
    draw.rectangle((box[0] - 4, box[1] - 3, box[2] + 4, box[3] + 3), fill=(255, 255, 255))
    draw.text((8, 6), text, fill=(20, 20, 20), font=font)
    return np.asarray(pic)


def ffmpeg_exe() -> str | None:
    """An ffmpeg executable: imageio-ffmpeg's (pinned), else one on the PATH, else None."""
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return shutil.which("ffmpeg")


def video_name(encoder: str | None = "auto") -> str:
    """``video.mp4`` where an ffmpeg is found (``encoder`` "auto") or given, else ``video.gif``."""
    exe = ffmpeg_exe() if encoder == "auto" else encoder
    return VIDEO_NAMES[0] if exe else VIDEO_NAMES[1]


def write_video(
    frames: Iterable[np.ndarray],
    path: Path,
    fps: float,
    encoder: str | None = "auto",
) -> Path:
    """Write ``frames`` ((H, W, 3) uint8, all one size) to ``path``, via a temporary file.

    ``path`` ending in .mp4: H.264 (yuv420p, even sizes) through the ffmpeg executable
    ``encoder`` ("auto": :func:`ffmpeg_exe`); .gif: Pillow, at ``fps`` rounded to whole
    hundredths of a second per frame.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        if path.suffix == ".mp4":
            exe = ffmpeg_exe() if encoder == "auto" else encoder
            if not exe:
                raise BagError(f"{path}: no ffmpeg to write MP4 (write a .gif instead)")
            _write_mp4(frames, tmp, fps, exe)
        elif path.suffix == ".gif":
            _write_gif(frames, tmp, fps)
        else:
            raise BagError(f"{path}: a video is .mp4 or .gif")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _write_mp4(frames: Iterable[np.ndarray], path: Path, fps: float, exe: str) -> None:
    it = iter(frames)
    first = next(it)
    h, w = first.shape[:2]
    if h % 2 or w % 2:
        raise BagError(f"{path}: MP4 (yuv420p) needs even frame sizes, not {w} x {h}")
    cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
           "-s", f"{w}x{h}", "-r", f"{fps:g}", "-i", "-", "-an", "-c:v", "libx264",
           "-pix_fmt", "yuv420p", "-preset", "veryfast", "-crf", "23",
           "-movflags", "+faststart", "-f", "mp4", str(path)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdin is not None and proc.stderr is not None
    try:
        for img in _chain(first, it):
            proc.stdin.write(np.ascontiguousarray(img, dtype=np.uint8).tobytes())
        proc.stdin.close()
    except BrokenPipeError:
        pass  # ffmpeg ended early: its message below
    except BaseException:  # a frame that failed: no half video, no ffmpeg left behind
        proc.kill()
        proc.wait()
        raise
    err = proc.stderr.read().decode(errors="replace")
    if proc.wait() != 0:
        raise BagError(f"ffmpeg failed writing {path}: {' '.join(err.split())[:300]}")


def _chain(first: np.ndarray, rest: Iterable[np.ndarray]) -> Iterable[np.ndarray]:
    yield first
    yield from rest


def _write_gif(frames: Iterable[np.ndarray], path: Path, fps: float) -> None:
    # fast octree: a tenth of the median cut's time per frame, and the picture holds up
    pics = [
        Image.fromarray(img).quantize(colors=128, method=Image.Quantize.FASTOCTREE)
        for img in frames
    ]
    if not pics:
        raise BagError(f"{path}: no frames")
    duration_ms = 10 * max(1, round(100.0 / fps))
    pics[0].save(
        path, format="GIF", save_all=True, append_images=pics[1:], duration=duration_ms, loop=0
    )


def write_strip(panels: Sequence[np.ndarray], labels: Sequence[str], path: Path) -> Path:
    """The panels side by side, each with its label beneath, as a PNG (via a temp file)."""
    if not panels or len(panels) != len(labels):
        raise ValueError("write_strip: one label per panel, at least one panel")
    h, w = panels[0].shape[:2]
    band = LABEL_BAND_PX
    strip = Image.new("RGB", (w * len(panels), h + band), (255, 255, 255))
    draw = ImageDraw.Draw(strip)
    font = _font(20)
    for i, (img, label) in enumerate(zip(panels, labels, strict=True)):
        strip.paste(Image.fromarray(img), (i * w, 0))
        tw = draw.textlength(label, font=font)
        draw.text((i * w + (w - tw) / 2, h + 6), label, fill=(20, 20, 20), font=font)
        if i:
            draw.line((i * w, 0, i * w, h + band), fill=(255, 255, 255), width=3)
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        strip.save(tmp, format="PNG")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _label(mode: int) -> str:
    if mode == int(Mode.IDLE):
        return "hold"  # the simulator holds the plant until the first command
    try:
        return Mode(int(mode)).name
    except ValueError:  # a mode this version does not know: its number
        return f"mode {int(mode)}"


def render_run(
    series: VideoSeries,
    robot: RobotParams,
    out_dir: Path,
    *,
    end_s: float | None = None,
    upright_s: float | None = None,
    end_name: str = "end",
    video: str | None = None,
    fps: float | None = None,
    size: tuple[int, int] = VIDEO_SIZE,
    panel: tuple[int, int] = PANEL_SIZE,
) -> dict[str, Any]:
    """Draw the run: the video (``out_dir / video``, default :func:`video_name`) from the
    first sample to ``end_s`` (None: the last), and ``out_dir / frames.png``.

    Returns
    -------
    dict
        ``{"files": {"video": path, "frames": path}, "frames": n, "fps": f,
        "key_frames": [{"name", "t_s"}...], "render_wall_s": s}`` (the wall time of
        drawing and encoding both).

    Raises
    ------
    wheelarm_sim.render.RenderUnavailableError
        No offscreen OpenGL (nothing was written).
    """
    from wheelarm_sim.render import RobotRenderer  # mujoco and OpenGL: only here

    name = video or video_name()
    if fps is None:
        fps = GIF_FPS if name.endswith(".gif") else VIDEO_FPS
    end = float(series.t[-1]) if end_s is None else min(float(end_s), float(series.t[-1]))
    times = frame_times(float(series.t[0]), end, fps)
    q, mode = states_at(series, times)
    keys = key_frames(series, upright_s, end_name)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)  # a report's new directory (its plan removes it)
    t_wall = time.perf_counter()
    with RobotRenderer(robot, 2 * panel[0], 2 * panel[1], distance_m=PANEL_DISTANCE_M) as still:
        kq, _ = states_at(series, np.array([k.t_s for k in keys]))
        panels = [
            np.asarray(Image.fromarray(still.render(x)).resize(panel, Image.Resampling.LANCZOS))
            for x in kq
        ]
    strip = write_strip(panels, [f"{k.name}  {k.t_s:.2f} s" for k in keys], out / STRIP_NAME)
    with RobotRenderer(robot, *size) as cam:
        pictures = (
            annotate(cam.render(x), f"t = {t:5.2f} s   {_label(m)}")
            for t, x, m in zip(times, q, mode, strict=True)
        )
        path = write_video(pictures, out / name, fps)
    return {
        "files": {"video": path, "frames": strip},
        "frames": int(times.size),
        "fps": fps,
        "key_frames": [{"name": k.name, "t_s": k.t_s} for k in keys],
        "render_wall_s": time.perf_counter() - t_wall,
    }


def draw_run(
    run: BagRun,
    out_dir: Path,
    *,
    start_s: float | None = None,
    end_s: float | None = None,
    upright_s: float | None = None,
    outcome: str | None = None,
    video: str | None = None,
) -> dict[str, Any]:
    """:func:`render_run` of a recorded run, from ``start_s`` (None: the resting robot
    before the first command) to ``end_s``, JSON-able (paths as text). ``outcome``
    (the verdict's) names the last panel of a run that did not end upright.

    A machine without offscreen OpenGL gets ``{"unavailable": "<one line>"}`` and
    nothing is written: the caller says so in one line and goes on.
    """
    from wheelarm_sim.render import RenderUnavailableError

    series = video_series(run)
    if start_s is not None and start_s > series.t[0]:
        keep = series.t >= start_s
        series = VideoSeries(series.t[keep], series.q[keep], series.mode[keep])
    try:
        out = render_run(
            series,
            run_robot(run),
            out_dir,
            end_s=end_s,
            upright_s=upright_s,
            end_name=f"end: {outcome}" if outcome else "end",
            video=video,
        )
    except RenderUnavailableError as err:
        return {"unavailable": f"no video: {err}; going on without it"}
    out["files"] = {k: str(v) for k, v in out["files"].items()}
    return out
