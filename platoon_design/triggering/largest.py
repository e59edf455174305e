"""The largest trigger threshold with a decay certificate: :func:`largest_sigma`."""

from __future__ import annotations

from .. import lmi
from .._bisect import log_bisect
from .._checks import check_choice, check_real, check_type
from .._support import require_supported
from ..gains.synthesis import GainDesign
from .search import _Search
from .sprocedure import _auto_multipliers, _Family

__all__ = ["largest_sigma"]


def largest_sigma(
    gain_design: GainDesign,
    *,
    scheme: str = "static",
    multipliers: str = "auto",
    rho: float | None = None,
    vartheta: float | None = None,
    theta: float | None = None,
    solver: str = "CLARABEL",
    rtol: float = 1e-3,
) -> float:
    """Largest ``σ`` at which a decay certificate (``α > 0``) exists, by bisection in ``log σ``.

    Valid because the certified decay is non-increasing in ``σ`` (see :func:`certify`).

    Parameters
    ----------
    gain_design : GainDesign
    scheme : {"static", "dynamic"}
    multipliers : {"auto", "per_vehicle", "aggregated"}
    rho, vartheta, theta : float, optional
        Dynamic rule parameters (``scheme="dynamic"``).
    solver : str
    rtol : float
        Relative precision of the bisection.

    Returns
    -------
    float
        ``0.0`` when no ``σ ≥ 10⁻¹⁴`` is certified.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> s = largest_sigma(gd, multipliers="aggregated")
    >>> 1e-6 < s < 1e-5
    True
    """
    check_type("gain_design", gain_design, GainDesign)
    require_supported("design_triggering", gain_design.topology, gain_design.model)
    scheme = check_choice("scheme", scheme, ("static", "dynamic"))
    multipliers = check_choice("multipliers", multipliers, ("auto", "per_vehicle", "aggregated"))
    rtol = check_real("rtol", rtol, low=0.0, low_open=True)
    solver = lmi.check_solver(solver)
    if multipliers == "auto":
        multipliers = _auto_multipliers(gain_design.topology, None)
    if scheme == "dynamic":
        rho = check_real("rho", rho, low=0.0, high=1.0, low_open=True, high_open=True)
        vartheta = check_real(
            "vartheta", vartheta, low=0.0, high=1.0, low_open=True, high_open=True
        )
        theta = check_real("theta", theta, low=0.0, low_open=True)
    fam = _Family(gain_design, None, multipliers, scheme, rho, vartheta, theta, solver)
    search = _Search(fam, 1e-7)

    def ok(sig):
        sol = search._solve(False, fam.sigma_params(sig), 0.0, None)
        return search._ok(sol) and sol["rates"][0] > 0

    sig = 1e-6
    if ok(sig):
        lo = sig
        while ok(sig * 10.0) and sig < 1e3:
            sig *= 10.0
            lo = sig
        hi = lo * 10.0
    else:
        hi = sig
        lo = 0.0
        while sig > 1e-14:
            sig /= 10.0
            if ok(sig):
                lo = sig
                break
            hi = sig
        if lo == 0.0:
            search._raise_if_failed(0, "no sigma >= 1e-14 is certified")
            return 0.0
    return float(log_bisect(ok, lo, hi, rtol)[0])
