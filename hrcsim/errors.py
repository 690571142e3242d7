"""The one exception type for a user's mistake (a bad key or value, a missing file, an
unusable sweep or report folder).

Every module raises ``UserError`` (or a subclass naming its wing) with a message that names the
key, the value and what is allowed; only the CLI turns it into a message on stderr and exit
code 2. Anything else that escapes is a bug in hrcsim and keeps its traceback.
"""

from __future__ import annotations


class UserError(ValueError):
    """A mistake in what the user asked for, reported as one line and exit code 2."""
