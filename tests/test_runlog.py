"""pwl.io.runlog: the batched CSV log, compact JSON, and the checkpoint pair."""
import hashlib
import json
import math

import numpy as np
import pytest

from pwl.io.runlog import CsvLog, _clean, format_row, read_json, save_checkpoint, write_json


def _expected_line(row, columns):
    """The CSV line of a row by the format's rule (docs/formats.md): floats by
    repr, integers as decimals, strings as they are, a missing column empty."""
    out = []
    for c in columns:
        x = row.get(c, "")
        if isinstance(x, (float, np.floating)):
            out.append(repr(float(x)))
        elif isinstance(x, (int, np.integer)) and not isinstance(x, bool):
            out.append(str(int(x)))
        else:
            out.append(str(x))
    return ",".join(out) + "\n"


def _rows(n):
    rng = np.random.default_rng(0)
    return [{"a": float(rng.standard_normal()), "b": int(k), "c": "stick", "d": np.float64(-0.0),
             "e": np.int64(-k), "f": float("nan"), "g": True} for k in range(n)]


def test_format_row_follows_the_format_rule():
    columns = ("a", "b", "c", "d", "e", "f", "g", "missing")
    for row in _rows(5) + [{"a": 5e-324, "b": -1, "c": "", "d": np.float32(0.1), "e": 3, "f": float("inf")}]:
        assert ",".join(format_row(row, columns)) + "\n" == _expected_line(row, columns)


def test_the_log_writes_whole_batches_and_records_what_it_wrote(tmp_path):
    """Rows reach the file a batch at a time; record() writes the pending ones
    first, and its bytes and SHA-256 are those of the file."""
    path, columns = tmp_path / "log.csv", ("a", "b", "c", "d", "e", "f", "g")
    log = CsvLog(path, columns, batch=4)
    header = ",".join(columns) + "\n"
    rows = _rows(10)
    for k, row in enumerate(rows[:7]):
        log.write(row)
        flushed = 4 * ((k + 1) // 4)  # (a killed run keeps the whole batches)
        assert path.read_text() == header + "".join(_expected_line(r, columns) for r in rows[:flushed])
    rec = log.record()
    data = path.read_bytes()
    assert data.decode() == header + "".join(_expected_line(r, columns) for r in rows[:7])
    assert rec == {"rows": 7, "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    for row in rows[7:]:
        log.write(row)
    log.close()
    assert path.read_text() == header + "".join(_expected_line(r, columns) for r in rows)


def test_a_resumed_log_goes_on_from_its_record(tmp_path):
    path, columns = tmp_path / "log.csv", ("a", "b")
    log = CsvLog(path, columns, batch=3)
    for k in range(5):
        log.write({"a": k / 3, "b": k})
    rec = log.record()
    log.write({"a": 99.0, "b": 99})  # written after the checkpoint, then the run is killed
    log.flush()
    again = CsvLog(path, columns, rows=rec["rows"], record=rec, batch=3)
    for k in range(5, 8):
        again.write({"a": k / 3, "b": k})
    again.close()
    one = CsvLog(tmp_path / "one.csv", columns, batch=100)
    for k in range(8):
        one.write({"a": k / 3, "b": k})
    one.close()
    assert path.read_bytes() == (tmp_path / "one.csv").read_bytes()


def test_json_is_compact_and_reads_back_cleaned(tmp_path):
    """NaN and infinities become null, numpy values Python ones, at any depth
    (inside lists of numbers too), and the text is json's compact form."""
    obj = {"x": [1.0, 2.5, float("nan")], "y": np.array([[1.0, np.inf], [0.5, -0.0]]), "z": [np.int64(3), 4],
           "w": [np.float64(0.1), 1], "v": np.array([1, 2], dtype=np.int32), "b": np.bool_(True),
           "n": None, "s": "text", "t": (1.0, float("-inf")), "k": {3: np.float64(np.nan)},
           "big": np.linspace(0.0, 1.0, 50), "ok": [0.0, -1.5, 7]}
    expect = {"x": [1.0, 2.5, None], "y": [[1.0, None], [0.5, -0.0]], "z": [3, 4], "w": [0.1, 1], "v": [1, 2],
              "b": True, "n": None, "s": "text", "t": [1.0, None], "k": {"3": None},
              "big": [float(x) for x in np.linspace(0.0, 1.0, 50)], "ok": [0.0, -1.5, 7]}
    path = tmp_path / "a.json"
    write_json(path, obj)
    text = path.read_text()
    assert json.loads(text) == expect and read_json(path) == expect
    assert text == json.dumps(expect, separators=(",", ":")) + "\n"
    assert math.copysign(1.0, json.loads(text)["y"][1][1]) == -1.0
    assert _clean(obj) == expect


def test_json_refuses_what_it_cannot_write(tmp_path):
    with pytest.raises(TypeError):
        write_json(tmp_path / "a.json", {"x": object()})


def test_checkpoint_names_its_arrays_and_removes_the_previous_ones(tmp_path):
    arrays = {"u": np.arange(3.0)}
    first = save_checkpoint(tmp_path, arrays, {"n_events_rows": 1, "n_piece_rows": 2})
    assert first == "checkpoint-1-2.npz" and read_json(tmp_path / "checkpoint.json")["arrays"] == first
    second = save_checkpoint(tmp_path, arrays, {"n_events_rows": 3, "n_piece_rows": 4}, first)
    assert not (tmp_path / first).exists() and (tmp_path / second).exists()
    third = save_checkpoint(tmp_path, arrays, {"n_events_rows": 5, "n_piece_rows": 6})  # previous read from the file
    assert not (tmp_path / second).exists() and (tmp_path / third).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint-5-6.npz", "checkpoint.json"]
