"""Sampled LTI vehicle model shared by every vehicle of the platoon, eq. (1)–(2) of the paper.

Conventions
-----------
* Followers are ``i = 1..N``, the leader is ``0``. Every vehicle obeys
  ``x_i(t+1) = A x_i(t) + B u_i(t)`` with state ``x_i ∈ ℝⁿ`` and input ``u_i ∈ ℝᵐ``; the
  leader has no input: ``x_0(t+1) = A x_0(t)``. State 0 is the position (m), state 1 the
  velocity (m/s); further states (acceleration, ...) follow.
* The default, ``PlatoonModel(sampling_time=T)``, is the paper's Euler double integrator
  ``A = [[1, T], [0, 1]]``, ``B = [0, T]ᵀ``. :meth:`PlatoonModel.zoh_double_integrator` is
  the exact (zero-order-hold) double integrator ``B = [T²/2, T]ᵀ``;
  :meth:`PlatoonModel.actuator_lag` the third-order model ``ṗ = v``, ``v̇ = a``,
  ``τȧ = u − a`` discretised exactly; :meth:`PlatoonModel.from_continuous` any continuous
  ``(A_c, B_c)`` under a zero-order hold, and :meth:`PlatoonModel.from_matrices` any sampled
  ``(A, B)``.
* Desired offset of follower ``i`` is ``d_i = −i·d·e_1`` with spacing ``d`` (the paper's ∇);
  when ``A e_1 = e_1`` (the position integrates, nothing feeds back on it:
  :attr:`PlatoonModel.offsets_invariant`) offsets pass through the dynamics unchanged and the
  tracking error ``δ_i = x_i − x_0 − d_i`` obeys the same dynamics.
* Every model is checked: shapes, finite entries, and *stabilisability* of ``(A, B)`` (the
  PBH test ``rank[A − μI, B] = n`` at every eigenvalue ``|μ| ≥ 1``); without it no gain
  ``K`` stabilises ``A − λBK`` for any ``λ`` and every design is impossible.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ._checks import as_array, check_real
from ._lazy import lazy_module
from .errors import ModelError, SerializationError

sla = lazy_module("scipy.linalg")  # expm of the ZOH models, on first use (start-up, issue 23)

__all__ = ["KINDS", "MAX_SAMPLING_TIME", "PlatoonModel"]

#: Model families: the paper's Euler double integrator, the exact (ZOH) one, the third-order
#: actuator-lag model, and any other sampled (A, B).
KINDS = ("euler", "zoh", "lag", "custom")
#: Longest accepted sampling period in seconds (10⁶ s ≈ 11.6 days); longer periods overflow
#: the position update within a few steps and are no platoon anyway.
MAX_SAMPLING_TIME = 1e6
#: Largest state dimension accepted (the designs solve SDPs in n×n blocks).
_MAX_STATES = 64


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _sampling_time(value) -> float:
    """``sampling_time`` checked: finite, ``> 0`` and at most :data:`MAX_SAMPLING_TIME`."""
    T = check_real("sampling_time", value, low=0.0, low_open=True)
    if T > MAX_SAMPLING_TIME:
        raise ValueError(f"sampling_time must be <= {MAX_SAMPLING_TIME:g} s, got {T:g}")
    return T


def _zoh(Ac: np.ndarray, Bc: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: ``expm([[A_c, B_c], [0, 0]] T)``."""
    n, m = Bc.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = Ac
    M[:n, n:] = Bc
    E = sla.expm(M * T)
    return E[:n, :n], E[:n, n:]


def _check_stabilisable(A: np.ndarray, B: np.ndarray) -> None:
    """PBH test at every eigenvalue on or outside the unit circle (typed error otherwise)."""
    n = A.shape[0]
    scale = max(1.0, float(np.abs(A).max()), float(np.abs(B).max()))
    for mu in np.linalg.eigvals(A):
        if abs(mu) < 1.0 - 1e-12:
            continue
        s = np.linalg.svd(np.hstack([A - mu * np.eye(n), B.astype(complex)]), compute_uv=False)
        if s[-1] <= 1e-10 * scale:
            raise ModelError(
                f"(A, B) is not stabilisable: the mode at eigenvalue {complex(mu):.6g} of A "
                f"(|μ| = {abs(mu):.6g} >= 1) cannot be reached from B (PBH rank test, smallest "
                f"singular value of [A − μI, B] is {s[-1]:.2e}); no gain K stabilises the "
                "platoon"
            )


def _reference(kind: str, T: float, tau: float | None) -> tuple[np.ndarray, np.ndarray]:
    """The matrices that define the family ``kind`` at ``T`` (and ``tau`` for ``"lag"``)."""
    if kind == "euler":
        return np.array([[1.0, T], [0.0, 1.0]]), np.array([[0.0], [T]])
    if kind == "zoh":
        return np.array([[1.0, T], [0.0, 1.0]]), np.array([[T * T / 2.0], [T]])
    tau = float(tau)
    Ac = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0 / tau]])
    Bc = np.array([[0.0], [0.0], [1.0 / tau]])
    return _zoh(Ac, Bc, T)


def _family_matrices(kind: str, T: float, tau, A: np.ndarray, B: np.ndarray):
    """The family's own matrices when ``(A, B)`` are them (to rounding), a typed error otherwise.

    A ``kind`` label is never taken on trust: the closed forms of the paper hold for the Euler
    double integrator only, so a label that does not match its matrices is refused.
    """
    RA, RB = _reference(kind, T, tau)
    rtol = 1e-12 if kind != "lag" else 1e-9
    if A.shape == RA.shape and B.shape == RB.shape:
        scale = max(1.0, float(np.abs(RA).max()), float(np.abs(RB).max()))
        gap = max(float(np.abs(A - RA).max()), float(np.abs(B - RB).max()))
        if gap <= rtol * scale:
            return RA, RB
        detail = f"largest entry difference {gap:.3g}"
    else:
        detail = f"shapes A {A.shape}, B {B.shape} instead of {RA.shape}, {RB.shape}"
    extra = f", tau={tau:g}" if kind == "lag" else ""
    raise ModelError(
        f"kind={kind!r} does not match the given A and B ({detail} from the {kind!r} model at "
        f"sampling_time={T:g}{extra}); use kind='custom' (PlatoonModel.from_matrices) for "
        "other matrices"
    )


def _compact(a: np.ndarray) -> str:
    """``[[1, 0.2], [0, 1]]``: a matrix in a few characters (6 significant digits)."""
    return "[" + ", ".join("[" + ", ".join(f"{x:.6g}" for x in row) + "]" for row in a) + "]"


#: Keys of :meth:`PlatoonModel.to_dict`.
_KEYS = ("sampling_time", "kind", "A", "B", "tau")


@dataclass(frozen=True, eq=False)
class PlatoonModel:
    """Sampled LTI vehicle ``x(t+1) = A x(t) + B u(t)`` shared by every vehicle.

    ``PlatoonModel(T)`` is the paper's Euler double integrator; the class methods build the
    other families (module docstring).

    Parameters
    ----------
    sampling_time : float, default 0.2
        Sampling period ``T`` in seconds; finite, positive, at most ``MAX_SAMPLING_TIME``.
    A : array_like, shape (n, n), optional
        State matrix; with ``B``, a model of any family (default: Euler double integrator).
    B : array_like, shape (n, m), optional
        Input matrix (a 1-D array is one input column).
    kind : {"euler", "zoh", "lag", "custom"}, optional
        Family label (set by the constructors; ``"custom"`` when ``A``, ``B`` are given
        without it). With ``A`` and ``B``, a family other than ``"custom"`` is checked against
        them: the matrices must be that family's at ``sampling_time`` (and ``tau``).
    tau : float, optional
        Actuator time constant of the ``"lag"`` family (seconds).

    Raises
    ------
    ModelError
        Wrong shapes, non-finite entries, ``(A, B)`` not stabilisable, or ``kind`` not the
        family of the given ``A`` and ``B``.

    Examples
    --------
    >>> m = PlatoonModel(sampling_time=0.2)
    >>> m.A
    array([[1. , 0.2],
           [0. , 1. ]])
    >>> m.B.ravel()
    array([0. , 0.2])
    >>> PlatoonModel.zoh_double_integrator(0.2).B.ravel()
    array([0.02, 0.2 ])
    >>> PlatoonModel.actuator_lag(0.2, tau=0.5).n_states
    3
    """

    sampling_time: float = 0.2
    A: np.ndarray | None = field(default=None, repr=False)
    B: np.ndarray | None = field(default=None, repr=False)
    kind: str | None = None
    tau: float | None = None

    def __post_init__(self) -> None:
        T = check_real("sampling_time", self.sampling_time, low=0.0, low_open=True)
        if T > MAX_SAMPLING_TIME:
            raise ValueError(
                f"sampling_time must be <= {MAX_SAMPLING_TIME:g} s (MAX_SAMPLING_TIME), got {T:g}"
            )
        object.__setattr__(self, "sampling_time", T)
        kind = self.kind
        if kind is not None and kind not in KINDS:
            raise ModelError(f"kind must be one of {KINDS}, got {kind!r}")
        if self.A is None and self.B is None:
            if kind not in (None, "euler"):
                raise ModelError(f"kind={kind!r} needs A and B (use the class constructors)")
            A = np.array([[1.0, T], [0.0, 1.0]])
            B = np.array([[0.0], [T]])
            kind = "euler"
        elif self.A is None or self.B is None:
            missing = "A" if self.A is None else "B"
            raise ModelError(f"{missing} is missing: give both A and B, or neither")
        else:
            A = as_array("A", self.A)
            B = as_array("B", self.B)
            if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] < 1:
                raise ModelError(f"A must be a square (n, n) matrix with n >= 1, got {A.shape}")
            n = A.shape[0]
            if n > _MAX_STATES:
                raise ModelError(f"A has {n} states; at most {_MAX_STATES} are supported")
            if B.ndim == 1:
                B = B.reshape(-1, 1)
            if B.ndim != 2 or B.shape[0] != n or B.shape[1] < 1:
                raise ModelError(
                    f"B must have shape ({n}, m) with m >= 1 to match A of shape {A.shape}, "
                    f"got {B.shape}"
                )
            kind = kind or "custom"
        if kind == "lag":
            check_real("tau", self.tau, low=0.0, low_open=True)
        elif self.tau is not None:
            raise ModelError(
                f"tau applies to kind='lag' only, got tau={self.tau!r} with kind={kind!r}"
            )
        if kind != "custom" and (self.A is not None or self.B is not None):
            A, B = _family_matrices(kind, T, self.tau, A, B)
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
            raise ModelError("A and B must be finite (sampling_time too large for the model?)")
        try:
            _check_stabilisable(A, B)
        except ModelError as exc:
            if kind not in ("euler", "zoh", "lag"):
                raise
            # these families are stabilisable for every T > 0 (and τ > 0) in exact arithmetic:
            # B vanished against A in double precision
            what = f"sampling_time = {T:g} s is too small"
            if kind == "lag":
                what += f" or tau = {self.tau:g} s too large"
            raise ModelError(f"{what} for the {kind!r} model in double precision: {exc}") from None
        object.__setattr__(self, "A", _frozen(A))
        object.__setattr__(self, "B", _frozen(B))
        object.__setattr__(self, "kind", kind)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def euler_double_integrator(cls, sampling_time: float = 0.2) -> PlatoonModel:
        """The paper's model: ``A = [[1, T], [0, 1]]``, ``B = [0, T]ᵀ`` (forward Euler).

        Parameters
        ----------
        sampling_time : float, default 0.2
            Sampling period ``T`` (s).
        """
        return cls(sampling_time)

    @classmethod
    def zoh_double_integrator(cls, sampling_time: float = 0.2) -> PlatoonModel:
        """Exact (zero-order-hold) double integrator: ``B = [T²/2, T]ᵀ``.

        Parameters
        ----------
        sampling_time : float, default 0.2
            Sampling period ``T`` (s).
        """
        T = _sampling_time(sampling_time)
        return cls(T, A=[[1.0, T], [0.0, 1.0]], B=[[T * T / 2.0], [T]], kind="zoh")

    @classmethod
    def actuator_lag(cls, sampling_time: float = 0.2, *, tau: float = 0.5) -> PlatoonModel:
        """Third-order model ``ṗ = v``, ``v̇ = a``, ``τȧ = u − a``, discretised exactly (ZOH).

        Parameters
        ----------
        sampling_time : float, default 0.2
            Sampling period ``T`` (s).
        tau : float, default 0.5
            Actuator time constant ``τ > 0`` (s).
        """
        T = check_real("sampling_time", sampling_time, low=0.0, low_open=True)
        tau = check_real("tau", tau, low=0.0, low_open=True)
        if T > MAX_SAMPLING_TIME:
            raise ValueError(f"sampling_time must be <= {MAX_SAMPLING_TIME:g} s, got {T:g}")
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            Ac = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0 / tau]])
            Bc = np.array([[0.0], [0.0], [1.0 / tau]])
            A, B = _zoh(Ac, Bc, T) if np.all(np.isfinite(Ac)) else (Ac, Bc)
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
            raise ModelError(
                f"tau = {tau:g} s is too small against sampling_time = {T:g} s: the exact "
                f"discretisation of the lag (T/tau = {T / tau:.3g}) overflows"
            )
        return cls(T, A=A, B=B, kind="lag", tau=tau)

    @classmethod
    def from_continuous(cls, A, B, sampling_time: float) -> PlatoonModel:
        """Zero-order-hold discretisation of ``ẋ = A x + B u``: ``expm([[A, B], [0, 0]] T)``.

        Parameters
        ----------
        A : array_like, shape (n, n)
            Continuous-time state matrix.
        B : array_like, shape (n, m)
            Continuous-time input matrix.
        sampling_time : float
            Sampling period ``T`` (s).

        Examples
        --------
        >>> m = PlatoonModel.from_continuous([[0, 1], [0, 0]], [[0], [1]], 0.2)
        >>> m.B.ravel().round(6)
        array([0.02, 0.2 ])
        """
        T = _sampling_time(sampling_time)
        Ac = as_array("A", A)
        Bc = as_array("B", B)
        if Ac.ndim != 2 or Ac.shape[0] != Ac.shape[1] or Ac.shape[0] < 1:
            raise ModelError(f"A must be a square (n, n) matrix with n >= 1, got {Ac.shape}")
        if Ac.shape[0] > _MAX_STATES:
            raise ModelError(f"A has {Ac.shape[0]} states; at most {_MAX_STATES} are supported")
        if Bc.ndim == 1:
            Bc = Bc.reshape(-1, 1)
        if Bc.ndim != 2 or Bc.shape[0] != Ac.shape[0] or Bc.shape[1] < 1:
            raise ModelError(
                f"B must have shape ({Ac.shape[0]}, m) with m >= 1 to match A of shape "
                f"{Ac.shape}, got {Bc.shape}"
            )
        Ad, Bd = _zoh(Ac, Bc, T)
        return cls(T, A=Ad, B=Bd, kind="custom")

    @classmethod
    def from_matrices(cls, A, B, sampling_time: float) -> PlatoonModel:
        """A sampled model given directly by ``(A, B)``.

        Parameters
        ----------
        A : array_like, shape (n, n)
            Discrete-time state matrix.
        B : array_like, shape (n, m)
            Discrete-time input matrix.
        sampling_time : float
            Sampling period ``T`` (s) the matrices belong to.
        """
        return cls(sampling_time, A=A, B=B, kind="custom")

    # ------------------------------------------------------------------ structure
    @property
    def T(self) -> float:
        """Alias of :attr:`sampling_time`."""
        return self.sampling_time

    @property
    def n_states(self) -> int:
        """State dimension ``n`` of one vehicle."""
        return int(self.A.shape[0])

    @property
    def n_inputs(self) -> int:
        """Input dimension ``m`` of one vehicle."""
        return int(self.B.shape[1])

    @property
    def is_paper_model(self) -> bool:
        """``True`` for the paper's Euler double integrator (closed forms apply)."""
        return self.kind == "euler"

    @property
    def offsets_invariant(self) -> bool:
        """``A e_1 = e_1``: position offsets pass through the dynamics unchanged."""
        e = np.zeros(self.n_states)
        e[0] = 1.0
        return bool(np.array_equal(self.A[:, 0], e))

    def leader_step(self, x0: np.ndarray) -> np.ndarray:
        """Propagate the leader state(s) one step, ``x_0(t+1) = A x_0(t)`` (last axis = n)."""
        x0 = np.asarray(x0, dtype=float)
        return x0 @ self.A.T

    # ------------------------------------------------------------------ protocol
    def _key(self):
        return (
            self.sampling_time,
            self.kind,
            self.tau,
            self.A.tobytes(),
            self.B.tobytes(),
            self.A.shape,
            self.B.shape,
        )

    def __eq__(self, other) -> bool:
        return isinstance(other, PlatoonModel) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __repr__(self) -> str:
        if self.kind == "euler":
            return f"PlatoonModel(sampling_time={self.sampling_time!r})"
        extra = f", tau={self.tau!r}" if self.tau is not None else ""
        if self.kind == "custom":  # a general model: its matrices define it
            if self.A.size + self.B.size <= 30:
                extra += f", A={_compact(self.A)}, B={_compact(self.B)}"
            else:
                extra += (
                    f", A=<{self.n_states}x{self.n_states}>, B=<{self.B.shape[0]}x{self.n_inputs}>"
                )
        return (
            f"PlatoonModel(sampling_time={self.sampling_time!r}, kind={self.kind!r}, "
            f"n_states={self.n_states}, n_inputs={self.n_inputs}{extra})"
        )

    def to_dict(self) -> dict:
        """JSON-serialisable representation: everything that defines the model.

        The paper's model is its sampling time alone (``{"sampling_time": T}``, the format
        every version wrote); any other family adds ``kind``, ``A``, ``B`` (and ``tau``).
        """
        if self.kind == "euler":
            return {"sampling_time": self.sampling_time}
        out = {
            "sampling_time": self.sampling_time,
            "kind": self.kind,
            "A": self.A.tolist(),
            "B": self.B.tolist(),
        }
        if self.tau is not None:
            out["tau"] = self.tau
        return out

    @classmethod
    def from_dict(cls, data: dict) -> PlatoonModel:
        """Inverse of :meth:`to_dict`, reading back only what is consistent.

        Parameters
        ----------
        data : dict
            As written by :meth:`to_dict`. Without ``A`` and ``B`` it is the paper's model
            (``kind`` absent or ``"euler"``); with them, ``kind`` absent means ``"custom"``
            and any other ``kind`` is checked against the matrices.

        Raises
        ------
        SerializationError
            ``data`` is not a mapping, misses ``sampling_time`` (or one of ``A``, ``B``), or
            has a key :meth:`to_dict` does not write (the message names the key).
        ModelError
            ``kind`` is not the family of ``A`` and ``B``, or the matrices are invalid.
        """
        if not isinstance(data, Mapping):
            raise SerializationError(
                f"PlatoonModel.from_dict: data must be a mapping (as written by to_dict), "
                f"got {type(data).__name__}"
            )
        unknown = [k for k in data if k not in _KEYS]
        if unknown:
            raise SerializationError(
                f"PlatoonModel.from_dict: unknown key {unknown[0]!r}; expected {', '.join(_KEYS)}"
            )
        if "sampling_time" not in data:
            raise SerializationError("PlatoonModel.from_dict: missing key 'sampling_time'")
        kind = data.get("kind")
        if "A" not in data and "B" not in data:
            if kind not in (None, "euler"):
                raise SerializationError(
                    f"PlatoonModel.from_dict: kind={kind!r} needs the keys 'A' and 'B'"
                )
            if "tau" in data:
                raise SerializationError(
                    "PlatoonModel.from_dict: key 'tau' belongs to kind='lag' only"
                )
            return cls(sampling_time=data["sampling_time"])
        for key in ("A", "B"):
            if key not in data:
                raise SerializationError(f"PlatoonModel.from_dict: missing key {key!r}")
        return cls(
            data["sampling_time"],
            A=data["A"],
            B=data["B"],
            kind=kind if kind is not None else "custom",
            tau=data.get("tau"),
        )
