"""Exceptions the CLI turns into a one-line message and exit code 2."""


class ShimmyInputError(ValueError):
    """Bad user input (config, option, file): the message names the bad value."""
