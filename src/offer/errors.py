"""The project's one kind of input error: what the user gave cannot be used."""


class InputError(ValueError):
    """Input that cannot be used (a config value, a task, a file, a directory, an argument);
    the message names the problem. ``offer`` reports it on one line with exit status 2; any
    other exception is a bug and shows its traceback."""
