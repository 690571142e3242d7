"""The one Markdown table writer of hrcsim: a DataFrame as a GitHub pipe table.

At the top of the package, beside ``stats``, so that both wings that write tables (``paper`` and
``userstudy``) may import it without importing each other. Its own writer rather than
``DataFrame.to_markdown``: that needs tabulate and pads every column to its widest cell, while
these tables are diffed and read in plain text with one ``|---|`` rule per column.

May import: pandas; nothing of hrcsim.
"""

from __future__ import annotations

import pandas as pd

RULE = "---"


def _cell(v) -> str:
    return str(v).replace("|", r"\|")


def markdown(df: pd.DataFrame, index: bool = False) -> str:
    """``df`` as a Markdown table: its column names as the header, one line per row, each cell as
    ``str`` (format numbers before); with ``index``, the index as the first column. No final newline."""
    if index:
        df = df.reset_index()
    lines = ["| " + " | ".join(_cell(c) for c in df.columns) + " |",
             "|" + f"{RULE}|" * len(df.columns)]
    lines += ["| " + " | ".join(_cell(v) for v in row) + " |" for row in df.itertuples(index=False, name=None)]
    return "\n".join(lines)
