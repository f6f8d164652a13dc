"""The one exception type that kinpred raises for bad input.

The CLI turns it into a single line on stderr and exit code 2; library users catch it.
"""

from __future__ import annotations

from pathlib import Path


class KinpredError(Exception):
    """Bad input: a file, a value or an option that kinpred cannot use.

    ``str(error)`` is one line: ``"<path>:<line>: <message>"`` with the parts that are known.
    """

    def __init__(self, message: str, path: str | Path | None = None, line: int | None = None):
        self.message = message
        self.path = None if path is None else str(path)
        self.line = line
        super().__init__(str(self))

    def __str__(self) -> str:
        where = ""
        if self.path is not None:
            where = self.path + (f":{self.line}" if self.line is not None else "") + ": "
        return (where + self.message).replace("\n", " ")
