"""The paper's simulation study: the grid of human cells and planners (``cells``), sweep files
and their cells (``sweep``), and the report against the paper's Tables III and IV (``report``).

May import: ``hrcsim.run`` and below, ``hrcsim.stats``, ``hrcsim.tables``; never the app or CLI wings.
"""
