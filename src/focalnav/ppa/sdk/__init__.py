"""The SCAMP-5d SDK's kernel language in and out of focalnav.

- :func:`parse_program` / :func:`run_program`: run a user's SDK kernel (the macro language of
  JSS's ``examples/scamp5/*.txt``) on focalnav's chip at any error level, with the SDK's
  micro-operation counts and so a chip-time estimate (:mod:`focalnav.ppa.sdk.interpreter`).
- :func:`export_kernel`: the instruction stream a registered focalnav kernel issues, written
  as SDK kernel-language text (:mod:`focalnav.ppa.sdk.export`).
"""

from focalnav.ppa.sdk.interpreter import MACROS, SdkRunResult, check_program, run_program
from focalnav.ppa.sdk.parser import Program, Statement, parse_program

__all__ = ["MACROS", "Program", "SdkRunResult", "Statement", "check_program", "parse_program",
           "run_program"]
