"""Errors that reach the user.

Every problem with what a user brings (a file, a field, a value) is raised as
:class:`InputError`. It names where the problem is and what was expected; the command line
prints it on one line and exits with code 2, with no traceback. An estimate that went
numerically wrong is a :class:`NumericalError` (a kind of :class:`InputError`: the data or
settings that led there are what to change); it names the epoch (UTC) and the sensors.
"""

from __future__ import annotations

from os import PathLike

#: Control characters as they would be written in Python text: an error is one line.
_ONE_LINE = {c: repr(chr(c))[1:-1] for c in (*range(0, 32), 127)}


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
        text = f"{prefix}: {self.message}" if prefix else self.message
        return text.translate(_ONE_LINE)  # a sensor id with a line break stays on one line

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


class NumericalError(InputError):
    """An estimate that cannot be trusted: a covariance that is not finite or not positive
    definite, an innovation covariance that cannot be inverted, a state that left the
    physical range. Names the epoch (UTC) and the sensors involved, and what to check.

    Parameters
    ----------
    message:
        What failed and what to check.
    t_s:
        Where it failed, seconds on the run's time frame (kept until the epoch is located).
    epoch_utc:
        The same epoch as an ISO 8601 UTC string, once known.
    sensors:
        The sensors involved: ids, or column indices before they are located.
    """

    def __init__(
        self,
        message: str,
        *,
        t_s: float | None = None,
        epoch_utc: str | None = None,
        sensors: tuple = (),
        source: str | PathLike[str] | None = None,
        field: str | None = None,
    ) -> None:
        self.t_s = t_s
        self.epoch_utc = epoch_utc
        self.sensors = tuple(sensors)
        super().__init__(message, source=source, field=field)

    def __str__(self) -> str:
        where = []
        if self.epoch_utc is not None:
            where.append(f"at {self.epoch_utc} UTC")
        elif self.t_s is not None:
            where.append(f"at t = {self.t_s:.3f} s")
        if self.sensors:
            label = "sensor" if len(self.sensors) == 1 else "sensors"
            where.append(f"{label} {', '.join(str(s) for s in self.sensors)}")
        text = self.message if not where else f"{', '.join(where)}: {self.message}"
        return str(InputError(text, source=self.source, field=self.field))

    def located(
        self,
        source: str | PathLike[str] | None = None,
        line: int | None = None,
        field: str | None = None,
    ) -> NumericalError:
        """A copy with the source or field filled in (keeps what is already known)."""
        return NumericalError(
            self.message, t_s=self.t_s, epoch_utc=self.epoch_utc, sensors=self.sensors,
            source=self.source if self.source is not None else source,
            field=self.field if self.field is not None else field)

    def at(self, epoch_utc: str | None, sensors: tuple = ()) -> NumericalError:
        """A copy with the UTC epoch and the sensor ids filled in."""
        return NumericalError(
            self.message, t_s=self.t_s, epoch_utc=epoch_utc,
            sensors=tuple(sensors) if sensors else self.sensors, source=self.source,
            field=self.field)
