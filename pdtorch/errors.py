"""The errors a user can fix: one line on the command line and in Snakemake, exit status 2.

Anything else is a bug and keeps its traceback (``pdtorch -v`` shows one for these too).
"""

from __future__ import annotations


class UserError(Exception):
    """Bad input the user can fix (a config, an artifact, an input table); the message says how."""

    prefix = ""

    def one_line(self) -> str:
        """The message as the command line and the Snakefile print it."""
        text = " ".join(str(self).split())  # one line, whatever the message holds
        return f"{self.prefix}: {text}" if self.prefix else text


class ConfigError(UserError, ValueError):
    """A config key has a bad value; the message names the key."""

    prefix = "invalid config"


class InputError(UserError, ValueError):
    """An input file (e.g. an episode table) does not have the expected content."""


class NonFiniteError(UserError, FloatingPointError):
    """A system's model (or a derivation method) produced NaN or infinity; the message names
    the system, where (state, action, step) and which value."""

    prefix = "non-finite value"


def vector_text(values) -> str:
    """A vector for a one-line message, 6 significant digits: ``[0.5, nan, -1.25]``."""
    return "[" + ", ".join(f"{float(v):.6g}" for v in values) + "]"
