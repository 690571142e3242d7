"""What each ``hrcsim`` command does, apart from how it is typed.

One module per command: compose and check the config (``configs``), run, write, print
what was written. A user's mistake is raised as ``hrcsim.errors.UserError``; only the
CLI (``hrcsim.cli``) turns it into a message and exit code 2.

May import every wing except the CLI.
"""
