"""Safety in traffic: string stability of designed platoons, and string-stable synthesis.

This stage reads designs (:class:`~platoon_design.GainDesign`) and never writes them.
"""

from .analysis import StringStability, error_system, string_growth, string_stability
from .braking import BrakingTest, braking_test
from .gap_search import GapSearch, worst_case_gaps
from .gaps import GapCertificate, certified_gaps
from .headway import ploeg_minimum_headway, smallest_string_stable_headway
from .heterogeneous import HeterogeneousDesign, design_heterogeneous
from .plots import link_gains, plot_link_gains
from .synthesis import StringStableDesign, design_string_stable

__all__ = [
    "BrakingTest",
    "GapCertificate",
    "GapSearch",
    "HeterogeneousDesign",
    "StringStability",
    "StringStableDesign",
    "braking_test",
    "certified_gaps",
    "design_heterogeneous",
    "design_string_stable",
    "error_system",
    "link_gains",
    "ploeg_minimum_headway",
    "plot_link_gains",
    "smallest_string_stable_headway",
    "string_growth",
    "string_stability",
    "worst_case_gaps",
]
