"""The robot drawn from its state (q1, q2, q3): the parts as marker descriptions (pure).

No ROS import: :class:`RobotDrawing` gives the parts once (shape, size, colour) and
their poses for a state; :class:`Trail` keeps the wheel's path, bounded. The ROS side
(:mod:`wheelarm_sim.marker_pub`) copies them into one reused
``visualization_msgs/MarkerArray`` on ``robot_markers``.

Frame ``world`` (fixed, REP-103): x forward along the floor, y left, z up; the origin
is on the floor under the rear axle at q2 = 0. Rolling without slip puts the axle at
``(r q2, 0, r)``. The sizes are those of :mod:`wheelarm_sim.mjcf` (the robot file's r,
l1, L; the widths the robot file lacks are looks only): the body a box of
``2r x 2 BODY_HALF_WIDTH_M x 2 l1`` from the axle along its z axis (lying at
q1 = +-90 deg it rests on the floor), the arms of length L hinged at the axle
(absolute angle q1 + q3 from the vertical), the front wheels (radius r) at the arm
tips. A wheel turns with its absolute angle q2 (the front wheels too: they are belted
to the rear ones); a spoke across each wheel shows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from wheelarm_control.conventions import pitch_quaternion
from wheelarm_control.params import RobotParams

__all__ = [
    "CUBE",
    "CYLINDER",
    "ESTIMATE_MATCHED_LINE",
    "ESTIMATE_RGBA",
    "FRAME_ID",
    "LINE_STRIP",
    "Part",
    "Pose",
    "RobotDrawing",
    "Trail",
]

#: visualization_msgs/Marker type values of the shapes used.
CUBE = 1
CYLINDER = 3
LINE_STRIP = 4

#: What estimate_markers logs once the controller's state publisher is matched (the main
#: job waits for it: a lockstep run is far along before a late match).
ESTIMATE_MATCHED_LINE = "matched the controller's state"

#: The fixed frame of every marker (no TF needed: it is the only frame).
FRAME_ID = "world"

# Sizes the robot file does not give [m] (as wheelarm_sim.mjcf: looks only).
BODY_HALF_WIDTH_M = 0.15
_WHEEL_HALF_WIDTH_M = 0.03
_WHEEL_Y_M = BODY_HALF_WIDTH_M + 0.04
_ARM_Y_M = _WHEEL_Y_M + 0.06
_ARM_RADIUS_M = 0.02
_SPOKE_M = 0.03  # spoke width; it stands 2 mm out of each face of its wheel
_TRAIL_WIDTH_M = 0.01
_TRAIL_Z_M = 0.002  # just above the floor, so that the floor does not hide it
FLOOR_SIZE_M = (8.0, 1.5, 0.01)
"""The floor: a thin box, centred under the start, its top face at z = 0 [m]."""

RGBA = tuple[float, float, float, float]
_TRUE_RGBA: dict[str, RGBA] = {
    "floor": (0.82, 0.82, 0.78, 1.0),
    "body": (0.35, 0.45, 0.6, 1.0),
    "wheel": (0.12, 0.12, 0.12, 1.0),
    "spoke": (0.95, 0.95, 0.95, 1.0),
    "arm": (0.9, 0.5, 0.1, 1.0),
    "trail": (0.1, 0.6, 0.2, 1.0),
}
#: The controller's estimate: one translucent colour for every part (drawn over the truth).
ESTIMATE_RGBA: RGBA = (0.1, 0.7, 1.0, 0.4)

_SIDES = (("left", 1.0), ("right", -1.0))
_S = math.sqrt(0.5)
#: A cylinder's axis is its z: turned +90 deg about x, it lies along the axle (y).
_ALONG_AXLE = (_S, 0.0, 0.0, _S)


class Pose(NamedTuple):
    """A position [m] and an orientation quaternion (x, y, z, w) in :data:`FRAME_ID`."""

    x: float
    y: float
    z: float
    qx: float
    qy: float
    qz: float
    qw: float


@dataclass(frozen=True, slots=True)
class Part:
    """One drawn part: its name, marker shape, full size [m] and colour (RGBA, 0..1)."""

    name: str
    shape: int
    scale: tuple[float, float, float]
    rgba: RGBA


class RobotDrawing:
    """The parts of the robot and their poses for a state.

    Parameters
    ----------
    robot : RobotParams
        Its r, l1 and L size the parts.
    estimate : bool
        The controller's estimate: every part in :data:`ESTIMATE_RGBA`, and no floor
        (the truth's drawing has it).

    Attributes
    ----------
    parts : tuple of Part
        In the order of :meth:`poses`; then the trail (a LINE_STRIP), which
        :class:`Trail` fills.
    """

    def __init__(self, robot: RobotParams, *, estimate: bool = False) -> None:
        r, l1, length = robot.r, robot.l1, robot.L
        self._r, self._l1, self._length = r, l1, length
        self._floor = not estimate

        def rgba(role: str) -> RGBA:
            return ESTIMATE_RGBA if estimate else _TRUE_RGBA[role]

        wheel = (2 * r, 2 * r, 2 * _WHEEL_HALF_WIDTH_M)
        spoke = (2 * r * 0.95, 2 * _WHEEL_HALF_WIDTH_M + 0.004, _SPOKE_M)
        parts = [Part("floor", CUBE, FLOOR_SIZE_M, rgba("floor"))] if self._floor else []
        parts.append(Part("body", CUBE, (2 * r, 2 * BODY_HALF_WIDTH_M, 2 * l1), rgba("body")))
        for side, _ in _SIDES:
            parts += [
                Part(f"wheel_{side}", CYLINDER, wheel, rgba("wheel")),
                Part(f"wheel_spoke_{side}", CUBE, spoke, rgba("spoke")),
                Part(f"arm_{side}", CYLINDER, (2 * _ARM_RADIUS_M,) * 2 + (length,), rgba("arm")),
                Part(f"front_wheel_{side}", CYLINDER, wheel, rgba("wheel")),
                Part(f"front_spoke_{side}", CUBE, spoke, rgba("spoke")),
            ]
        parts.append(Part("trail", LINE_STRIP, (_TRAIL_WIDTH_M, 0.0, 0.0), rgba("trail")))
        self.parts: tuple[Part, ...] = tuple(parts)

    def axle(self, q2: float) -> tuple[float, float]:
        """The rear axle's (x, z) [m] for the wheel angle q2 [rad] (rolling without slip)."""
        return self._r * q2, self._r

    def poses(self, q1: float, q2: float, q3: float) -> list[Pose]:
        """The pose of every part but the trail, in :attr:`parts` order.

        Parameters
        ----------
        q1, q2, q3 : float
            Body pitch, wheel angle (absolute), arm angle relative to the body [rad].
        """
        ax, az = self.axle(q2)
        a = q1 + q3  # the arm's absolute angle from the vertical
        s1, c1, sa, ca = math.sin(q1), math.cos(q1), math.sin(a), math.cos(a)
        body_q = pitch_quaternion(q1)
        arm_q = pitch_quaternion(a)
        spoke_q = pitch_quaternion(q2)
        half, tip = 0.5 * self._length, self._length
        out = [Pose(0.0, 0.0, -0.5 * FLOOR_SIZE_M[2], 0.0, 0.0, 0.0, 1.0)] if self._floor else []
        out.append(Pose(ax + self._l1 * s1, 0.0, az + self._l1 * c1, *body_q))
        fx, fz = ax + tip * sa, az + tip * ca
        for _, sign in _SIDES:
            wy, ay = sign * _WHEEL_Y_M, sign * _ARM_Y_M
            out += [
                Pose(ax, wy, az, *_ALONG_AXLE),
                Pose(ax, wy, az, *spoke_q),
                Pose(ax + half * sa, ay, az + half * ca, *arm_q),
                Pose(fx, ay, fz, *_ALONG_AXLE),
                Pose(fx, ay, fz, *spoke_q),
            ]
        return out


class Trail:
    """The wheel's path on the floor: a point each time it has moved ``step_m``, bounded.

    Parameters
    ----------
    step_m : float
        Distance [m] from the last point before a new one is kept (> 0): the cost
        follows the distance travelled, not the time.
    max_points : int
        The oldest points go beyond this (>= 2), so a message never grows without bound.
    """

    def __init__(self, step_m: float = 0.01, max_points: int = 400) -> None:
        if not (math.isfinite(step_m) and step_m > 0.0) or max_points < 2:
            raise ValueError(f"Trail({step_m!r}, {max_points!r}): need step_m > 0, max >= 2")
        self.step_m = step_m
        self.max_points = max_points
        self.points: list[tuple[float, float, float]] = []

    def add(self, x: float, y: float = 0.0, z: float = _TRAIL_Z_M) -> bool:
        """Keep (x, y, z) [m] if it is ``step_m`` from the last point; True if kept.

        A non-finite point is never kept (a diverged estimate draws no trail).
        """
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            return False
        if self.points:
            px, py, pz = self.points[-1]
            if math.hypot(x - px, y - py, z - pz) < self.step_m:
                return False
        self.points.append((x, y, z))
        if len(self.points) > self.max_points:
            del self.points[0]
        return True

    def clear(self) -> None:
        """Forget the path (a new run)."""
        self.points.clear()
