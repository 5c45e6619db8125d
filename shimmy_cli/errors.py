"""Exceptions the CLI turns into a one-line message and exit code 2."""


class ShimmyInputError(ValueError):
    """Bad user input (config, option, file): the message names the bad value."""


def plain(value) -> str:
    """A value as a user would type it: numpy scalars as plain numbers, strings quoted."""
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    return repr(value)


def no_file(path) -> str:
    """Why a path that is no regular file cannot be read: "is not a regular file" (a device, a
    fifo) or "does not exist"."""
    from pathlib import Path

    return "is not a regular file" if Path(path).exists() else "does not exist"


class UpstreamNotCurrent(ShimmyInputError):
    """An upstream stage's files are missing or stale and recomputing them was not allowed."""
