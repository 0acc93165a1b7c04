"""Unit tests for service.analysis.metrics: hand-computed indexes, exp1 on a synthetic table."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from forceplan.service.analysis.metrics import (
    PAPER_TABLE1,
    Index,
    comparison_table,
    exp1_indexes,
    index,
    metrics_json,
)
from forceplan.service.analysis.report import print_report, report
from forceplan.service.analysis.telemetry import CycleRecord, CycleTable, Recorder


def test_index_hand_computed() -> None:
    ix = index("e", [3.0, -4.0, 0.0, 1.0], "mm")
    # RMSE = sqrt((9 + 16 + 0 + 1) / 4) = sqrt(6.5); MAE = 8 / 4 = 2; L∞ = 4
    assert ix.rmse == pytest.approx(math.sqrt(6.5))
    assert ix.mae == pytest.approx(2.0)
    assert ix.linf == 4.0
    assert ix.unit == "mm" and ix.span is None and ix.percent() is None


def test_index_span_and_percent() -> None:
    ix = index("e_fz", [0.5, -0.5], "N", reference=[1.0, 4.0, 10.0, 7.0])
    assert ix.span == pytest.approx(9.0)
    pct = ix.percent()
    assert pct is not None
    assert pct["rmse"] == pytest.approx(100 * 0.5 / 9)
    assert pct["mae"] == pytest.approx(100 * 0.5 / 9)
    assert pct["linf"] == pytest.approx(100 * 0.5 / 9)
    # a 2-D reference: the largest per-axis peak-to-peak (x: 2, y: 5)
    ix2 = index("e", [1.0], "mm", reference=[[0.0, 0.0], [2.0, -5.0], [1.0, 0.0]])
    assert ix2.span == pytest.approx(5.0)
    assert Index("e", 1.0, 1.0, 1.0, "mm", span=0.0).percent() is None


def test_index_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="non-empty"):
        index("e", [], "mm")
    with pytest.raises(ValueError, match="1-D"):
        index("e", [[1.0, 2.0]], "mm")
    with pytest.raises(ValueError, match="non-finite"):
        index("e", [1.0, math.nan], "mm")


def test_paper_table1_values() -> None:
    assert [ix.error for ix in PAPER_TABLE1["exp1"]] == ["e", "e_fz"]
    e, efz = PAPER_TABLE1["exp1"]
    assert (e.rmse, e.mae, e.linf, e.unit) == (0.9040, 0.9010, 1.2708, "mm")
    assert (efz.rmse, efz.mae, efz.linf, efz.unit) == (0.5855, 0.4789, 1.8679, "N")
    assert len(PAPER_TABLE1["exp2"]) == 3 and len(PAPER_TABLE1["exp3"]) == 3
    assert PAPER_TABLE1["exp3"][1].unit == "deg"
    for rows in PAPER_TABLE1.values():  # RMSE ≥ MAE and L∞ ≥ RMSE for any signal
        for ix in rows:
            assert ix.linf >= ix.rmse >= ix.mae > 0


def synthetic_exp1(n: int = 400, dt: float = 0.04) -> tuple[CycleTable, np.ndarray, np.ndarray]:
    """A circle on the inclined plane with a known position and force error."""
    phi = math.radians(43.5)
    recs = []
    pos_err = np.zeros(n)
    f_err = np.zeros(n)
    for k in range(n):
        t = k * dt
        th = 2 * math.pi * t / 60.0
        x0 = np.array(
            [0.9 + 0.04 * math.sin(th), 0.04 * math.cos(phi) * math.cos(th), 0.5]
        ) + np.array([0.0, 0.0, 0.04 * math.sin(phi) * math.cos(th)])
        d = 0.001 * (1.0 + 0.5 * math.sin(3 * th))  # 0.5 .. 1.5 mm
        x = x0 + d * np.array([0.6, 0.0, 0.8])
        fd = 1.0 + 9.0 * (1.0 - math.exp(-0.1 * t))
        ef = 0.3 * math.cos(5 * th)
        f = fd - ef
        state = "approach" if k < 50 else "track"
        if k == 60:
            x = np.array([0.0, 0.0, 0.0])  # a huge error outside the window tested below
        pos_err[k] = np.linalg.norm(x - x0) * 1e3
        f_err[k] = ef
        recs.append(
            CycleRecord(
                t=t,
                arm="rob1",
                state=state,
                q=[0.0] * 6,
                q_d=[0.0] * 6,
                x=x.tolist(),
                x_0=x0.tolist(),
                x_d=x0.tolist(),
                f=[0.0, 0.0, f],
                f_d=[0.0, 0.0, fd],
                e_f=[0.0, 0.0, ef],
                x_f=[0.0, 0.0, 0.0],
                outer=True,
                latency_s=0.0,
            )
        )
    return CycleTable.from_records(recs), pos_err, f_err


def test_exp1_indexes_synthetic() -> None:
    table, pos_err, f_err = synthetic_exp1()
    window = (3.0, 15.0)
    e, efz = exp1_indexes(table, window=window)
    sel = (table.t >= window[0]) & (table.t <= window[1])  # all in "track" (t ≥ 2 s)
    assert e.error == "e" and e.unit == "mm" and efz.error == "e_fz" and efz.unit == "N"
    assert e.rmse == pytest.approx(math.sqrt(np.mean(pos_err[sel] ** 2)))
    assert e.mae == pytest.approx(np.mean(pos_err[sel]))
    assert e.linf == pytest.approx(np.max(pos_err[sel]))
    assert 0.5 <= e.mae <= 1.5 and e.linf <= 1.5 + 1e-9
    assert efz.rmse == pytest.approx(math.sqrt(np.mean(f_err[sel] ** 2)))
    assert efz.linf == pytest.approx(np.max(np.abs(f_err[sel])))
    # spans: the circle's x range within the window, f_d's rise within the window
    assert e.span == pytest.approx(float(np.max(np.ptp(table.x_0[sel] * 1e3, axis=0))))
    fd = table.f_d[sel, 2]
    assert efz.span == pytest.approx(float(fd.max() - fd.min()))


def test_exp1_indexes_track_only_and_outlier() -> None:
    table, pos_err, _ = synthetic_exp1()
    e, _efz = exp1_indexes(table, window=None)
    track = table.state == "track"
    # the sample at k = 60 (t = 2.4 s, in track) is a huge error: it must be counted
    assert e.linf == pytest.approx(np.max(pos_err[track]))
    assert e.linf > 100.0
    assert e.mae == pytest.approx(np.mean(pos_err[track]))
    # approach samples (k < 50) are excluded
    assert not np.isclose(e.mae, np.mean(pos_err))


def test_exp1_indexes_skips_non_finite_and_empty() -> None:
    table, pos_err, _ = synthetic_exp1(n=120)
    table.f[100, 2] = math.nan
    e, efz = exp1_indexes(table, window=(2.5, 10.0))
    assert math.isfinite(efz.rmse)
    sel = (table.t >= 2.5) & (table.t <= 10.0)
    sel[100] = False
    assert e.mae == pytest.approx(np.mean(pos_err[sel]))
    with pytest.raises(ValueError, match="no finite samples"):
        exp1_indexes(table, window=(100.0, 200.0))


def test_metrics_json_shape() -> None:
    ix = [index("e", [1.0, -1.0], "mm", reference=[0.0, 80.0]), index("e_fz", [2.0], "N")]
    doc = metrics_json("exp1", 25.0, ix, samples=2, arm="rob1")
    json.dumps(doc, allow_nan=False)
    assert doc["experiment"] == "exp1" and doc["outer_rate_hz"] == 25.0
    assert doc["samples"] == 2 and doc["arm"] == "rob1"
    first = doc["indexes"][0]
    assert first["error"] == "e" and first["unit"] == "mm"
    assert first["rmse"] == 1.0 and first["mae"] == 1.0 and first["linf"] == 1.0
    assert first["percent"] == pytest.approx({"rmse": 1.25, "mae": 1.25, "linf": 1.25})
    assert doc["indexes"][1]["percent"] is None


def test_comparison_table_verdicts() -> None:
    paper = PAPER_TABLE1["exp1"]
    ours = [
        Index("e", 0.5, 0.5, 0.9, "mm"),  # better on all three
        Index("e_fz", 0.6, 0.4, 2.0, "N"),  # mixed: MAE better only
        Index("e_other", 1.0, 1.0, 1.0, "N"),  # not in the paper
    ]
    table = comparison_table(ours, paper)
    assert table.row_count == 3
    console = Console(width=200, record=True, color_system=None)
    console.print(table)
    text = console.export_text()
    lines = {ln.split()[1]: ln for ln in text.splitlines() if ln.startswith("│ e")}
    assert lines["e"].split("│")[-2].strip() == "ours" and "0.9040" in lines["e"]
    assert "ours 1/3" in lines["e_fz"] and "1.8679" in lines["e_fz"]
    assert lines["e_other"].split("│")[-2].strip() == "—"  # not in the paper: no verdict


def test_report_end_to_end(tmp_path: Path) -> None:
    table, pos_err, _ = synthetic_exp1(n=200)
    path = tmp_path / "run.mcap"
    meta = {"experiment": "exp1", "outer_rate_hz": 25.0, "metrics_window": [3.0, 7.0]}
    with Recorder(path, meta=meta) as rec:
        for k in range(len(table)):
            rec.write_cycle(
                CycleRecord(
                    t=float(table.t[k]),
                    arm="rob1",
                    state=str(table.state[k]),
                    q=table.q[k].tolist(),
                    q_d=table.q_d[k].tolist(),
                    x=table.x[k].tolist(),
                    x_0=table.x_0[k].tolist(),
                    x_d=table.x_d[k].tolist(),
                    f=table.f[k].tolist(),
                    f_d=table.f_d[k].tolist(),
                    e_f=table.e_f[k].tolist(),
                    x_f=table.x_f[k].tolist(),
                    outer=bool(table.outer[k]),
                    latency_s=0.001,
                )
            )
    result = report(path, tmp_path / "out")
    assert result.experiment == "exp1" and result.arm == "rob1"
    assert [ix.error for ix in result.indexes] == ["e", "e_fz"]
    sel = (table.t >= 3.0) & (table.t <= 7.0)
    assert result.indexes[0].linf == pytest.approx(np.max(pos_err[sel]))
    doc = json.loads(result.metrics_path.read_text())
    assert doc["experiment"] == "exp1" and doc["outer_rate_hz"] == 25.0
    assert doc["indexes"][0]["rmse"] == pytest.approx(result.indexes[0].rmse)
    assert len(result.plots) == 4
    for p in result.plots:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    console = Console(width=200, record=True, color_system=None)
    print_report(result, console)
    assert "0.9040" in console.export_text()


def test_exp1_split_into_in_plane_and_normal_parts() -> None:
    table, pos_err, _ = synthetic_exp1()
    window = (3.0, 15.0)
    sel = (table.t >= window[0]) & (table.t <= window[1])
    # The synthetic error is d (0.6, 0, 0.8): with normal (0, 0, 1) it is 0.8 d normal and
    # 0.6 d in-plane.
    *_, e_t, e_n = exp1_indexes(table, window=window, normal=np.array([0.0, 0.0, 2.0]))
    assert e_t.error == "e_t" and e_n.error == "e_n"
    assert e_t.rmse == pytest.approx(0.6 * math.sqrt(np.mean(pos_err[sel] ** 2)))
    assert e_n.mae == pytest.approx(0.8 * np.mean(pos_err[sel]))
    assert e_n.linf == pytest.approx(0.8 * np.max(pos_err[sel]))
