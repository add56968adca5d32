"""The harness's expected errors: what a user or the machine did, not a bug.

Every error the harness raises on purpose (a config, a folder, a plug-in, a report, a cluster
that cannot be used) is a `UserError`, and also the built-in kind it always was (`ConfigError`
is a ValueError, `FolderError` a RuntimeError), so that code catching those goes on working.
The command line prints a `UserError` as one line; anything else keeps its traceback, as a
bug to report.
"""


class UserError(Exception):
    """A failure of the user's input or the machine's state, said in one line."""
