"""The one error type a user can act on. Every module's refusal (a bad spec, a taken directory, an
unreadable log, an engine that cannot start) is a NeuralpdError, so the command line maps them all in
one place: one line per problem on stderr, exit 2, no traceback.

`lines` are the lines to print. Errors about a part of a spec carry `fields`, (field, message) pairs,
and their lines are `field: message`; the caller that knows the spec's file puts its name in front.
"""


def one_line(text: str) -> str:
    """A message on one line: the lines of a multi-line one (a plugin's exception, say) joined by '; '."""
    parts = [part.strip() for part in str(text).splitlines() if part.strip()]
    return "; ".join(parts)


class NeuralpdError(Exception):
    """A problem in the user's input or files: `lines`, one per problem."""

    def __init__(self, lines: str | list[str] | tuple[str, ...] = ()):
        self.lines = [one_line(line) for line in ([lines] if isinstance(lines, str) else lines)]
        super().__init__("; ".join(self.lines))

    def __str__(self) -> str:
        return "; ".join(self.lines)


class SpecError(NeuralpdError):
    """A spec, or a file a spec is made from (a plant file, a bag's map), that cannot be used; .lines holds
    one `FILE: field: message` line per problem."""


class LogError(NeuralpdError, ValueError):
    """A logged run that cannot be read or used: a missing or malformed file, runs of two robots."""


class FieldError(NeuralpdError):
    """Problems with named fields of a spec: `fields` holds (field, message) pairs."""

    def __init__(self, fields: list[tuple[str, str]]):
        self.fields = [(f, one_line(m)) for f, m in fields]
        super().__init__([f"{f}: {m}" if f else m for f, m in self.fields])
