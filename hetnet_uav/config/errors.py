"""The one exception type every layer raises for a user's mistake."""


class UserError(Exception):
    """A mistake in the user's input (config, path, command). ``str(err)`` is one line
    that names the field or file and what is allowed; the CLI prints it without a
    traceback and exits non-zero."""
