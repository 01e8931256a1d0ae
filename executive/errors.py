"""User-facing errors: one line saying what is wrong and what to do."""


class UserError(Exception):
    """Bad input from the user (a file, an argument, an instruction). The CLI prints it and exits 2."""
