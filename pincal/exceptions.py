"""pincal's exceptions: one root, subclasses that carry their data and build their message.

The command line turns any :class:`PincalError` into one line on stderr and exit code 2.
"""

from __future__ import annotations

from collections.abc import Iterable


def _names(names: Iterable[str], limit: int = 40) -> str:
    names = list(names)
    shown = ", ".join(names[:limit])
    return shown + (f", ... ({len(names) - limit} more)" if len(names) > limit else "")


class PincalError(Exception):
    """Root of every error pincal raises on purpose."""


class FrameNotFound(PincalError, ValueError):
    """A frame name that the Pinocchio model does not have."""

    def __init__(self, name: str, frames: Iterable[str], role: str = "frame") -> None:
        self.name = name
        self.frames = list(frames)
        self.role = role
        super().__init__(f"{role} {name!r} is not a frame of the model; valid frames: {_names(self.frames)}")


class JointNotFound(PincalError, ValueError):
    """A joint name that the Pinocchio model does not have."""

    def __init__(self, name: str, joints: Iterable[str]) -> None:
        self.name = name
        self.joints = list(joints)
        super().__init__(f"joint {name!r} is not a joint of the model; valid joints: {_names(self.joints)}")


class RobotNotFound(PincalError, ValueError):
    """A robot name that neither pincal nor example-robot-data ships."""

    def __init__(self, name: str, robots: Iterable[str]) -> None:
        self.name = name
        self.robots = list(robots)
        super().__init__(f"unknown robot {name!r}; known robots: {_names(self.robots, 100)}")


class ChainError(PincalError, ValueError):
    """The frames or joints given do not form a serial chain pincal can model."""


class UnsupportedJoint(PincalError, ValueError):
    """A joint on the chain whose type a POE model cannot hold (e.g. spherical, free-flyer)."""

    def __init__(self, name: str, kind: str, reason: str) -> None:
        self.name = name
        self.kind = kind
        super().__init__(f"joint {name!r} ({kind}) is not supported on the chain: {reason}")


class InputError(PincalError, ValueError):
    """A file or value given by the user that pincal cannot use; the message names it."""


class FitRanOff(InputError):
    """A calibration whose estimate left any plausible range (kinematic errors beyond 1 km / 10 rad, or not finite)."""


class ShapeError(PincalError, ValueError):
    """An array argument of the wrong shape."""

    def __init__(self, what: str, expected: str, got: tuple[int, ...]) -> None:
        super().__init__(f"{what}: expected shape {expected}, got {got}")
