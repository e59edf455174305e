"""Tidy tables of results: the one place that imports pandas.

Every ``to_frame()`` of a result builds its columns as a dict of equal-length lists (one
entry per row) and hands them to :func:`frame`; pandas is imported there, on first use, so
the toolbox itself does not need it. Column names are the result's own field and property
names (as python-control's ``TimeResponseData.to_pandas`` names its columns after the
signals), so ``df["certified"]`` holds what ``result.certified`` holds.
"""

from __future__ import annotations

from .errors import MissingDependencyError

__all__ = ["frame", "import_pandas"]


def import_pandas(owner: str):
    """The ``pandas`` module, or :class:`MissingDependencyError` naming ``owner``.

    Parameters
    ----------
    owner : str
        The method that needs pandas (``"ToleranceResult.to_frame"``), for the message.
    """
    try:
        import pandas
    except ImportError as exc:
        raise MissingDependencyError(
            f"{owner} needs pandas, which is not installed; install it with "
            "pip install pandas (or pip install 'platoon_design[sweep]')"
        ) from exc
    return pandas


def frame(owner: str, columns: dict, *, attrs: dict | None = None):
    """A ``pandas.DataFrame`` of ``columns`` (name → list, one entry per row).

    ``attrs`` (the scalars that describe the whole table) go to ``DataFrame.attrs``.
    """
    pd = import_pandas(owner)
    df = pd.DataFrame(columns)
    if attrs:
        df.attrs.update(attrs)
    return df
