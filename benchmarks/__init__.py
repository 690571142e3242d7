"""Benchmarks of hrcsim (``python -m benchmarks.<name>``); see benchmarks/README.md."""
