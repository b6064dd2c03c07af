"""Pictures of the robot: the MuJoCo model of :mod:`wheelarm_sim.mjcf` drawn offscreen.

Imports mujoco (as :mod:`wheelarm_sim.mujoco_plant` does); imported only where a
picture is asked for (``report --video``, the main job with ``--physics mujoco``:
:mod:`wheelarm_tools.video`). Rendering is kinematic: each picture puts the joints at
a state x = (q1, q2, q3) through :func:`~wheelarm_sim.mjcf.joint_state` (the axle at
wheel height, x = r q2) and draws it; nothing is simulated, so a run of the numpy
plant draws as well as one of MuJoCo's.

OpenGL: ``MUJOCO_GL`` is set to ``egl`` (headless, works over Mesa without a display)
unless the user set it. Any failure to make the offscreen context is
:class:`RenderUnavailableError`, one line that says why; the caller goes on without
pictures.
"""

from __future__ import annotations

import os
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Sequence

import numpy as np

from wheelarm_control.params import RobotParams

from .mjcf import JOINTS, MjcfOptions, joint_state, robot_mjcf

__all__ = ["CAMERA_HEIGHT_M", "RenderUnavailableError", "RobotRenderer", "scene_mjcf"]

#: The tracking camera looks at this height above the floor [m], from the side (-y).
CAMERA_HEIGHT_M = 0.40

# Colours of the parts (RGBA); the floor is a checker so that travel shows.
_RGBA = {
    "body": "0.20 0.40 0.75 1",
    "wheel": "0.15 0.15 0.15 1",
    "arm": "0.90 0.55 0.10 1",
    "front": "0.22 0.22 0.22 1",
    "spoke": "0.95 0.95 0.95 1",
}
_SPOKE_Y_M = 0.033  # just outside a wheel's face (the wheels are 0.06 m wide)


class RenderUnavailableError(RuntimeError):
    """No offscreen OpenGL here (no EGL, or another backend that cannot start)."""


def scene_mjcf(robot: RobotParams, width: int, height: int) -> str:
    """The robot's MJCF (:func:`~wheelarm_sim.mjcf.robot_mjcf`, default options) dressed
    for pictures: coloured parts, a checker floor, a backdrop, light, an offscreen buffer
    of at least ``width`` x ``height``. Masses and joints are the generated model's."""
    root = ET.fromstring(robot_mjcf(robot, MjcfOptions()))
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "global", offwidth=str(max(640, width)), offheight=str(max(480, height)))
    ET.SubElement(visual, "headlight", ambient="0.45 0.45 0.45", diffuse="0.5 0.5 0.5")
    # no shadow pass, no multisampling: a software (Mesa) renderer draws a 640 x 360
    # frame in about 30 ms (a still is drawn larger and scaled down instead)
    ET.SubElement(visual, "quality", shadowsize="0", offsamples="0")
    asset = ET.SubElement(root, "asset")
    ET.SubElement(
        asset, "texture", name="grid", type="2d", builtin="checker",
        rgb1="0.82 0.82 0.80", rgb2="0.68 0.68 0.66", width="256", height="256",
    )  # fmt: skip
    # one checker square = 0.25 m: texrepeat over the plane's 2 x 100 m by 2 x 3 m
    ET.SubElement(asset, "material", name="grid", texture="grid", texrepeat="400 12")
    for geom in root.iter("geom"):
        name = geom.get("name", "")
        if name == "floor":
            geom.set("size", "100 3 0.1")  # a plane's size is only how far it is drawn
            geom.set("material", "grid")
            continue
        geom.set("rgba", _RGBA.get(name.split("_")[0], "0.5 0.5 0.5 1"))
    for body in root.iter("body"):  # a white spoke on each wheel's outer face: turning shows
        name = body.get("name", "")
        if name.split("_")[0] in ("wheel", "front"):
            side = 1.0 if name.endswith("left") else -1.0
            ET.SubElement(
                body, "geom", name=f"spoke_{name}", type="box", contype="0", conaffinity="0",
                size=f"{0.85 * robot.r!r} 0.002 0.012", pos=f"0 {side * _SPOKE_Y_M!r} 0",
                rgba=_RGBA["spoke"],
            )  # fmt: skip
    world = root.find("worldbody")
    # a plain backdrop behind the robot: a skybox costs a software renderer twice the time
    ET.SubElement(
        world, "geom", name="backdrop", type="plane", pos="0 3 0", zaxis="0 -1 0",
        size="100 5 0.1", rgba="0.78 0.85 0.93 1", contype="0", conaffinity="0",
    )  # fmt: skip
    ET.SubElement(world, "light", pos="0 -3 4", dir="0 0.6 -0.8")
    return ET.tostring(root, encoding="unicode")


class RobotRenderer:
    """Draws the robot at a state, from the side, the camera following the axle.

    Parameters
    ----------
    robot : RobotParams
        The robot of the run (lengths, wheel radius).
    width, height : int
        The picture [pixels].
    distance_m : float
        Camera to the axle's plane [m].

    Raises
    ------
    RenderUnavailableError
        mujoco or its offscreen OpenGL context cannot be had (one line, the reason).
    """

    def __init__(
        self, robot: RobotParams, width: int = 640, height: int = 360, distance_m: float = 2.2
    ) -> None:
        os.environ.setdefault("MUJOCO_GL", "egl")
        backend = os.environ["MUJOCO_GL"]
        try:
            import mujoco
        except Exception as err:  # an invalid MUJOCO_GL is a RuntimeError of the import
            raise RenderUnavailableError(
                f"mujoco (MUJOCO_GL={backend}): {_one_line(err)}"
            ) from None
        self._mj = mujoco
        self.robot = robot
        self.model = mujoco.MjModel.from_xml_string(scene_mjcf(robot, width, height))
        self.data = mujoco.MjData(self.model)
        self._qadr = {n: int(self.model.joint(n).qposadr[0]) for n in JOINTS}
        try:
            with warnings.catch_warnings():  # glfw warns once per failed step: one line only
                warnings.simplefilter("ignore")
                self._renderer = mujoco.Renderer(self.model, height, width)
                self._renderer.update_scene(self.data)
                self._renderer.render()  # the context is made lazily on some backends
        except Exception as err:  # every backend fails in its own way
            raise RenderUnavailableError(
                f"no offscreen OpenGL (MUJOCO_GL={backend}): {_one_line(err)}"
            ) from None
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = distance_m
        self.camera.azimuth = 90.0  # looking along +y: +x (forward) to the right
        self.camera.elevation = -8.0
        self.width, self.height = width, height

    def render(self, q: Sequence[float]) -> np.ndarray:
        """The picture of the robot at q = (q1, q2, q3) [rad]: (height, width, 3) uint8."""
        pos, _ = joint_state((*(float(v) for v in q[:3]), 0.0, 0.0, 0.0), self.robot.r)
        qpos = self.data.qpos
        for n in JOINTS:
            qpos[self._qadr[n]] = pos[n]
        self._mj.mj_kinematics(self.model, self.data)
        self._mj.mj_camlight(self.model, self.data)
        self.camera.lookat[:] = (pos["base_x"], 0.0, CAMERA_HEIGHT_M)
        self._renderer.update_scene(self.data, self.camera)
        return self._renderer.render().copy()

    def close(self) -> None:
        """Free the OpenGL context."""
        self._renderer.close()

    def __enter__(self) -> RobotRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _one_line(err: BaseException, limit: int = 160) -> str:
    """The error's text on one line, at most ``limit`` characters (the start says why)."""
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) <= limit else text[: limit - 3].rstrip() + "..."
