"""The one exception type that user-facing input problems raise.

The CLI turns an :class:`InputError` into a single ``error: ...`` line on stderr and exit status 2, so
every message must say where the problem is (file, line or element) and what was expected.
"""

from __future__ import annotations

from os import PathLike


class InputError(ValueError):
    """Bad user input: a malformed file, a missing field, an out-of-range option.

    Args:
        message: What was wrong and what was expected, as one sentence.
        path: The file the problem was found in, if any.
        where: A location inside the file, e.g. ``"line 12"`` or ``"<frame index=3>"``.
    """

    def __init__(self, message: str, *, path: str | PathLike[str] | None = None, where: str | None = None):
        self.message = message
        self.path = None if path is None else str(path)
        self.where = where
        super().__init__(self.__str__())

    def __str__(self) -> str:
        prefix = ""
        if self.path is not None:
            prefix = self.path + (f":{self.where}" if self.where else "") + ": "
        elif self.where:
            prefix = f"{self.where}: "
        return prefix + self.message
