"""Which keys a new value overrides: the command line's rule "a flag clears what it excludes"."""

from __future__ import annotations

from .schema import KIND_KEYS, MODEL_KIND_KEYS, RULE_KEYS, SEQUENCE_KEYS

__all__ = ["excluded"]


#: Setting the key clears these keys or whole sections (they give the same thing another way).
_EXCLUSIVE = {
    "gains.file": ("design", "gains.K"),
    "gains.K": ("design", "gains.file"),
    "attack.attacked_kv": ("attack.gain_offset",),
    "attack.gain_offset": ("attack.attacked_kv",),
}


def excluded(key: str, value) -> tuple[str, ...]:
    """Keys (``section.key``) and sections that setting ``key`` to ``value`` overrides.

    A flag or ``--set`` on the command line overrides its key and clears these, e.g.
    ``--gains FILE`` clears ``[design]`` (a design read from a file is not designed) and
    ``--attacked-kv`` clears ``attack.gain_offset``; a key of ``[design]`` clears
    ``[gains]``; ``model.kind``, ``topology.kind``, ``attack.sequence`` and
    ``trigger.scheme`` clear the keys only other kinds read.

    Examples
    --------
    >>> excluded("gains.file", "gd.json")
    ('design', 'gains.K')
    >>> excluded("topology.kind", "bidirectional")
    ('topology.directed', 'topology.edges', 'topology.laplacian', 'topology.r')
    >>> excluded("model.tau", 0.5)
    ('model.A', 'model.B')
    """
    section, name = key.split(".", 1)
    if key in _EXCLUSIVE:
        return _EXCLUSIVE[key]
    if section == "design":
        return ("gains",)
    for kind_key, keys in _KIND_TABLES.items():
        if section != kind_key.split(".")[0]:
            continue
        if key == kind_key:  # a kind: the keys only the other kinds read
            owners = {value} if value in keys else set(keys)
        else:  # a key some kinds read: the keys only the others read
            owners = {v for v, used in keys.items() if name in used} or set(keys)
        mine = {k for v in owners for k in keys[v]}
        others = {k for used in keys.values() for k in used} - mine
        return tuple(f"{section}.{k}" for k in sorted(others))
    return ()


_KIND_TABLES = {
    "model.kind": MODEL_KIND_KEYS,
    "topology.kind": KIND_KEYS,
    "attack.sequence": SEQUENCE_KEYS,
    "trigger.scheme": RULE_KEYS,
}
