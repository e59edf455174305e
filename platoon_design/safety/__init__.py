"""Safety in traffic: string stability of designed platoons, and string-stable synthesis.

This stage reads designs (:class:`~platoon_design.GainDesign`) and never writes them.
"""

from .analysis import StringStability, error_system, string_growth, string_stability
from .braking import BrakingTest, braking_test
from .plots import link_gains, plot_link_gains

__all__ = [
    "BrakingTest",
    "StringStability",
    "braking_test",
    "error_system",
    "link_gains",
    "plot_link_gains",
    "string_growth",
    "string_stability",
]
