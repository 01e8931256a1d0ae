"""User-facing errors: one line saying what is wrong and what to do; and the one line a bug is reported in."""
from __future__ import annotations

import traceback
from pathlib import Path


class UserError(Exception):
    """Bad input from the user (a file, an argument, an instruction). The CLI prints it and exits 2."""


def bug_line(exc: BaseException) -> str:
    """An unexpected exception in one line, with the place it was raised, for stderr and the event that reports it.

    The executive keeps running after a bug in one stage or one line, so a screenful of traceback per
    occurrence would bury what the user needs; the file and line say where to look.
    """
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    message = " ".join(str(exc).split())[:200]
    return f"{type(exc).__name__}: {message}{where}"
