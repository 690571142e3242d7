"""Running simulations: the round-based episode engine (``engine``), the batch driver that
alternates jitted rounds with host planning (``simulate``), the population of synthetic humans
(``population``), the per-episode tables (``metrics``), Parquet output (``results``) and the
cell manifests that make runs resumable (``manifest``).

May import: ``hrcsim.model``, ``hrcsim.dynamics``, ``hrcsim.planning`` and the top-level
``config``, ``validate``, ``stats``, ``errors``; never the study, app or CLI wings.
"""
