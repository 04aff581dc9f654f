"""The package's one exception base: every error conn_maint raises on purpose derives from it, so a
caller can tell "bad input or a failed run, reported in one line" from a bug (anything else)."""


class ConnMaintError(Exception):
    """A failure conn_maint reports to its user: its message is one line naming the problem."""


class BadInput(ConnMaintError):
    """Input the command cannot use (an argument, a path, a file, the environment): reported on
    one line, exit code 2, whatever layer finds it."""
