"""The fracref exception family.

Every error fracref raises on purpose derives from :class:`FracrefError`. Errors caused by the
user's input also derive from :class:`ValueError`, so ``except ValueError`` keeps working for
code that does not know fracref. Messages name the file, the element and what to do.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

__all__ = ["FracrefError", "InputError", "Interrupted", "LowresError", "not_a_file"]


class FracrefError(Exception):
    """Base class of every error fracref raises on purpose."""


class InputError(FracrefError, ValueError):
    """The input (a file, an array, an option) is at fault; the message says how to fix it."""


class Interrupted(KeyboardInterrupt):
    """The run was stopped by a signal (SIGINT = Ctrl-C, or SIGTERM); ``signum`` says which.

    A ``KeyboardInterrupt``, so ``except Exception`` never swallows it; the command line exits
    with ``128 + signum`` (130, 143).
    """

    def __init__(self, signum: int):
        import signal

        self.signum = int(signum)
        try:
            name = signal.Signals(self.signum).name
        except ValueError:
            name = f"signal {self.signum}"
        super().__init__(name)

    @property
    def exit_code(self) -> int:
        """The shell's code for a run ended by this signal."""
        return 128 + self.signum


def not_a_file(path: str | os.PathLike[str]) -> InputError:
    """The error for an input ``path`` that cannot be read as a file: it says whether it is
    missing, a folder or something else (a device, a socket)."""
    p = Path(path)
    if p.is_dir():
        return InputError(f"{p}: is a folder; give a file")
    if p.exists():
        return InputError(f"{p}: is not a regular file; give a file")
    return InputError(f"{p}: no such file")


class LowresError(InputError):
    """A low-resolution animation is invalid.

    ``problems`` lists every ``(key, message)`` found, most fundamental first; ``source`` is the
    file it came from, when there is one.
    """

    def __init__(self, problems: Sequence[tuple[str, str]], source: str | None = None):
        self.problems = [(str(k), str(m)) for k, m in problems]
        self.source = source
        super().__init__(self._message())

    @classmethod
    def from_problems(cls, problems: Iterable[tuple[str, str]]) -> LowresError:
        """Build from ``(key, message)`` pairs (the form ``fracref._core`` reports)."""
        return cls(list(problems))

    def with_source(self, source: str) -> LowresError:
        """The same problems, attributed to the file ``source``."""
        return LowresError(self.problems, source=source)

    def _message(self) -> str:
        if not self.problems:
            return "invalid low-res animation"
        where = f"{self.source}: " if self.source else ""
        key, msg = self.problems[0]
        more = len(self.problems) - 1
        tail = f" (and {more} more problem{'s' if more > 1 else ''})" if more else ""
        return f"{where}{key}: {msg}{tail}"
