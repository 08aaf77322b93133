"""The one error type that means "the user's input is wrong" (exit status 2)."""


class InputError(Exception):
    """Bad input: a scenario, map, task or option a person must fix.

    The message is one line that names the file, key or value and what is allowed.
    The command line prints it and exits with status 2; nothing else may.
    """
