"""Error types. A `UserError` is the user's mistake: the CLI prints its one-line
message and exits with code 2, never a traceback."""


class UserError(Exception):
    """A mistake in the user's input (scene file, command line)."""

    exit_code = 2


class SceneError(UserError):
    """A scene key is missing, unknown, of the wrong type or out of range.

    `key` is the dotted key path (``rod.nodes``); the message names the key,
    what was expected and the value given.
    """

    def __init__(self, key: str, message: str):
        self.key = key
        self.errors = [self]
        super().__init__(f"{key}: {message}" if key else message)

    @classmethod
    def combine(cls, errors: list["SceneError"]) -> "SceneError":
        """One error reporting several: `errors` holds them all, the message has
        one line each, `key` is the first one's."""
        if len(errors) == 1:
            return errors[0]
        exc = cls(errors[0].key, "")
        exc.errors = list(errors)
        exc.args = ("\n".join(str(e) for e in errors),)
        return exc

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class BlowUpError(RuntimeError):
    """The integration became unphysical (NaN, edge-length or energy growth)."""

    exit_code = 3
