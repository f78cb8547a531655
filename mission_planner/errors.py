"""Errors a user can cause and fix: the CLI turns them into one line and exit code 2."""

from __future__ import annotations


class InputError(Exception):
    """Bad input (a file, a field, a flag): the message names where it is."""


class ScenarioError(InputError):
    """A scenario file that cannot be used as written."""


class MissionFileError(InputError):
    """A mission file (.plan, WPL) that cannot be read."""
