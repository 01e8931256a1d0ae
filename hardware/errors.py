"""Errors raised by robot adapters; each carries a reason code the tree can act on."""


class HardwareError(Exception):
    """A robot adapter refused a command or faulted.

    ``reason`` is a short snake_case code (``joint_limits``, ``bad_trajectory``,
    ``connection_lost`` ...); the message is one line a user can act on.
    """

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


class SceneError(ValueError):
    """A scene name or scene file could not be turned into a scene."""
