"""Errors raised on bad user input.

Every user-facing validation raises :class:`InputError` (a ``ValueError``) with a message that
names the field and says how to fix it. The CLI turns it into one line on stderr and exit code 2.
"""


class InputError(ValueError):
    """Bad user input: the message names the field and the fix."""


def require(condition: bool, message: str) -> None:
    """Raise :class:`InputError` with ``message`` unless ``condition`` holds."""
    if not condition:
        raise InputError(message)
