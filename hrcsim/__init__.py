"""hrcsim: Monte Carlo simulation of adaptive lead/follow robot task planning."""

__version__ = "0.1.0"
