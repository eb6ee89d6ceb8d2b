"""Exceptions raised by the numeric core; each message names the fruit or field at fault."""


class IPrompError(ValueError):
    """Base class of every error the core raises on bad input."""


class ParameterError(IPrompError):
    """A parameter is out of its range or inconsistent with another one."""


class ShapeError(IPrompError):
    """An array does not have the shape the function documents."""


class SceneError(IPrompError):
    """A scene or a fruit in it is invalid (NaN coordinates, no fruits, bad stem, ...)."""


class TargetError(IPrompError):
    """The requested target is not in the scene, or not ripe."""


class WorkspaceError(IPrompError):
    """A point the plan must pass through is outside the arm's reach."""


class NotPickableError(IPrompError):
    """The target cannot be picked cleanly: some fruit in the funnel's way cannot be pushed clear.

    ``blocked`` names those fruits; ``sip`` is SIP's whole account (an :class:`~iprompt_ros.sip.SIPResult`).
    """

    def __init__(self, message: str, blocked: tuple[str, ...] = (), sip: object = None) -> None:
        super().__init__(message)
        self.blocked, self.sip = blocked, sip


class PlanError(IPrompError):
    """A plan was not made or not accepted: beyond its budget, a numerical failure, or it misses its
    via-points by more than the tolerance."""
