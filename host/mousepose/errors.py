"""Exceptions shared by the package.

``UserError`` is for mistakes a user can make on the command line or in an input file (a missing
port, a malformed rig file): the CLI prints its message on one line and exits non-zero, without
a traceback. Anything else that escapes is a bug and keeps its traceback.
"""


class UserError(Exception):
    """A problem with the user's input; ``exit_code`` is what the CLI exits with."""

    exit_code = 2

    def __init__(self, message: str, exit_code: int | None = None):
        super().__init__(message)
        if exit_code is not None:
            self.exit_code = exit_code
