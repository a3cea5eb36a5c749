"""The study's errors, one module for all of them. The command line turns each into one
line and exit code 2.

NOTE: like `config.py`, this module imports only the standard library: the command line
(`jaxgait_cli.config_module`) loads both without the jaxgait package, before JAX.
"""

from __future__ import annotations

__all__ = ["ConfigError", "StudyError"]


class ConfigError(ValueError):
    """A bad study configuration (names the key and the value)."""


class StudyError(Exception):
    """A study cannot run as asked (unreadable checkpoint, folder locked by another run,
    output folder that cannot be made, a worker process of the exact stage that died)."""
