"""Drive currents <-> ros2_control joint efforts: the effort command convention, written once.

Pure (no ROS import): the controller node (``command_interface: effort``), the
simulator node (the same interface as its command input) and the tests convert
through here.

Convention
----------
Each of the four joints (two wheels, two arms) has its own motor, and each motor of a
pair gets the same current: the arm motors ``u1``, the wheel motors ``u2`` [A] (the
model's inputs, Eq. (1), "each motor"). A joint's effort is its motor's torque at the
joint, after the gear:

* arm joint:   ``tau_arm   = n1 Kt1 u1``  [N m]
* wheel joint: ``tau_wheel = n2 Kt2 u2``  [N m]

so a pair together gives the model's ``E1 u1 = 2 n1 Kt1 u1`` and ``E2 u2 = 2 n2 Kt2 u2``
(:func:`wheelarm_control.model.E`): the generalised forces are
``Q = [[-1, -1], [0, 1], [1, -1]] @ [tau_arm_left + tau_arm_right,
tau_wheel_left + tau_wheel_right]``. A positive effort turns its joint in the positive
direction of its ``joint_states`` angle (about +y, REP-103). Back from efforts, the
current of a pair is the mean of its two efforts over ``n Kt`` (the planar model sees
only the pair's sum).

The order of the four values in a ``std_msgs/Float64MultiArray`` command is
``command_joints`` (the ``joints`` list of the ros2_control
``effort_controllers/JointGroupEffortController``), each name one of the configured
wheel and arm joints.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Self

from .errors import ParamError
from .params import RobotParams

__all__ = [
    "COMMAND_INTERFACES",
    "DEFAULT_COMMAND_JOINTS",
    "EFFORT_TOPIC",
    "EffortMap",
    "check_command_interface",
    "check_command_joints",
    "joint_efforts",
]

#: The values of the ``command_interface`` parameter (the first is the default).
COMMAND_INTERFACES: tuple[str, str] = ("motor_command", "effort")

#: The effort command topic (relative, so it remaps), as JointGroupEffortController's.
EFFORT_TOPIC = "effort_controller/commands"

#: Default order of the joints in an effort command.
DEFAULT_COMMAND_JOINTS: tuple[str, str, str, str] = (
    "wheel_left",
    "wheel_right",
    "arm_left",
    "arm_right",
)

_ARM, _WHEEL = 0, 1


def joint_efforts(robot: RobotParams, u1_a: float, u2_a: float) -> tuple[float, float]:
    """The effort [N m] of each arm joint and of each wheel joint for currents u1, u2 [A]."""
    return robot.n1 * robot.Kt1 * u1_a, robot.n2 * robot.Kt2 * u2_a


def check_command_interface(section: str, value: Any) -> str:
    """Return ``value`` if it is one of :data:`COMMAND_INTERFACES`, else raise ParamError."""
    if not isinstance(value, str) or value not in COMMAND_INTERFACES:
        raise ParamError(
            f"{section}.command_interface = {value!r}: must be " + " or ".join(COMMAND_INTERFACES)
        )
    return value


def check_command_joints(
    section: str, value: Any, interface: str, names: Sequence[str]
) -> tuple[str, ...]:
    """``command_joints`` as a tuple of 4 different joint names; on ``effort`` each of the
    configured wheel and arm joints ``names`` exactly once. ParamError otherwise, naming
    ``section.command_joints`` (the controller's and the simulator's one rule)."""
    listed = not isinstance(value, str | bytes) and hasattr(value, "__len__")
    joints = tuple(value) if listed else ()
    if interface == "effort":
        if (
            not listed
            or not all(isinstance(n, str) for n in joints)
            or (sorted(joints) != sorted(names))
        ):
            raise ParamError(
                f"{section}.command_joints = {_plain(value)!r}: must name each of "
                f"the wheel and arm joints {list(names)!r} once"
            )
        return joints
    if not listed:
        raise ParamError(f"{section}.command_joints = {value!r}: must be a list of joint names")
    if not all(isinstance(n, str) and n for n in joints):
        raise ParamError(f"{section}.command_joints = {list(joints)!r}: must be joint names")
    if len(joints) != 4 or len(set(joints)) != 4:
        raise ParamError(
            f"{section}.command_joints = {list(joints)!r}: must be 4 different joint names"
        )
    return joints


@dataclass(frozen=True, slots=True)
class EffortMap:
    """The four joint efforts of a command, in ``command_joints`` order, <-> (u1, u2).

    Build with :meth:`make`. ``kinds[i]`` is 0 for an arm joint, 1 for a wheel joint.
    """

    joints: tuple[str, str, str, str]
    """The joint of each value of a command."""
    kinds: tuple[int, int, int, int]
    """0 = arm (u1), 1 = wheel (u2), per value."""
    arm_nm_per_a: float
    """n1 Kt1: an arm joint's effort per arm motor current [N m / A]."""
    wheel_nm_per_a: float
    """n2 Kt2: a wheel joint's effort per wheel motor current [N m / A]."""

    @classmethod
    def make(
        cls,
        robot: RobotParams,
        command_joints: Any,
        wheel_joints: Sequence[str],
        arm_joints: Sequence[str],
        section: str = "controller",
    ) -> Self:
        """Check ``command_joints`` against the configured joints and build the map.

        Raises
        ------
        ParamError
            Unless ``command_joints`` names each of the two wheel and two arm joints once.
        """
        wheels, arms = tuple(wheel_joints), tuple(arm_joints)
        joints = check_command_joints(section, command_joints, "effort", (*wheels, *arms))
        order = tuple(str(n) for n in joints)
        kinds = tuple(_WHEEL if n in wheels else _ARM for n in order)
        return cls(
            joints=order,  # type: ignore[arg-type]
            kinds=kinds,  # type: ignore[arg-type]
            arm_nm_per_a=robot.n1 * robot.Kt1,
            wheel_nm_per_a=robot.n2 * robot.Kt2,
        )

    def efforts(self, u1_a: float, u2_a: float, out: list[float] | None = None) -> list[float]:
        """The four joint efforts [N m] for arm and wheel currents [A] (filled into ``out``)."""
        per = (self.arm_nm_per_a * u1_a, self.wheel_nm_per_a * u2_a)
        if out is None or len(out) != 4:
            return [per[k] for k in self.kinds]
        for i, k in enumerate(self.kinds):
            out[i] = per[k]
        return out

    def currents(self, efforts: Sequence[float]) -> tuple[float, float] | None:
        """(u1, u2) [A] of four joint efforts [N m]: each pair's mean over n Kt.

        None if there are not exactly four values or one is not finite.
        """
        if len(efforts) != 4:
            return None
        sums = [0.0, 0.0]
        for k, tau in zip(self.kinds, efforts, strict=True):
            tau = float(tau)
            if not math.isfinite(tau):
                return None
            sums[k] += tau
        return 0.5 * sums[_ARM] / self.arm_nm_per_a, 0.5 * sums[_WHEEL] / self.wheel_nm_per_a


def _plain(value: Any) -> Any:
    """A parameter value as plain Python for a message (arrays become lists)."""
    if isinstance(value, str | bytes | bool | int | float) or value is None:
        return value
    try:
        return list(value)
    except TypeError:
        return value
