"""What a gap certificate is computed from: the design's closed loop and the attack class.

Below :mod:`platoon_design.safety.gaps`: the source design (a co-design, a triggering
design or a gain design, with the vehicle model) reduced to the loop data the bounds read,
the attack class as a JSON record and back, and the source rebuilt from a stored
certificate (whose re-check then compares the two). Conventions as in :mod:`.gaps`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..attacks import AttackBudget, AttackSequence, DwellTime, GainAttack
from ..errors import NotSupportedError, SerializationError
from ..model import PlatoonModel


# ---------------------------------------------------------------------------- JSON of a class
def _class_record(attack_class) -> dict | None:
    """The attack class as a plain record ``{"kind": ..., parameters}`` (JSON)."""
    if attack_class is None:
        return None
    if isinstance(attack_class, AttackSequence):
        attack_class = DwellTime.from_sequence(attack_class)
    if isinstance(attack_class, DwellTime):
        return {
            "kind": "dwell",
            "max_attack": attack_class.max_attack,
            "min_gap": attack_class.min_gap,
        }
    if isinstance(attack_class, AttackBudget):
        return {"kind": "budget", **attack_class.to_dict()}
    raise TypeError(
        "attack_class must be a DwellTime, an AttackSequence (its dwell class), an "
        f"AttackBudget or None, got {type(attack_class).__name__}"
    )


def _class_object(record: dict | None):
    if record is None:
        return None
    r = dict(record)
    kind = r.pop("kind", None)
    if kind == "dwell":
        return DwellTime(r["max_attack"], r["min_gap"])
    if kind == "budget":
        return AttackBudget.from_dict(r)
    raise SerializationError(f"GapCertificate: attack_class has an unknown kind {kind!r}")


# ---------------------------------------------------------------------------- design → (P, α, γ)
@dataclass(frozen=True)
class _Source:
    kind: str
    P: np.ndarray
    alpha: float
    gamma: float | None
    model: PlatoonModel
    data: dict
    topology: object = None
    K: np.ndarray | None = None
    trigger: object = None
    attack: GainAttack | None = None


def _source(design, model: PlatoonModel | None) -> _Source:
    from ..codesign import CoDesign
    from ..simulation import StaticTrigger
    from ..triggering import TriggeringDesign
    from ..triggering.modal import ModalCertificate

    if isinstance(design, CoDesign):
        if design.scheme != "static" or design.dynamic is not None:
            raise NotSupportedError(
                "design: a CoDesign with the dynamic rule (V = ϑσ·δᵀPδ + Σμ_i); certified gaps "
                "are implemented for the static rule"
            )
        c = design.certificate
        ga = None if design.attacked_kv is None else GainAttack(attacked_kv=design.attacked_kv)
        return _Source(
            "CoDesign", np.asarray(c.P, float), float(c.alpha), c.gamma,
            design.model or PlatoonModel(), design.to_dict(), design.topology,
            np.asarray(design.K, float).reshape(1, 2), StaticTrigger(design.sigma), ga,
        )  # fmt: skip
    if isinstance(design, TriggeringDesign):
        if not design.sound or design.certificate != "lmi":
            raise NotSupportedError(
                "design: the paper-faithful figures (certificate='paper') are not a "
                "certificate; design with certificate='lmi'"
            )
        if design.scheme != "static":
            raise NotSupportedError(
                "design: the dynamic rule (V = δᵀPδ + Σμ_i); certified gaps are implemented for "
                "the static rule"
            )
        gd = design.gain_design
        n = gd.topology.n
        P = np.kron(np.eye(n), np.asarray(design.P, float))
        return _Source(
            "TriggeringDesign", P, float(design.alpha), design.gamma, gd.model,
            design.to_dict(), gd.topology, np.asarray(gd.K, float).reshape(1, 2),
            StaticTrigger(design.sigma), design.attack,
        )  # fmt: skip
    if isinstance(design, ModalCertificate):
        if design.P.shape == (0, 0):
            raise NotSupportedError(
                "design: a ModalCertificate without its full P (vehicle coordinates)"
            )
        ga = None if design.Kg is None else GainAttack(attacked_kv=float(design.Kg[0, 1]))
        return _Source(
            "ModalCertificate", np.asarray(design.P, float), float(design.alpha),
            design.gamma, model or PlatoonModel(), design.to_dict(), None,
            np.asarray(design.K, float).reshape(1, 2), StaticTrigger(design.sigma), ga,
        )  # fmt: skip
    raise TypeError(
        "design must be a CoDesign, a TriggeringDesign or a ModalCertificate, got "
        f"{type(design).__name__}"
    )


def _source_from_record(kind: str, data: dict):
    """Rebuild the source design (its own ``from_dict`` re-checks it)."""
    from ..codesign import CoDesign
    from ..triggering import TriggeringDesign
    from ..triggering.modal import ModalCertificate

    classes = {
        "CoDesign": CoDesign,
        "TriggeringDesign": TriggeringDesign,
        "ModalCertificate": ModalCertificate,
    }
    if kind not in classes:
        raise SerializationError(f"GapCertificate: unknown source {kind!r}")
    return classes[kind].from_dict(data)
