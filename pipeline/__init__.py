"""Optimal motion programming of robot arms (D. J. Schmitt, 1983), validated in MuJoCo."""

__version__ = "0.1.0"
