"""Message fields <-> model variables: the sensor conventions, written once.

Pure (no ROS import): the functions read message objects by their field names
(duck typing), so the controller node, the simulator node, the bag tools and the
tests all decode and encode through here.

Conventions (REP-103; what the simulator produces and a robot driver must produce)
--------------------------------------------------------------------------------
* Frame ``base_link``: x forward, y left along the wheel axle, z up along the body
  when it stands upright. Every angle is positive about +y (right-hand rule): q1 > 0
  tips the body's z axis towards +x, q2 > 0 rolls the robot towards +x (its position
  is r q2), q3 > 0 turns the arm from the body towards +x. In the four-wheeled start
  (q1 = +90 deg, q3 = -120 deg) the body lies along +x and the arms point up and
  back, 30 deg behind the vertical.
* ``imu/data`` (sensor_msgs/Imu): ``orientation`` is the attitude of ``base_link`` in
  a gravity-aligned frame (z up); the body pitch is
  ``q1 = atan2(2 (x z + w y), 1 - 2 (x^2 + y^2))``, exact for any pitch in
  (-180, 180] deg; a pure pitch is ``(x, y, z, w) = (0, sin(q1/2), 0, cos(q1/2))``.
* ``gyro/data`` (sensor_msgs/Imu, a separate rate gyro): ``angular_velocity.y`` is
  dq1 [rad/s] about the same +y axis; its orientation is unused (covariance[0] = -1).
* One combined IMU is supported too: ``imu/data``'s ``angular_velocity.y`` is then dq1.
  An IMU mounted otherwise than along base_link's axes is described by its mounting
  rotation, roll-pitch-yaw of the IMU frame in base_link (as a URDF joint's ``rpy``):
  the body attitude is ``q_imu * conj(q_mount)`` and the body rate ``R_mount w_imu``
  (:class:`ImuMount`).
* ``joint_states`` (sensor_msgs/JointState): encoder angles relative to the parent
  link, positive about +y. The wheel joints give the wheel angle relative to the
  body, q2 - q1 (the model's q2 is the wheel's absolute rotation, so q1 is added);
  the arm joints give q3. Left and right are averaged for control. Other joints in the
  message (casters, a ros2_control joint_state_broadcaster's whole robot) are ignored;
  a configured joint that is missing is refused. Encoder velocities, when present,
  are relative rates too: dq2 = wheel rate + dq1.
* Stamps: ``builtin_interfaces/Time`` <-> integer nanoseconds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

__all__ = [
    "JOINT_SLOTS",
    "QUATERNION_NORM_TOL",
    "ImuMount",
    "JointMap",
    "imu_nonfinite",
    "pitch_from_quaternion",
    "pitch_quaternion",
    "q2_from_wheel_encoders",
    "q3_from_arm_encoders",
    "set_stamp",
    "stamp_ns",
    "unit_quaternion_error",
    "wheel_encoder_from_q2",
]

#: |quaternion norm - 1| beyond this is "not a unit quaternion".
QUATERNION_NORM_TOL = 1e-3

#: The four joint slots, in the order the decoded positions are kept.
JOINT_SLOTS: tuple[str, str, str, str] = ("wheel_left", "wheel_right", "arm_left", "arm_right")

_isfinite = math.isfinite


def stamp_ns(stamp: Any) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def set_stamp(stamp: Any, t_ns: int) -> None:
    """Fill a builtin_interfaces/Time from integer nanoseconds."""
    stamp.sec, stamp.nanosec = divmod(t_ns, 1_000_000_000)


def pitch_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Body pitch q1 [rad] about +y of an orientation quaternion (x, y, z, w)."""
    return math.atan2(2.0 * (x * z + w * y), 1.0 - 2.0 * (x * x + y * y))


def pitch_quaternion(q1_rad: float) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) of a pure pitch q1 [rad] about +y."""
    h = 0.5 * q1_rad
    return 0.0, math.sin(h), 0.0, math.cos(h)


def unit_quaternion_error(x: float, y: float, z: float, w: float) -> str:
    """'' for a unit quaternion (within :data:`QUATERNION_NORM_TOL`), else why not."""
    norm2 = x * x + y * y + z * z + w * w
    if abs(norm2 - 1.0) > 2.0 * QUATERNION_NORM_TOL:
        return f"orientation is not a unit quaternion (norm {math.sqrt(norm2):.6g})"
    return ""


def q2_from_wheel_encoders(left_rad: float, right_rad: float, q1_rad: float) -> float:
    """The model's q2 [rad]: the mean wheel angle relative to the body, plus q1."""
    return 0.5 * (left_rad + right_rad) + q1_rad


def wheel_encoder_from_q2(q2_rad: float, q1_rad: float) -> float:
    """What a wheel encoder reads [rad]: the wheel relative to the body, q2 - q1."""
    return q2_rad - q1_rad


def q3_from_arm_encoders(left_rad: float, right_rad: float) -> float:
    """The model's q3 [rad]: the mean arm angle relative to the body."""
    return 0.5 * (left_rad + right_rad)


def imu_nonfinite(msg: Any) -> str:
    """Name and value of the first non-finite field of an Imu message, or ''."""
    o, w, a = msg.orientation, msg.angular_velocity, msg.linear_acceleration
    # fast path: a sum of finite values is finite unless it overflows (then look closer)
    if _isfinite(o.x + o.y + o.z + o.w + w.x + w.y + w.z + a.x + a.y + a.z):
        return ""
    for name, v in (
        ("orientation.x", o.x), ("orientation.y", o.y), ("orientation.z", o.z),
        ("orientation.w", o.w), ("angular_velocity.x", w.x), ("angular_velocity.y", w.y),
        ("angular_velocity.z", w.z), ("linear_acceleration.x", a.x),
        ("linear_acceleration.y", a.y), ("linear_acceleration.z", a.z),
    ):  # fmt: skip
        if not _isfinite(v):
            return f"{name} = {v}"
    return ""


class ImuMount:
    """The IMU's mounting rotation in base_link, from roll, pitch, yaw [rad].

    ``R = Rz(yaw) Ry(pitch) Rx(roll)`` maps IMU-frame vectors to base_link.
    """

    __slots__ = ("identity", "q", "row_y")

    def __init__(self, roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0) -> None:
        cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
        cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
        cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
        self.q = (  # (x, y, z, w) of Rz(yaw) Ry(pitch) Rx(roll)
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        )
        self.identity = roll == pitch == yaw == 0.0
        x, y, z, w = self.q
        # the y row of R: the body rate about +y from the IMU's rate vector
        self.row_y = (2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x))

    def body_quaternion(
        self, x: float, y: float, z: float, w: float
    ) -> tuple[float, float, float, float]:
        """base_link's attitude from the IMU's: q_imu * conj(q_mount)."""
        if self.identity:
            return x, y, z, w
        bx, by, bz, bw = self.q
        bx, by, bz = -bx, -by, -bz
        return (
            w * bx + x * bw + y * bz - z * by,
            w * by - x * bz + y * bw + z * bx,
            w * bz + x * by - y * bx + z * bw,
            w * bw - x * bx - y * by - z * bz,
        )

    def imu_quaternion(
        self, x: float, y: float, z: float, w: float
    ) -> tuple[float, float, float, float]:
        """What the IMU reports for a base_link attitude: q_base * q_mount."""
        bx, by, bz, bw = self.q
        return (
            w * bx + x * bw + y * bz - z * by,
            w * by - x * bz + y * bw + z * bx,
            w * bz + x * by - y * bx + z * bw,
            w * bw - x * bx - y * by - z * bz,
        )

    def body_rate_y(self, wx: float, wy: float, wz: float) -> float:
        """dq1: the body rate about +y from the IMU's angular velocity."""
        if self.identity:
            return wy
        r = self.row_y
        return r[0] * wx + r[1] * wy + r[2] * wz

    def imu_rate(self, dq1: float) -> tuple[float, float, float]:
        """What the IMU's gyro reports for a body rate dq1 about +y: R^T (0, dq1, 0)."""
        r = self.row_y
        return r[0] * dq1, r[1] * dq1, r[2] * dq1


class JointMap:
    """Decodes ``joint_states`` into the four slots of :data:`JOINT_SLOTS`, by name.

    Parameters
    ----------
    names : 4 str
        The configured joint names: wheel left, wheel right, arm left, arm right.
        Other names in a message are ignored.
    """

    __slots__ = ("_map", "_seen", "names", "slot")

    def __init__(self, names: Sequence[str]) -> None:
        self.names = tuple(names)
        self.slot = {n: i for i, n in enumerate(self.names)}
        self._seen: list[str] | None = None
        self._map: list[tuple[int, int]] = []  # (index in the message, slot)

    def decode(self, msg: Any, out: list[float], vel_out: list[float] | None = None) -> str:
        """Write the four positions (and velocities, if given and present) of msg.

        Returns '' or the reason the message is refused (out unchanged): array lengths
        that differ, a configured joint missing or named twice, a non-finite value of a
        configured joint.
        """
        names = list(msg.name)
        pos = msg.position
        n = len(names)
        nv, ne = len(msg.velocity), len(msg.effort)
        if len(pos) != n or (nv and nv != n) or (ne and ne != n):
            return (
                f"array lengths differ (name {n}, position {len(pos)}, velocity {nv}, effort {ne})"
            )
        if names != self._seen:
            reason = self._remap(names)
            if reason:
                return reason
        for i, _ in self._map:
            if not _isfinite(pos[i]) or (nv and not _isfinite(msg.velocity[i])):
                return f"non-finite value of {names[i]}"
        for i, slot in self._map:
            out[slot] = pos[i]
        if vel_out is not None and nv:
            vel = msg.velocity
            for i, slot in self._map:
                vel_out[slot] = vel[i]
        return ""

    def _remap(self, names: Sequence[str]) -> str:
        slot = self.slot
        mine = [n for n in names if n in slot]
        missing = [n for n in self.names if n not in names]
        if missing or len(set(mine)) != len(mine):
            twice = sorted({n for n in mine if mine.count(n) > 1})
            return (
                f"joint names {list(names)!r} lack or repeat configured joints "
                f"(missing {missing}, repeated {twice}; configured {list(self.names)!r})"
            )
        self._map = [(i, slot[n]) for i, n in enumerate(names) if n in slot]
        self._seen = list(names)
        return ""
