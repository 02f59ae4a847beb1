"""Subcommands of the `rebar` command; each module registers one subcommand."""


class CommandError(RuntimeError):
    """A command failed; the message is the one-line reason printed to the user."""
