"""Subcommands: each module defines ``command``, a click command.

Modules here import only click (and the standard library) at the top; everything heavy is imported
inside the command function, so that listing the commands for ``--help`` costs milliseconds.
"""
