"""Exceptions raised by the numeric core; each message names the fruit or field at fault.

printable() is how a name read from a file goes into a message.
"""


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

    ``blocked`` names those fruits; ``sip`` is SIP's whole account (an
    :class:`~iprompt_ros.planning.sip.SIPResult`).
    """

    def __init__(self, message: str, blocked: tuple[str, ...] = (), sip: object = None) -> None:
        super().__init__(message)
        self.blocked, self.sip = blocked, sip


class PlanError(IPrompError):
    """A plan was not made or not accepted.

    It was beyond its budget, failed numerically, or misses its via-points by more than the
    tolerance.
    """


# -- goals ----------------------------------------------------------------------------------------
# The result codes of control_msgs/action/FollowJointTrajectory (test_trajectory_goals checks them
# against the interface), here so that the controller's rules and the tools that print results need
# no ROS: one table of their names for every log line and report.
SUCCESSFUL = 0
INVALID_GOAL = -1
INVALID_JOINTS = -2
OLD_HEADER_TIMESTAMP = -3
PATH_TOLERANCE_VIOLATED = -4
GOAL_TOLERANCE_VIOLATED = -5

ERROR_NAMES: dict[int, str] = {SUCCESSFUL: 'SUCCESSFUL', INVALID_GOAL: 'INVALID_GOAL',
                               INVALID_JOINTS: 'INVALID_JOINTS',
                               OLD_HEADER_TIMESTAMP: 'OLD_HEADER_TIMESTAMP',
                               PATH_TOLERANCE_VIOLATED: 'PATH_TOLERANCE_VIOLATED',
                               GOAL_TOLERANCE_VIOLATED: 'GOAL_TOLERANCE_VIOLATED'}


class GoalError(IPrompError):
    """A trajectory or its tolerances are refused.

    The error carries ``error_code`` (one of the codes above) and ``error_string``.
    """

    def __init__(self, error_code: int, error_string: str) -> None:
        super().__init__(error_string)
        self.error_code = int(error_code)
        self.error_string = error_string


# -- names from files in messages -----------------------------------------------------------------
# A scene file, a bag or a parameter file can hold any text; printed raw, a newline in a fruit id
# forges a log line and a bidi override reorders what the reader sees. Every name that comes from a
# file reaches a terminal or a log through printable().
#: Unicode's bidirectional controls: embeddings, overrides, isolates and the marks.
BIDI_CONTROLS = frozenset('\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e'
                          '\u2066\u2067\u2068\u2069')
#: What printable() escapes: C0 controls, DEL, C1 controls, the bidi controls, and U+2028/U+2029
#: (str.splitlines() and some terminals break lines there).
UNPRINTABLE = frozenset(
    [chr(c) for c in range(0x20)] + ['\x7f'] + [chr(c) for c in range(0x80, 0xa0)]
    + sorted(BIDI_CONTROLS) + ['\u2028', '\u2029']
)
_NAMED = {'\n': '\\n', '\r': '\\r', '\t': '\\t'}
_ESCAPES = {ord(c): _NAMED.get(c, f'\\x{ord(c):02x}' if ord(c) < 0x100 else f'\\u{ord(c):04x}')
            for c in UNPRINTABLE}


def printable(text: object) -> str:
    r"""Return ``str(text)`` with its control and bidi characters escaped as in a Python literal.

    ``'a\n[ERROR] b'`` (a newline in it) prints as ``a\n[ERROR] b`` on one line; printable
    ASCII and other Unicode (accents, CJK) are unchanged. For display only: a backslash is not
    escaped.
    """
    return str(text).translate(_ESCAPES)


def first_unprintable(text: str) -> str | None:
    """Return the first character of ``text`` that :func:`printable` would escape, or None."""
    if text.isprintable():          # no control, format or separator character: the usual case
        return None
    return next((c for c in text if c in UNPRINTABLE), None)
