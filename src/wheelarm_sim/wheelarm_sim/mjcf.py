"""The robot as MJCF (MuJoCo's XML), generated from the robot file; the state mapping.

Pure: builds text with :mod:`xml.etree.ElementTree` and never imports mujoco (the
stepper that loads the text is :mod:`wheelarm_sim.mujoco_plant`). docs/MUJOCO.md
explains every choice; in short:

* **Planar base.** MuJoCo has no "pitch about the rear axle" root: the body is a free
  body in the x-z plane, three joints on it in this order: ``base_x`` (slide along the
  floor, +x forward), ``base_z`` (slide, +z up) and ``pitch`` (hinge about +y). The
  body's frame origin is the rear-wheel axle (at height r when base_z = 0), so the hinge
  turns about the axle and ``pitch`` is q1 (same sign: +y right-hand, q1 > 0 tips the
  body's z axis towards +x, as in :mod:`wheelarm_control.conventions`).
* **Bodies, Table I exactly.** The body (m1, J1, COG at l1 along its z axis), two rear
  wheels (m2, J2 each, on the axle; hinges ``wheel_left``/``wheel_right`` relative to the
  body: the encoder angle q2 - q1), two arms (m3, J3 each, hinged at the axle,
  ``arm_left``/``arm_right`` = q3 relative to the body, COG at l2 and length L along the
  arm, which lies along the body's z axis at q3 = 0) and two front wheels (m4, J4 each,
  at the arm tips, radius r, hinges ``front_left``/``front_right``). Explicit
  ``<inertial>``: the collision shapes carry no mass. Only I_yy enters the planar motion;
  the other two principal moments are set equal to it (a valid inertia).
* **Front wheels belted to the rear wheels.** M22 of Eq. (1) holds 2 J4 and M11 none:
  the front wheels turn with the absolute rate dq2 of the rear wheels (a 1:1 belt
  through the arm). A fixed tendon ``belt_*`` = front - wheel + arm is held at 0 by an
  equality constraint.
* **Drives.** Torque actuators ``tau = n Kt i`` with i the current [A] as ``ctrl``
  (gear n Kt, ctrlrange +-i_max from the controller's current limits). ``drives="paper"``
  applies E of Eq. (1) as printed (MODEL.md, reading note iii) through fixed-tendon
  transmissions: the wheel motor between arm and wheel (``wheel - arm``) and the arm
  motor on ``arm - pitch``, which is the body-arm torque plus -n1 Kt1 i on the body from
  the ground (E's first column is not that of a motor between body and arm).
  ``drives="physical"``: each motor between the two parts it joins (the arm motor on
  ``arm``, the wheel motor on ``wheel``, relative to the body): E = [[0, -E2], [0, E2],
  [E1, 0]].
* **Floor and rolling.** A plane at z = 0. ``rolling="contact"``: the rear wheels
  (cylinders of radius r) roll on it with Coulomb friction; ``rolling="constraint"``: the
  paper's rolling without slip as equality constraints (tendon ``roll_*`` = x - r pitch
  - r wheel held at 0, base_z held at 0) and no wheel contact. The body (a box whose
  faces are r from the axle, so that lying at q1 = +-90 deg it rests on the floor with
  the axle at wheel height; its own friction ``body_friction``) and the front wheels
  (cylinders of radius r) touch the floor unless switched off (``body_contact``,
  ``front_contact``). Robot parts never touch
  each other (contype 0, conaffinity 1; the floor contype 1, conaffinity 0).

The mapping between MuJoCo's joints and the project's state is :func:`project_state`
and :func:`joint_state`, on name -> value mappings (the stepper reads the addresses by
name).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

from wheelarm_control.conventions import q2_from_wheel_encoders, q3_from_arm_encoders
from wheelarm_control.errors import ParamError
from wheelarm_control.params import ControllerParams, RobotParams

__all__ = [
    "ACTUATORS",
    "BODY_HALF_WIDTH_M",
    "JOINTS",
    "MjcfOptions",
    "joint_state",
    "project_state",
    "robot_mjcf",
]

#: The joints of the generated model, in MuJoCo's qpos order (depth-first, XML order).
JOINTS: tuple[str, ...] = (
    "base_x", "base_z", "pitch",
    "wheel_left", "wheel_right", "arm_left", "front_left", "arm_right", "front_right",
)  # fmt: skip

#: The actuators, each driven by the current [A] of its motor: arm (u1), wheel (u2).
ACTUATORS: tuple[str, ...] = ("arm_left", "arm_right", "wheel_left", "wheel_right")

# Geometry the robot file does not give (collision and looks only, no mass): lateral
# offsets of the parts from the plane of symmetry, and widths [m].
BODY_HALF_WIDTH_M = 0.15
"""Half-width of the body box [m]; its other sizes come from r and l1."""
_WHEEL_HALF_WIDTH_M = 0.03
_WHEEL_Y_M = BODY_HALF_WIDTH_M + 0.04
_ARM_Y_M = _WHEEL_Y_M + 0.06
_ARM_RADIUS_M = 0.02

_SIDES = (("left", 1.0), ("right", -1.0))


@dataclass(frozen=True, slots=True)
class MjcfOptions:
    """What the generated model is: drives, rolling, contacts, solver.

    Attributes
    ----------
    i_max_arm_a, i_max_wheel_a : float
        Current limits [A] of the arm and wheel drives: the actuators' ctrlrange; inf =
        none. :meth:`from_controller` takes them from the controller parameters.
    drives : "paper" or "physical"
        E of Eq. (1) as printed, or each motor between the parts it joins (module doc).
    rolling : "contact" or "constraint"
        Rear wheels rolling on the floor with friction, or held to x = r q2 exactly.
    body_contact, front_contact : bool
        Whether the body and the front wheels touch the floor.
    friction : float
        Sliding friction coefficient of the wheels on the floor [-], > 0.
    body_friction : float or None
        The body's on the floor [-], >= 0 (0: a free skid); None = ``friction``.
    timestep_s : float
        MuJoCo's step [s], > 0.
    integrator : str
        MuJoCo's integrator: "RK4" (as the numpy plant), "implicitfast", "Euler".
    arm_damping_nms, wheel_damping_nms : float
        Viscous damping [N m s/rad] of each arm joint and of each rear and front wheel
        joint (bearing and gear losses the model leaves out), >= 0; 0 = none (the
        model's assumption).
    tie_sides : bool
        Hold the right arm and wheel to the left ones (joint equalities): the planar
        robot of the model, left and right alike. Without it the arms' antisymmetric
        mode (each upright arm an inverted pendulum on the same current) is unstable
        and grows from the contacts' asymmetry until one arm falls forward and the
        other back (the controller sees only their mean).
    """

    i_max_arm_a: float = math.inf
    i_max_wheel_a: float = math.inf
    drives: Literal["paper", "physical"] = "paper"
    rolling: Literal["contact", "constraint"] = "contact"
    body_contact: bool = True
    front_contact: bool = True
    friction: float = 1.0
    body_friction: float | None = None
    timestep_s: float = 1e-3
    integrator: Literal["RK4", "implicitfast", "implicit", "Euler"] = "RK4"
    arm_damping_nms: float = 0.0
    wheel_damping_nms: float = 0.0
    tie_sides: bool = True

    def __post_init__(self) -> None:
        for name in ("arm_damping_nms", "wheel_damping_nms"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ParamError(f"mjcf.{name} = {v!r}: must be finite and >= 0")
        for name in ("i_max_arm_a", "i_max_wheel_a"):
            if not getattr(self, name) > 0.0:
                raise ParamError(f"mjcf.{name} = {getattr(self, name)!r}: must be > 0 (inf = none)")
        for name in ("friction", "timestep_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ParamError(f"mjcf.{name} = {v!r}: must be finite and > 0")
        bf = self.body_friction
        if bf is not None and not (math.isfinite(bf) and bf >= 0.0):
            raise ParamError(f"mjcf.body_friction = {bf!r}: must be finite and >= 0")
        choices = {
            "drives": ("paper", "physical"),
            "rolling": ("contact", "constraint"),
            "integrator": ("RK4", "implicitfast", "implicit", "Euler"),
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ParamError(
                    f"mjcf.{name} = {getattr(self, name)!r}: must be one of {', '.join(allowed)}"
                )

    @classmethod
    def from_controller(cls, ctrl: ControllerParams, **kw: object) -> MjcfOptions:
        """Options with the controller's current limits (i_max_arm_a, i_max_wheel_a)."""
        return cls(i_max_arm_a=ctrl.i_max_arm_a, i_max_wheel_a=ctrl.i_max_wheel_a, **kw)  # type: ignore[arg-type]

    @classmethod
    def idealised(cls, **kw: object) -> MjcfOptions:
        """Where the paper's model holds: exact rolling, no body or front-wheel contact."""
        base: dict[str, object] = {
            "rolling": "constraint",
            "body_contact": False,
            "front_contact": False,
        }
        base.update(kw)
        return cls(**base)  # type: ignore[arg-type]


def _f(*values: float) -> str:
    """Numbers as MJCF text, exactly (repr round-trips a float)."""
    return " ".join(repr(float(v)) for v in values)


def _sub(parent: ET.Element, tag: str, **attrs: str) -> ET.Element:
    return ET.SubElement(parent, tag, attrs)


def _inertial(parent: ET.Element, pos_z: float, mass: float, j_yy: float) -> None:
    # planar motion about +y: only I_yy acts; equal principal moments are a valid inertia
    _sub(
        parent, "inertial", pos=_f(0.0, 0.0, pos_z), mass=_f(mass), diaginertia=_f(j_yy, j_yy, j_yy)
    )


def _contact(on: bool) -> dict[str, str]:
    return {"contype": "0", "conaffinity": "1" if on else "0"}


def robot_mjcf(robot: RobotParams, options: MjcfOptions | None = None) -> str:
    """The MJCF text of the robot on a floor.

    Parameters
    ----------
    robot : RobotParams
        Masses, inertias, lengths, wheel radius and motor constants (Table I).
    options : MjcfOptions or None
        None = :class:`MjcfOptions` defaults (the paper's drives, contacts on, no
        current limits).

    Returns
    -------
    str
        A complete MJCF document; ``mujoco.MjModel.from_xml_string`` loads it. Joint
        order :data:`JOINTS`, actuators :data:`ACTUATORS`; every joint at 0 is the
        upright pose with the axle at height r and the arms along the body.
    """
    o = options or MjcfOptions()
    r = robot.r
    root = ET.Element("mujoco", model="wheelarm")
    _sub(root, "compiler", angle="radian", autolimits="true")
    _sub(
        root,
        "option",
        timestep=_f(o.timestep_s),
        integrator=o.integrator,
        gravity=_f(0.0, 0.0, -robot.g),
    )
    default = _sub(root, "default")
    # contacts and equalities stiff against the 1 ms step (time constant two steps)
    solref = _f(2.0 * o.timestep_s, 1.0)
    # MuJoCo takes the larger friction of a pair: the floor has none, each part its own
    _sub(default, "geom", friction=_f(o.friction, 0.0, 0.0), condim="3", solref=solref)
    _sub(default, "equality", solref=solref, solimp=_f(0.9999, 0.9999, 0.001, 0.5, 2.0))
    _sub(default, "joint", damping="0", armature="0", frictionloss="0")

    world = _sub(root, "worldbody")
    _sub(
        world,
        "geom",
        name="floor",
        type="plane",
        size=_f(0.0, 0.0, 1.0),
        friction=_f(0.0, 0.0, 0.0),
        contype="1",
        conaffinity="0",
    )
    body = _sub(world, "body", name="body", pos=_f(0.0, 0.0, r))
    _sub(body, "joint", name="base_x", type="slide", axis="1 0 0")
    _sub(body, "joint", name="base_z", type="slide", axis="0 0 1")
    _sub(body, "joint", name="pitch", type="hinge", axis="0 1 0")
    _inertial(body, robot.l1, robot.m1, robot.J1)
    # faces r from the axle: lying at q1 = +-90 deg the body rests on the floor with the
    # axle at wheel height; along its z axis from the axle to 2 l1 (COG in the middle)
    _sub(
        body,
        "geom",
        name="body",
        type="box",
        pos=_f(0.0, 0.0, robot.l1),
        size=_f(r, BODY_HALF_WIDTH_M, robot.l1),
        friction=_f(o.friction if o.body_friction is None else o.body_friction, 0.0, 0.0),
        **_contact(o.body_contact),
    )
    wheel_floor = o.rolling == "contact"
    for side, sign in _SIDES:
        w = _sub(body, "body", name=f"wheel_{side}", pos=_f(0.0, sign * _WHEEL_Y_M, 0.0))
        _sub(
            w, "joint", name=f"wheel_{side}", type="hinge", axis="0 1 0",
            damping=_f(o.wheel_damping_nms),
        )  # fmt: skip
        _inertial(w, 0.0, robot.m2, robot.J2)
        _sub(
            w,
            "geom",
            name=f"wheel_{side}",
            type="cylinder",
            size=_f(r, _WHEEL_HALF_WIDTH_M),
            zaxis="0 1 0",
            **_contact(wheel_floor),
        )
    for side, sign in _SIDES:
        a = _sub(body, "body", name=f"arm_{side}", pos=_f(0.0, sign * _ARM_Y_M, 0.0))
        _sub(
            a, "joint", name=f"arm_{side}", type="hinge", axis="0 1 0",
            damping=_f(o.arm_damping_nms),
        )  # fmt: skip
        _inertial(a, robot.l2, robot.m3, robot.J3)
        _sub(
            a,
            "geom",
            name=f"arm_{side}",
            type="capsule",
            fromto=_f(0.0, 0.0, 0.0, 0.0, 0.0, robot.L),
            size=_f(_ARM_RADIUS_M),
            **_contact(False),  # the front wheel reaches the floor first
        )
        f = _sub(a, "body", name=f"front_{side}", pos=_f(0.0, 0.0, robot.L))
        _sub(
            f, "joint", name=f"front_{side}", type="hinge", axis="0 1 0",
            damping=_f(o.wheel_damping_nms),
        )  # fmt: skip
        _inertial(f, 0.0, robot.m4, robot.J4)
        _sub(
            f,
            "geom",
            name=f"front_{side}",
            type="cylinder",
            size=_f(r, _WHEEL_HALF_WIDTH_M),
            zaxis="0 1 0",
            **_contact(o.front_contact),
        )

    tendons = _sub(root, "tendon")
    equality = _sub(root, "equality")
    for side, _ in _SIDES:
        # the belt: front wheel absolute angle (pitch + arm + front) = rear's (pitch + wheel)
        belt = _sub(tendons, "fixed", name=f"belt_{side}")
        for joint, coef in ((f"front_{side}", 1.0), (f"wheel_{side}", -1.0), (f"arm_{side}", 1.0)):
            _sub(belt, "joint", joint=joint, coef=_f(coef))
        _sub(equality, "tendon", name=f"belt_{side}", tendon1=f"belt_{side}")
    if o.tie_sides:
        for kind in ("arm", "wheel"):
            _sub(
                equality, "joint", name=f"{kind}_sides", joint1=f"{kind}_right",
                joint2=f"{kind}_left", polycoef=_f(0.0, 1.0, 0.0, 0.0, 0.0),
            )  # fmt: skip
    if o.rolling == "constraint":
        for side, _ in _SIDES:
            roll = _sub(tendons, "fixed", name=f"roll_{side}")  # x - r (q1 + wheel) = x - r q2
            for joint, coef in (("base_x", 1.0), ("pitch", -r), (f"wheel_{side}", -r)):
                _sub(roll, "joint", joint=joint, coef=_f(coef))
            _sub(equality, "tendon", name=f"roll_{side}", tendon1=f"roll_{side}")
        _sub(equality, "joint", name="axle_height", joint1="base_z")
    if o.drives == "paper":
        for side, _ in _SIDES:
            arm = _sub(tendons, "fixed", name=f"arm_drive_{side}")  # E column 1: [-E1, 0, E1]
            _sub(arm, "joint", joint="pitch", coef=_f(-1.0))
            _sub(arm, "joint", joint=f"arm_{side}", coef=_f(1.0))
            wheel = _sub(tendons, "fixed", name=f"wheel_drive_{side}")  # [-E2, E2, -E2]
            _sub(wheel, "joint", joint=f"wheel_{side}", coef=_f(1.0))
            _sub(wheel, "joint", joint=f"arm_{side}", coef=_f(-1.0))

    act = _sub(root, "actuator")
    for kind, gear, i_max in (
        ("arm", robot.n1 * robot.Kt1, o.i_max_arm_a),
        ("wheel", robot.n2 * robot.Kt2, o.i_max_wheel_a),
    ):
        for side, _ in _SIDES:
            target = (
                {"tendon": f"{kind}_drive_{side}"}
                if o.drives == "paper"
                else {"joint": f"{kind}_{side}"}
            )
            limits = {"ctrlrange": _f(-i_max, i_max)} if math.isfinite(i_max) else {}
            _sub(act, "motor", name=f"{kind}_{side}", gear=_f(gear), **target, **limits)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


def project_state(
    pos: Mapping[str, float], vel: Mapping[str, float]
) -> tuple[float, float, float, float, float, float]:
    """The project's state (q1, q2, q3 [rad], dq1, dq2, dq3 [rad/s]) from MuJoCo's joints.

    q1 = pitch; q2 = q1 + the mean rear-wheel angle relative to the body (what the
    encoders read, :func:`~wheelarm_control.conventions.q2_from_wheel_encoders`); q3 = the
    mean arm angle; the rates likewise.
    """
    q1, dq1 = pos["pitch"], vel["pitch"]
    return (
        q1,
        q2_from_wheel_encoders(pos["wheel_left"], pos["wheel_right"], q1),
        q3_from_arm_encoders(pos["arm_left"], pos["arm_right"]),
        dq1,
        q2_from_wheel_encoders(vel["wheel_left"], vel["wheel_right"], dq1),
        q3_from_arm_encoders(vel["arm_left"], vel["arm_right"]),
    )


def joint_state(
    x: tuple[float, ...] | list[float], r_m: float
) -> tuple[dict[str, float], dict[str, float]]:
    """MuJoCo's joint positions and velocities for the project's state x (6 values).

    The robot's position is r q2 (rolling without slip from x = 0 at q2 = 0), the axle
    at wheel height (base_z = 0), left and right alike, the front wheels on their belt.
    """
    q1, q2, q3, dq1, dq2, dq3 = (float(v) for v in x)
    out: list[dict[str, float]] = []
    for q, a, b in ((q1, q2, q3), (dq1, dq2, dq3)):
        wheel = a - q  # the encoder: relative to the body
        d = {"base_x": r_m * a, "base_z": 0.0, "pitch": q}
        for side, _ in _SIDES:
            d[f"wheel_{side}"] = wheel
            d[f"arm_{side}"] = b
            d[f"front_{side}"] = wheel - b  # belt: pitch + arm + front = pitch + wheel
        out.append(d)
    return out[0], out[1]
