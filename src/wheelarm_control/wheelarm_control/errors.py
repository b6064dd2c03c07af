"""Errors of wheelarm_control, one class per kind of failure."""


class WheelarmError(Exception):
    """Base class of every error raised by wheelarm."""


class ParamError(WheelarmError, ValueError):
    """A parameter is missing, unknown, of the wrong type or out of range.

    The message names the key, the value and the rule, e.g.
    ``"controller.lambda2 = 1.5: must be >= 2 (Proposition 1)"``.
    """


class ShapeError(WheelarmError, ValueError):
    """An array argument has the wrong shape or is not finite.

    The message names the argument, e.g. ``"q: expected (..., 3), got (4,)"``.
    """
