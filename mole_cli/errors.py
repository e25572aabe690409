"""The one project error type (defined in :mod:`tasks.errors`, which depends on nothing). The CLI
edge turns it into a one-line message and exit code 2."""

from tasks.errors import MoleError, unknown_choice

__all__ = ["MoleError", "unknown_choice"]
