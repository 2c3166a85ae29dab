"""Errors the command line turns into one clear line and exit status 2."""


class UsageError(ValueError):
    """Bad input or impossible configuration: reported as one line, exit status 2."""

#: Exit status of a command that ran but has, for some mode, no valid estimate at all.
NO_VALID_ESTIMATE = 3
