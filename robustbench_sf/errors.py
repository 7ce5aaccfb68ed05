"""Errors a user can cause. The CLI prints them as one line and exits non-zero."""


class SfbenchError(Exception):
    """A user-facing error: bad input, missing file, corrupt data. Message is one line."""
