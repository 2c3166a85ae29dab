"""Errors the command line turns into one clear line and exit status 2."""


class UsageError(ValueError):
    """Bad input or impossible configuration: reported as one line, exit status 2."""
