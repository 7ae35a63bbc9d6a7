"""The one error type users see.

Anything that is the user's input being wrong (a file, a layer, a field) raises ``UserError`` with
a message that names it; the CLI prints the message and exits 1. Everything else is a bug and keeps
its traceback.
"""


class UserError(Exception):
    """Bad input: the message names the file, layer or field at fault."""
