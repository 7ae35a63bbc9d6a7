"""The one error type users see, and the one wording of what the machine ran out of.

Anything that is the user's input being wrong (a file, a layer, a field) raises ``UserError`` with
a message that names it; the CLI prints the message and exits 1. Everything else is a bug and keeps
its traceback.
"""


class UserError(Exception):
    """Bad input: the message names the file, layer or field at fault."""


def resource_message(exc: BaseException) -> str | None:
    """The one-line message of a failure the machine caused, not the input or the code (memory,
    a full disk), else None: the CLI prints it as an error, and so does a frame that failed in
    a worker."""
    import errno

    if isinstance(exc, MemoryError):
        return "out of memory (the input asks for more than this machine has)"
    if isinstance(exc, OSError) and exc.errno == errno.ENOSPC:
        where = f"{exc.filename}: " if exc.filename else ""
        return f"{where}no space left on the device"
    return None
