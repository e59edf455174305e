"""ToleranceResult / ToleranceSweep (tolerance.result): JSON round trip, plots, sweeps."""

from __future__ import annotations

import json

import numpy as np

from platoon_design.tolerance import (
    DwellTime,
    ToleranceResult,
    ToleranceSweep,
    tolerance_sweep,
)


def test_result_json_round_trip_and_plot(paper_dwell, tmp_path):
    res = paper_dwell
    back = ToleranceResult.from_dict(json.loads(json.dumps(res.to_dict())))
    assert back.to_dict() == res.to_dict()
    assert "certified" in repr(back) and "ratio" in repr(back)
    assert set(res.timings) == {"certificate", "search", "one_step"}
    import matplotlib

    matplotlib.use("Agg")
    ax = res.plot()
    ax.figure.savefig(tmp_path / "bracket.png")
    assert (tmp_path / "bracket.png").stat().st_size > 0


def test_sweep_over_attacked_gain(bd3):
    _, gd = bd3
    sw = tolerance_sweep(gd, attack=DwellTime(12, 88), over="attacked_kv", values=[3.0, 3.25, 3.5])
    c = sw.certified
    assert np.all(np.diff(c) <= 1e-12)  # a stronger attack is never easier to tolerate
    back = ToleranceSweep.from_dict(json.loads(json.dumps(sw.to_dict())))
    np.testing.assert_allclose(back.certified, c)
    import matplotlib

    matplotlib.use("Agg")
    assert sw.plot() is not None
