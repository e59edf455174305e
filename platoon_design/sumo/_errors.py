"""Errors of the SUMO bridge and where SUMO is installed."""

from __future__ import annotations

from ..errors import PlatoonDesignError

__all__ = ["SumoBusyError", "SumoError", "SumoNotInstalledError", "sumo_home"]


class SumoError(PlatoonDesignError, RuntimeError):
    """SUMO (``netconvert`` or the ``libsumo`` simulation) failed; ``cause`` names the stage.

    Attributes
    ----------
    cause : str
        ``"netconvert"``, ``"start"``, ``"step"``, ``"left road"``, ``"busy"``,
        ``"time limit"``, ``"output_dir"`` or ``"not installed"``.
    """

    def __init__(self, message: str, *, cause: str = ""):
        super().__init__(message)
        self.cause = cause


class SumoBusyError(SumoError):
    """A ``libsumo`` simulation is already running in this process (libsumo allows one)."""


class SumoNotInstalledError(SumoError, ImportError):
    """The optional dependencies are missing: ``pip install 'platoon_design[sumo]'``."""


def _import_libsumo():
    try:
        import libsumo
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise SumoNotInstalledError(
            "libsumo is not installed; install the extra: pip install 'platoon_design[sumo]' "
            f"({exc})",
            cause="not installed",
        ) from exc
    return libsumo


def sumo_home() -> str:
    """``SUMO_HOME`` of the ``eclipse-sumo`` wheel (or of the environment variable)."""
    try:
        import sumo
    except ImportError:
        import os

        home = os.environ.get("SUMO_HOME")
        if home:
            return home
        raise SumoNotInstalledError(
            "eclipse-sumo is not installed (no netconvert); install the extra: "
            "pip install 'platoon_design[sumo]'",
            cause="not installed",
        ) from None
    return sumo.SUMO_HOME
