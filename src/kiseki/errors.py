"""Errors that reach the user.

Every problem with what a user brings (a file, a field, a value) is raised as
:class:`InputError`. It names where the problem is and what was expected; the command line
prints it on one line and exits with code 2, with no traceback.
"""

from __future__ import annotations

from os import PathLike


class InputError(ValueError):
    """Bad user input: names the source (file), the place in it (line, field) and the fault.

    Parameters
    ----------
    message:
        What is wrong and what was expected.
    source:
        The file (or other named input) the fault is in.
    line:
        1-based line number in ``source``, where known.
    field:
        Name of the field or keyword at fault, where known.
    """

    def __init__(
        self,
        message: str,
        *,
        source: str | PathLike[str] | None = None,
        line: int | None = None,
        field: str | None = None,
    ) -> None:
        self.message = message
        self.source = None if source is None else str(source)
        self.line = line
        self.field = field
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = []
        if self.source is not None:
            where.append(self.source if self.line is None else f"{self.source}:{self.line}")
        elif self.line is not None:
            where.append(f"line {self.line}")
        if self.field is not None:
            where.append(f"field '{self.field}'")
        prefix = ", ".join(where)
        return f"{prefix}: {self.message}" if prefix else self.message

    def located(
        self,
        source: str | PathLike[str] | None = None,
        line: int | None = None,
        field: str | None = None,
    ) -> InputError:
        """A copy with missing location parts filled in (keeps what is already known)."""
        return InputError(
            self.message,
            source=self.source if self.source is not None else source,
            line=self.line if self.line is not None else line,
            field=self.field if self.field is not None else field,
        )
