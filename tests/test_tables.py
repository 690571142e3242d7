"""hrcsim.tables: the one Markdown table writer, and the tables written through it."""

from __future__ import annotations

import numpy as np
import pandas as pd

from hrcsim import tables


def test_markdown_writes_a_pipe_table():
    df = pd.DataFrame([["a", 1.5], ["b|c", np.nan]], columns=["name", "paper"])
    assert tables.markdown(df) == "| name | paper |\n|---|---|\n| a | 1.5 |\n| b\\|c | nan |"


def test_markdown_keeps_repeated_column_names_and_the_index():
    df = pd.DataFrame([["1", "2"]], columns=["p", "p"], index=pd.Index([0.3], name="P_follow"))
    assert tables.markdown(df, index=True).splitlines() == ["| P_follow | p | p |", "|---|---|---|", "| 0.3 | 1 | 2 |"]
    assert tables.markdown(pd.DataFrame(columns=["x"])) == "| x |\n|---|"


def test_study_tables_go_through_the_writer():
    from hrcsim.paper import cells

    df = pd.DataFrame({"p_follow": [0.3] * 4, "p_error": [0.1, 0.1, 0.4, 0.4], "planner": "adaptive",
                       "n_human_errors": [1.0, 3.0, 2.0, 2.0]})
    md = cells.markdown(cells.table(df, "n_human_errors"), "Errors").splitlines()
    assert md[:4] == ["### Errors", "", "| P_follow | adaptive e=0.1 | adaptive e=0.4 |", "|---|---|---|"]
    assert md[4].startswith("| 0.3 | 2.00 [") and md[4].endswith("| 2.00 [2.00, 2.00] |")
