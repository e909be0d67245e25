"""Errors the CLI reports as a single line."""


class HilError(Exception):
    """A user-facing error: bad input, missing bus, stale frame, unknown scenario."""
