"""Parser of the SCAMP-5d SDK kernel language (the text form JSS's ``examples/scamp5/*.txt`` use).

A program is one statement per line: ``name(arg, arg, ...)`` with an optional ``;``; ``//``
comments, blank lines and a trailing ``;`` are accepted. Arguments are register names,
directions (``north``, ``east``, ``south``, ``west``, combinable with ``|`` where a direction
set is taken), integers or ``true``/``false``. The parser only checks the syntax; which macros
exist and what arguments they take is the interpreter's business
(:mod:`focalnav.ppa.sdk.interpreter`), which reports errors with the same file, line and column.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from focalnav.core.errors import InputError

_STATEMENT = re.compile(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*\((.*)\)\s*;?\s*$")
_ARG = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\s*\|\s*[A-Za-z_][A-Za-z0-9_]*)*|[-+]?\d+")


@dataclass(frozen=True)
class Argument:
    """One argument as written: its text and 1-based column in the line."""

    text: str
    column: int


@dataclass(frozen=True)
class Statement:
    """One macro call: name, arguments, 1-based line and column of the name."""

    name: str
    args: tuple[Argument, ...]
    line: int
    column: int


@dataclass(frozen=True)
class Program:
    """A parsed kernel: its statements in order and the file name errors are reported against."""

    statements: tuple[Statement, ...]
    source: str = "<kernel>"


def kernel_error(source: str, line: int, column: int, message: str) -> InputError:
    """The error of a kernel file, located ``FILE:LINE:COL: message``."""
    return InputError(f"{source}:{line}:{column}: {message}")


def _strip_comment(text: str) -> str:
    cut = text.find("//")
    return text if cut < 0 else text[:cut]


def parse_program(text: str, *, source: str = "<kernel>") -> Program:
    """Parse kernel-language ``text``; ``source`` names the file in error messages.

    Raises
    ------
    InputError
        ``FILE:LINE:COL: ...`` for a line that is not one ``name(args)`` call or an argument
        that is not a name, a direction set or an integer.
    """
    if not isinstance(text, str):
        raise InputError(f"{source}: kernel text must be a string, got {type(text).__name__}")
    statements = []
    for number, raw in enumerate(text.splitlines(), start=1):
        body = _strip_comment(raw)
        if not body.strip():
            continue
        m = _STATEMENT.match(body)
        if m is None:
            column = len(body) - len(body.lstrip()) + 1
            raise kernel_error(source, number, column,
                               f"expected one macro call 'name(arg, ...)', got {body.strip()!r}")
        name = m.group(1)
        inner = m.group(2)
        start = m.start(2)
        args: list[Argument] = []
        if inner.strip():
            pos = 0
            for piece in inner.split(","):
                col = start + pos + (len(piece) - len(piece.lstrip())) + 1
                token = piece.strip()
                if not token or _ARG.fullmatch(token) is None:
                    raise kernel_error(source, number, col,
                                       f"{name}: bad argument {token!r} (a register, direction or integer)")
                args.append(Argument(re.sub(r"\s+", "", token), col))
                pos += len(piece) + 1
        statements.append(Statement(name, tuple(args), number, m.start(1) + 1))
    return Program(tuple(statements), source)
