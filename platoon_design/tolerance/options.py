r"""Numerical settings of :func:`~platoon_design.tolerance.attack_tolerance`, named.

Every constant the bracket used to carry inline is a field of :class:`ToleranceOptions`;
the defaults reproduce the figures of earlier versions exactly. :class:`WordSearchOptions`
bounds the multi-episode worst-case search of the average family
(:mod:`platoon_design.tolerance.words`).
"""

from __future__ import annotations

from dataclasses import dataclass

from .. import _serial
from .._checks import check_int, check_real

__all__ = ["ToleranceOptions", "WordSearchOptions"]


def _check_grid(name: str, values) -> tuple[float, ...]:
    try:
        grid = tuple(values)
    except TypeError:
        raise TypeError(f"{name} must be a sequence of numbers, got {values!r}") from None
    if not grid:
        raise ValueError(f"{name} must not be empty")
    return tuple(
        check_real(name, v, low=0.0, high=1.0, low_open=True, high_open=True) for v in grid
    )


@dataclass(frozen=True)
class WordSearchOptions(_serial.Record):
    """Bounds of the multi-episode periodic-word search (average family).

    See :mod:`platoon_design.tolerance.words` for the search itself.

    Parameters
    ----------
    min_episodes, max_episodes : int, default 3 and 5
        Words of ``min_episodes … max_episodes`` episodes are searched (single episodes and
        short bursts are covered by the grid search of
        :func:`~platoon_design.tolerance.search.search_average`).
    beam : int, default 24
        Prefixes kept per level of the beam (per mode).
    lengths : int, default 8
        Attack lengths per episode on the beam's grid (spread over ``1 … ⌊Z/(1 − τ)⌋``,
        plus the three longest).
    moves : tuple of int, default (1, 2, 4, 8, 16)
        Step sizes ``δ`` of the local moves.
    local_rounds : int, default 60
        Largest number of local moves taken from each seed.
    seeds : int, default 4
        Diverging words kept per beam and refined by local moves.
    resolution : float, default 0.002
        Relative resolution of the bisection on the trial ``τ`` of the beam.
    max_gap : int, default 2000
        Longest gap (or rest) of a word, in steps.
    time_limit : float, default 20
        Wall-clock seconds after which the search stops and returns its best word.

    Examples
    --------
    >>> WordSearchOptions(max_episodes=4).max_episodes
    4
    """

    min_episodes: int = 3
    max_episodes: int = 5
    beam: int = 24
    lengths: int = 8
    moves: tuple[int, ...] = (1, 2, 4, 8, 16)
    local_rounds: int = 60
    seeds: int = 4
    resolution: float = 0.002
    max_gap: int = 2000
    time_limit: float = 20.0

    def __post_init__(self) -> None:
        lo = check_int("min_episodes", self.min_episodes, low=2)
        object.__setattr__(self, "min_episodes", lo)
        object.__setattr__(
            self, "max_episodes", check_int("max_episodes", self.max_episodes, low=lo)
        )
        for name in ("beam", "lengths", "seeds", "max_gap"):
            object.__setattr__(self, name, check_int(name, getattr(self, name), low=1))
        object.__setattr__(
            self, "local_rounds", check_int("local_rounds", self.local_rounds, low=0)
        )
        if isinstance(self.moves, (str, bytes)) or not hasattr(self.moves, "__iter__"):
            raise TypeError(f"moves must be a sequence of ints >= 1, got {self.moves!r}")
        moves = tuple(check_int("moves", g, low=1) for g in self.moves)
        if not moves:
            raise ValueError("moves must not be empty")
        object.__setattr__(self, "moves", moves)
        object.__setattr__(
            self,
            "resolution",
            check_real("resolution", self.resolution, low=0.0, high=1.0, low_open=True),
        )
        object.__setattr__(
            self, "time_limit", check_real("time_limit", self.time_limit, low=0.0, low_open=True)
        )


#: The default word search (frozen, so one instance is shared).
_DEFAULT_WORDS = WordSearchOptions()


@dataclass(frozen=True)
class ToleranceOptions(_serial.Record):
    """Internal constants of the bracket (defaults reproduce the published figures).

    Parameters
    ----------
    full_max : int, default 12
        Largest platoon for the full ``nN``-dimensional certificates (``n`` states each).
    rho_grid : tuple of float, default (0.995, 0.99, 0.998, 0.9995)
        Step factors ``ρ₁`` tried by the average-class certificate (first success wins).
    launch_factor_cap : float, default 1e6
        Largest launch factor ``κ²`` demanded from the average-class SDP.
    launch_factor_shrink : float, default 1e-3
        ``κ² = min(cap, ρ₁^{2(1 − 1/(f₀T))}(1 − shrink))``: the shrink keeps the certified
        rate ``log ρ₁ + f₀T log(κ/ρ₁)`` strictly negative.
    tau_ceiling : float, default 0.999
        Largest ``τ₀`` the average-class bisection tries (when nothing is falsified).
    min_safe_fraction : float, default 0.01
        The average search covers ``τ₀ ≤ 1 − min_safe_fraction``: attack lengths up to
        ``⌊(ζ₀/T)/min_safe_fraction + 1⌋`` (Assumption 2 over the attack itself)...
    max_search_attack : int, default 400
        ... capped at this many steps.
    max_search_gap : int, default 1000
        Longest rest (safe steps) of the average-family worst-case search.
    max_burst_episodes : int, default 3
        The grid search of bursts uses ``min(episodes, max_burst_episodes)`` attacks.
    word_search : WordSearchOptions or None, default WordSearchOptions()
        Bounds of the multi-episode word search of the average family
        (:mod:`platoon_design.tolerance.words`); ``None``: the grid search alone (the
        figures of versions before the word search).

    Examples
    --------
    >>> ToleranceOptions().max_search_gap
    1000
    """

    full_max: int = 12
    rho_grid: tuple[float, ...] = (0.995, 0.99, 0.998, 0.9995)
    launch_factor_cap: float = 1e6
    launch_factor_shrink: float = 1e-3
    tau_ceiling: float = 0.999
    min_safe_fraction: float = 0.01
    max_search_attack: int = 400
    max_search_gap: int = 1000
    max_burst_episodes: int = 3
    word_search: WordSearchOptions | None = _DEFAULT_WORDS

    def __post_init__(self) -> None:
        object.__setattr__(self, "full_max", check_int("full_max", self.full_max, low=1))
        object.__setattr__(self, "rho_grid", _check_grid("rho_grid", self.rho_grid))
        object.__setattr__(
            self,
            "launch_factor_cap",
            check_real("launch_factor_cap", self.launch_factor_cap, low=0.0, low_open=True),
        )
        object.__setattr__(
            self,
            "launch_factor_shrink",
            check_real(
                "launch_factor_shrink", self.launch_factor_shrink, low=0.0, high=1.0, high_open=True
            ),
        )
        for name in ("tau_ceiling", "min_safe_fraction"):
            v = check_real(
                name, getattr(self, name), low=0.0, high=1.0, low_open=True, high_open=True
            )
            object.__setattr__(self, name, v)
        for name in ("max_search_attack", "max_search_gap", "max_burst_episodes"):
            object.__setattr__(self, name, check_int(name, getattr(self, name), low=1))
        if self.word_search is not None and not isinstance(self.word_search, WordSearchOptions):
            raise TypeError(
                "word_search must be a WordSearchOptions or None, "
                f"got {type(self.word_search).__name__}"
            )

    def search_attack(self, zeta_steps: float) -> int:
        """Longest attack of the average search for a slack of ``zeta_steps`` steps."""
        return int(
            min(self.max_search_attack, max(1, _floor(zeta_steps / self.min_safe_fraction + 1)))
        )

    def launch_factor(self, rho: float, launch_rate: float) -> float:
        """``κ²`` demanded with step factor ``ρ₁ = rho`` and ``f₀T = launch_rate``."""
        return min(
            self.launch_factor_cap,
            rho ** (2.0 * (1.0 - 1.0 / launch_rate)) * (1.0 - self.launch_factor_shrink),
        )


def _floor(x: float) -> int:
    import math

    return math.floor(x)
