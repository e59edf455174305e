"""Placeholder, written next."""


def paper_budget_row():  # pragma: no cover
    raise NotImplementedError
