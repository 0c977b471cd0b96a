"""The one exception type the command line turns into a one-line message and exit status 2."""


class InputError(Exception):
    """Bad input: a task file, a model, or a command-line value that cannot be used.

    The message is a single line that names what was wrong (the file, the key, the value and
    what was expected), ready to print after ``error:``.
    """
