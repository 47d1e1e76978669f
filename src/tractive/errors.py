"""Errors raised for bad user input.

Every problem with something a user supplied (a vehicle file, a drive-cycle CSV, a
command-line value) is raised as :class:`InputError`, which names where the problem is
(file, row or line, field), what was found and what was expected. The CLI prints it as
one line and exits with status 2.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input, with its location.

    Parameters
    ----------
    message:
        What is wrong: what was found and what is expected.
    file:
        The file the input came from, if any.
    row:
        1-based row (CSV data row, counting the header as row 1) or line (TOML).
    field:
        Field path (``engine.idle_rpm``) or column name.
    """

    def __init__(self, message: str, *, file: str | None = None, row: int | None = None,
                 field: str | None = None, kind: str = "row"):
        self.message = message
        self.file = None if file is None else str(file)
        self.row = row
        self.field = field
        self.kind = kind
        super().__init__(self.__str__())

    def in_file(self, file) -> "InputError":
        """Name ``file`` as the error's file where it names none yet (the message follows)."""
        if self.file is None and file is not None:
            self.file = str(file)
        self.args = (str(self),)
        return self

    def __str__(self) -> str:  # one line, location first
        where = []
        if self.file:
            where.append(self.file)
        if self.row is not None:
            where.append(f"{self.kind} {self.row}")
        if self.field:
            where.append(f"field '{self.field}'")
        loc = ", ".join(where)
        return f"{loc}: {self.message}" if loc else self.message


class RunError(InputError):
    """A run that stopped for a reason outside the input (a worker died, the disk is full).

    The message says what happened and how to resume; the CLI prints it as one line and
    exits with status 1.
    """
