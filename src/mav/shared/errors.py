"""Errors a user can cause: the CLI prints them as one line and exits non-zero."""


class MavError(Exception):
    """A problem with the user's input (file, option, configuration), stated in one line."""
