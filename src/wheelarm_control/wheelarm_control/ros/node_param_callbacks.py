"""The controller node's parameters on the ROS side (rclpy): descriptors, callbacks.

:func:`descriptor` builds a parameter's ``ParameterDescriptor`` from its schema row
(:data:`wheelarm_control.node_params.SCHEMA`); :class:`ParameterCallbacks` is the part
of :class:`wheelarm_control.ros.node.ControllerNode` that declares the parameters, warns
about start-up values that go nowhere and validates then applies ``ros2 param set``
(pre-set: integers for doubles; on-set: validate the whole batch, change nothing;
post-set: apply atomically). The rules themselves are pure, in ``node_params``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.parameter import Parameter

from ..conventions import JointMap
from ..errors import ParamError
from ..node_params import (
    SCHEMA,
    build_runtime,
    coerce_integers,
    one_line,
    override_problem,
    params_file_warning,
    params_files,
    plain,
    unknown_parameter_warning,
)

if TYPE_CHECKING:  # (annotations only)
    from ..param_schema import ParamSpec

__all__ = ["ParameterCallbacks", "descriptor"]


def descriptor(name: str, spec: ParamSpec) -> ParameterDescriptor:
    """The parameter's descriptor from its schema row (``ros2 param describe`` shows it)."""
    desc = ParameterDescriptor(
        name=name, description=spec.describe(), read_only=spec.read_only, dynamic_typing=False
    )
    if spec.lo is not None and spec.hi is not None:
        rng = spec.range_text()
        if spec.kind == "int":
            desc.integer_range = [
                IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=0)
            ]
        else:  # a double, or each element of a double array
            desc.floating_point_range = [
                FloatingPointRange(from_value=spec.lo, to_value=spec.hi, step=0.0)
            ]
        each = "each element " if spec.kind == "floats" else ""
        desc.additional_constraints = (
            f"{each}in {rng}; an integer is accepted and converted to a double"
            if spec.kind in ("float", "floats")
            else f"in {rng}"
        )
    return desc


class ParameterCallbacks:
    """Mixin of the controller node (a ``LifecycleNode``): its parameters.

    Uses the node's ``_names`` (declared names, in schema order), ``_bad_overrides``
    (start-up values not applied: name -> reason), ``_pending`` (the candidate
    validated by the on-set callback), ``_rt`` (the configuration in force, None when
    unconfigured) and ``_joints``.
    """

    def _declare_parameters(self) -> None:
        """Declare every parameter of the schema with its range in the descriptor.

        Numbers are statically typed doubles: an integer is converted (at start-up here,
        later by :meth:`_on_pre_set_parameters`), anything else of another type is
        refused. A start-up value that cannot be declared (wrong type, out of range) is
        not applied: the default is declared, the reason is kept, and configure fails
        with it until the parameter is set to a valid value.
        """
        overrides = self._parameter_overrides
        for name, spec in SCHEMA.items():
            if name in overrides:
                value = coerce_integers(name, plain(overrides[name].value))
                problem = override_problem(name, value)
                if problem:
                    self._bad_overrides[name] = problem
                    del overrides[name]
                else:
                    overrides[name] = Parameter(name, value=value)
            try:
                self.declare_parameter(name, spec.default, descriptor(name, spec))
            except Exception as err:  # what the check above did not foresee
                self._bad_overrides[name] = f"controller.{name}: {one_line(str(err))}"
                overrides.pop(name, None)
                self.declare_parameter(name, spec.default, descriptor(name, spec))
            self._names.append(name)

    def _add_parameter_callbacks(self) -> None:
        """Register the pre-set, on-set and post-set callbacks."""
        self.add_pre_set_parameters_callback(self._on_pre_set_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_post_set_parameters)

    def _warn_start_values(self, args: list[str]) -> None:
        """WARN about start-up values that go nowhere: unknown names, files for other nodes."""
        log = self.get_logger()
        declared = set(self._parameters)
        for name in sorted(set(self._parameter_overrides) - declared):
            log.warn(unknown_parameter_warning(name, declared))
        fqn = self.get_fully_qualified_name()
        for path in params_files(args):
            text = params_file_warning(path, fqn, declared)
            if text:
                log.warn(text)

    def _on_pre_set_parameters(self, params: list[Parameter]) -> list[Parameter]:
        """An integer for a float parameter becomes the same double (``ros2 param set k1 3``)."""
        out = []
        for p in params:
            if p.name in SCHEMA and p.type_ in (
                Parameter.Type.INTEGER,
                Parameter.Type.INTEGER_ARRAY,
            ):
                value = coerce_integers(p.name, plain(p.value))
                p = Parameter(p.name, value=value) if value is not p.value else p
            out.append(p)
        return out

    def _values(self) -> dict[str, Any]:
        """Current values of the node's own parameters."""
        return {p.name: p.value for p in self.get_parameters(self._names)}

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a batch laid over the current values; change nothing here."""
        try:
            values = self._values()
            for p in params:
                if not p.name:  # rclpy would make a parameter of no name
                    raise ParamError("a parameter name cannot be empty")
                if (
                    p.name == "use_sim_time"
                    and self.lifecycle_state() == "active"
                    and p.value != self.get_parameter("use_sim_time").value
                ):
                    raise ParamError(
                        "use_sim_time cannot change while active (the control timer and "
                        "every timeout would jump to another time base): deactivate first"
                    )
                if p.name not in values:
                    continue  # use_sim_time and other Node parameters
                if p.type_ == Parameter.Type.NOT_SET:
                    raise ParamError(f"controller.{p.name}: cannot be unset")
                values[p.name] = p.value
            rt = build_runtime(values)
        except ParamError as err:
            self._pending = None
            return SetParametersResult(successful=False, reason=str(err))
        except Exception as err:
            self._pending = None
            return SetParametersResult(successful=False, reason=f"invalid parameters: {err!r}")
        self._pending = (rt, values)
        return SetParametersResult(successful=True)

    def _on_post_set_parameters(self, params: list[Parameter]) -> None:
        """Apply the validated candidate atomically (one assignment)."""
        for p in params:
            self._bad_overrides.pop(p.name, None)  # set to a valid value since
        pending, self._pending = self._pending, None
        if pending is None or self._rt is None:
            return  # unconfigured: configure reads the values
        rt = pending[0]
        if rt.joint_names != self._rt.joint_names:
            self._joints = JointMap(rt.joint_names)
        self._rt = rt
        changed = ", ".join(p.name for p in params)
        self.get_logger().info(f"parameters applied: {changed}")
