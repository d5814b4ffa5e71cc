"""Helpers shared by the KVN message tests (test_tdm.py, test_oem.py).

The bad-input tests start from a valid file held as a list of lines and edit it by 1-based
line number with the edits below, then check that the reader's error is located.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from kiseki.errors import InputError

#: An edit of a file's lines.
Edit = Callable[[list[str]], list[str]]
#: A message reader (read_tdm, read_oem).
Reader = Callable[[Path], object]


def write_lines(path: Path, lines: list[str]) -> Path:
    """Write ``lines`` to ``path`` as UTF-8, one a line; return ``path``."""
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def set_line(number: int, text: str) -> Edit:
    """Replace line ``number`` by ``text``."""
    def edit(lines: list[str]) -> list[str]:
        out = list(lines)
        out[number - 1] = text
        return out
    return edit


def delete_lines(*numbers: int) -> Edit:
    """Delete the lines ``numbers`` (numbered as before the edit)."""
    def edit(lines: list[str]) -> list[str]:
        return [t for i, t in enumerate(lines, start=1) if i not in numbers]
    return edit


def insert_line(number: int, text: str) -> Edit:
    """Insert ``text`` so that it becomes line ``number``."""
    def edit(lines: list[str]) -> list[str]:
        return lines[: number - 1] + [text] + lines[number - 1:]
    return edit


def append_lines(*texts: str) -> Edit:
    """Add ``texts`` at the end."""
    def edit(lines: list[str]) -> list[str]:
        return list(lines) + list(texts)
    return edit


def chain(*edits: Edit) -> Edit:
    """Apply ``edits`` in turn."""
    def edit(lines: list[str]) -> list[str]:
        for e in edits:
            lines = e(lines)
        return lines
    return edit


def parametrize_bad_cases(cases: list[tuple]) -> pytest.MarkDecorator:
    """Parametrize ``edit, line, field, fragment`` over ``(id, edit, line, field, fragment)``."""
    return pytest.mark.parametrize(
        ("edit", "line", "field", "fragment"),
        [case[1:] for case in cases],
        ids=[case[0] for case in cases],
    )


def read_error(read: Reader, path: Path, match: str | None = None) -> InputError:
    """The :class:`InputError` that ``read(path)`` raises (its message matching ``match``)."""
    with pytest.raises(InputError, match=match) as info:
        read(path)
    return info.value


def assert_located(read: Reader, path: Path, line: int, field: str | None, fragment: str
                   ) -> InputError:
    """Check that ``read(path)`` fails at ``path:line`` in ``field`` with ``fragment``."""
    err = read_error(read, path)
    assert err.source == str(path)
    assert err.line == line
    assert err.field == field
    assert fragment in err.message
    assert str(err).startswith(f"{path}:{line}")
    assert path.name in str(err)
    return err
