"""The command line's argument parser: usage errors as one line, like every other error."""

from __future__ import annotations

import argparse
from typing import NoReturn

#: Exit status of a usage error (argparse's, and the CLI's for any bad input).
EXIT_USAGE = 2


class Parser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` whose usage errors (an unknown option, a bad value, a
    missing argument) print one line, ``focalnav: error: <command>: <message> (see '<command>
    --help')``, and exit 2, instead of the usage block and argparse's own error line. The
    sub-command parsers made by :meth:`add_subparsers` are of this class too."""

    def error(self, message: str) -> NoReturn:
        command = self.prog.removeprefix("focalnav").strip()
        where = f"{command}: " if command else ""
        text = " ".join(message.split())
        self.exit(EXIT_USAGE, f"focalnav: error: {where}{text} (see '{self.prog} --help')\n")
