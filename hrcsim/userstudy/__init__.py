"""The real user study: its logs (``data``), the replay of the real sessions through the
estimator (``replay``), the summary score of a following-preference trajectory (``oep``), the
population of humans fitted to the sessions (``fit``) and the comparison of simulated with
real sessions (``compare``).

May import: ``hrcsim.run`` and below, ``hrcsim.stats``, ``hrcsim.tables``; never the paper, app or CLI wings.
"""
