"""The project's one user-facing error type, defined here because ``tasks`` depends on nothing
else of the project; ``mole_cli.errors`` re-exports it. The CLI edge turns it into a one-line
message and exit code 2."""


class MoleError(Exception):
    """A user-facing problem: bad input, a missing or broken file, an unknown choice.

    The message must be one line naming the problem and, where there are any, the valid choices.
    """

    exit_code: int = 2


def unknown_choice(kind: str, value: str, choices: "list[str] | tuple[str, ...]", where: str = "") -> MoleError:
    """Build the standard error for an unknown registry key (``where``: e.g. " for env 'cheetah'")."""
    return MoleError(f"unknown {kind} {value!r}{where}; valid choices: {', '.join(sorted(choices))}")
