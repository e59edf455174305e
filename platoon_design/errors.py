"""Exceptions raised by :mod:`platoon_design`.

Every exception subclasses a built-in (:class:`ValueError`, :class:`TypeError` or
:class:`RuntimeError`) so that ``except ValueError`` keeps working for callers who do not
know the toolbox's own types.
"""

from __future__ import annotations

__all__ = [
    "CertificateSearchError",
    "ConfigError",
    "InfeasibleDesignError",
    "InfeasibleLimitsError",
    "MissingDependencyError",
    "ModelError",
    "NotSupportedError",
    "PlatoonDesignError",
    "ResourceLimitError",
    "SerializationError",
    "SolverError",
    "SolverInaccurateWarning",
    "TopologyError",
    "UnmetTargetError",
]


class PlatoonDesignError(Exception):
    """Base class of every error raised on purpose by the toolbox."""


class TopologyError(PlatoonDesignError, ValueError):
    """A communication topology is malformed (directed, self-loop, bad weight, unreachable, ...)."""


class ModelError(PlatoonDesignError, ValueError):
    """A vehicle model is malformed: wrong shapes, non-finite entries, not stabilisable."""


class NotSupportedError(PlatoonDesignError, ValueError):
    """A combination of inputs the toolbox does not support yet; the message says why.

    For example a directed topology or a vehicle model other than the paper's double
    integrator given to an analysis that still relies on a symmetric ``H`` or on the closed
    form of the double integrator.
    """


class InfeasibleDesignError(PlatoonDesignError, ValueError):
    """A design problem has no solution; the message names the condition that failed.

    Attributes
    ----------
    condition : str
        Short name of the failed condition, e.g. ``"(15) consensus window"``.
    details : dict
        The numbers involved (free-form, JSON serialisable).
    """

    def __init__(self, message: str, *, condition: str = "", details: dict | None = None):
        super().__init__(message)
        self.condition = condition
        self.details = dict(details or {})


class InfeasibleLimitsError(InfeasibleDesignError):
    """Bandwidth limits admit no topology in which the leader reaches every follower."""


class UnmetTargetError(InfeasibleDesignError):
    """No admissible topology meets a required target (e.g. a λmax bound from Lemma 1)."""


class SolverError(PlatoonDesignError, RuntimeError):
    """The numerical solver failed (status other than optimal / infeasible)."""


class CertificateSearchError(SolverError, InfeasibleDesignError):
    """A certificate search gave up at a solver or numerical limit: *not* a proof that no
    design exists.

    For example a gain whose every eigenvalue block is certified while the graph weighting of
    a directed topology with cycles certifies no decrease of the whole platoon. A
    :class:`SolverError` (what failed is the search, not the design problem), and an
    :class:`InfeasibleDesignError` for callers that skip candidates with no certified design;
    ``condition`` and ``details`` say where the search stopped.
    """


class SolverInaccurateWarning(UserWarning):
    """The solver returned an ``*_inaccurate`` status; the certificate was re-checked anyway."""


class ConfigError(PlatoonDesignError, ValueError):
    """A configuration file or command-line setting is invalid.

    The message names the source (file or ``command line``) and the key, e.g.
    ``run.toml: design.xi must be a real number, got str 'abc'``.

    Attributes
    ----------
    key : str
        Dotted key that is wrong (``""`` when the whole file is, e.g. invalid TOML).
    source : str
        The file (or ``"command line"``) the value came from.
    """

    def __init__(self, message: str, *, key: str = "", source: str = ""):
        super().__init__(message)
        self.key = key
        self.source = source


class SerializationError(PlatoonDesignError, ValueError):
    """JSON data handed to a ``from_dict`` does not describe the class (missing or unknown key,
    value of the wrong kind); the message names the class and the field."""


class MissingDependencyError(PlatoonDesignError, ImportError):
    """An optional package a method needs is not installed (e.g. pandas for ``to_frame``);
    the message names the method and the package to install."""


class ResourceLimitError(PlatoonDesignError, ValueError):
    """An input would need more memory than is available (checked before allocating); the
    message names the argument and gives the estimate."""
