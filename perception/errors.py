"""Errors raised by perception; each carries a reason code the tree can act on."""


class PerceptionError(Exception):
    """A perception step failed or was given bad input.

    ``reason`` is a short snake_case code (``no_object_at_point``,
    ``target_not_found``, ``no_depth``, ``bad_weights`` ...); the message is one
    line naming the file or input and what is wrong.
    """

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason
