"""results.csv: rows written whole, every row validated on reading, bad rows dropped and flown
again on resume, clear errors naming the file and the line (issue 11, items 1 and 6)."""

from __future__ import annotations

import os
import shutil

import pandas as pd
import pytest

from agents.evaluation import DETERMINISTIC_COLUMNS, EvalConfig, ResultsWriter, read_results, run_evaluation
from agents.evaluation.results import COLUMNS, format_row, scan_results

CONFIG = {"policies": ("homing", "unguided"), "grid": "paper", "wind": "none", "seeds": 1, "workers": 1}


@pytest.fixture(scope="module")
def done_run(tmp_path_factory):
    """A finished 26-episode run (no report); tests work on copies."""
    out = tmp_path_factory.mktemp("results") / "run"
    run_evaluation(EvalConfig(**CONFIG, out=str(out)), report=False)
    return out


@pytest.fixture
def run_copy(done_run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(done_run, out)
    return out


def _lines(out) -> list[bytes]:
    return (out / "results.csv").read_bytes().split(b"\n")


def _resume(out) -> tuple[pd.DataFrame, list]:
    events = []
    df = run_evaluation(EvalConfig(**CONFIG, out=str(out)), progress=events.append, report=False)
    return df, events


def _same_rows(df, reference_dir) -> None:
    cols = list(DETERMINISTIC_COLUMNS)
    pd.testing.assert_frame_equal(df[cols], read_results(reference_dir / "results.csv")[cols])


def test_each_row_is_one_write(tmp_path, monkeypatch):
    writes = []
    real = os.write
    monkeypatch.setattr(os, "write", lambda fd, data: writes.append(bytes(data)) or real(fd, data))
    w = ResultsWriter(tmp_path / "results.csv")
    row = {c: 0 for c in COLUMNS} | {"policy": "p", "wind": "none", "error": "x\ny", "policy_stats": "{" + "1" * 20000}
    w.write(row)
    w.close()
    assert len(writes) == 2  # the header, then the whole row at once (a 20 kB row too)
    assert writes[1] == format_row(row).encode() and writes[1].endswith(b"\r\n") and b"x y" in writes[1]


def test_torn_last_row_is_dropped_and_flown_again(run_copy, done_run):
    lines = _lines(run_copy)
    last = lines[-2]  # lines[-1] is the empty piece after the final line end
    torn = b"\n".join(lines[:-2]) + b"\n" + last[: len(last) - 6]  # cut inside its wall_time, no line end
    (run_copy / "results.csv").write_bytes(torn)
    with pytest.raises(ValueError, match=r"results.csv, line 27: the last line has no line end"):
        read_results(run_copy / "results.csv")
    df, events = _resume(run_copy)
    assert [e for e in events if "policy" in e] and len([e for e in events if "policy" in e]) == 1
    assert events[0]["dropped"] and "line 27" in events[0]["dropped"][0]
    assert len(df) == 26 and not df.duplicated(["policy", "r0_scale", "v0_scale", "seed"]).any()
    _same_rows(df, done_run)
    assert last[: len(last) - 6].decode() in (run_copy / "results.dropped.csv").read_text()


def test_a_row_glued_to_a_fragment_is_dropped_and_both_are_flown_again(run_copy, done_run):
    """The old failure: a torn row with the next row appended straight onto it (40 fields on a line)."""
    lines = _lines(run_copy)
    glued = lines[5][:30] + lines[6]
    (run_copy / "results.csv").write_bytes(b"\n".join(lines[:5] + [glued] + lines[7:]))
    df, events = _resume(run_copy)
    assert len([e for e in events if "policy" in e]) == 2
    assert "line 6" in events[0]["dropped"][0] and "fields" in events[0]["dropped"][0]
    assert len(df) == 26
    _same_rows(df, done_run)


def test_a_repeated_row_is_dropped_not_counted_twice(run_copy, done_run):
    lines = _lines(run_copy)
    (run_copy / "results.csv").write_bytes(b"\n".join(lines[:-1] + [lines[3], b""]))
    with pytest.raises(ValueError, match="line 4: repeats the episode"):
        read_results(run_copy / "results.csv")
    df, events = _resume(run_copy)
    assert not [e for e in events if "policy" in e]  # nothing to fly: the later copy is kept
    assert len(df) == 26
    _same_rows(df, done_run)


@pytest.mark.parametrize(
    "mutate, reason",
    [
        (lambda b: b + b" not a row\n", f"1 fields; a row has {len(COLUMNS)}"),
        (lambda b: b.replace(b"none,", b"none,abc", 1), "miss_distance = 'abc"),
        (lambda b: b[:400] + b"\xff" + b[401:], "not UTF-8 text (byte 0xff"),
        (lambda b: b.replace(b",0,,", b",2,,", 1), "failed = 2; allowed: 0 to 1"),
    ],
    ids=["not-a-row", "text-in-a-number", "bad-byte", "failed-flag"],
)
def test_corrupt_file_error_names_file_line_and_remedy(run_copy, evaluate_cli, mutate, reason):
    path = run_copy / "results.csv"
    path.write_bytes(mutate(path.read_bytes()))
    with pytest.raises(SystemExit) as exc:
        evaluate_cli.main(["--report-only", str(run_copy)])
    message = str(exc.value.code)
    assert message.startswith(f"error: {path}, line ") and reason in message, message
    assert "Delete the bad line(s), or resume the run" in message
    bad = scan_results(path).bad
    assert len(bad) == 1 and f"line {bad[0].line}:" in message


def test_a_wrong_header_is_refused(tmp_path):
    (tmp_path / "results.csv").write_text("a,b,c\n1,2,3\n")
    with pytest.raises(ValueError, match=r"results.csv, line 1: 'a,b,c' is not the header"):
        read_results(tmp_path / "results.csv")


def test_an_episode_seed_of_another_base_seed_is_a_bad_row(run_copy):
    assert not scan_results(run_copy / "results.csv", base_seed=0).bad
    assert len(scan_results(run_copy / "results.csv", base_seed=1).bad) == 26


def test_the_console_says_what_was_dropped(run_copy, done_run, evaluate_cli, capsys):
    lines = _lines(run_copy)
    (run_copy / "results.csv").write_bytes(b"\n".join(lines[:-2]) + b"\n" + lines[-2][:40])
    argv = ["--policies", "homing,unguided", "--wind", "none", "--seeds", "1", "--workers", "1", "--no-progress"]
    assert evaluate_cli.main([*argv, "--out", str(run_copy)]) == 0
    captured = capsys.readouterr()
    assert f"dropped {run_copy / 'results.csv'}, line 27: the last line has no line end" in captured.err
    assert "26 episodes (26 completed, 0 failed)" in captured.out
    _same_rows(read_results(run_copy / "results.csv"), done_run)


@pytest.mark.parametrize("name", ["config.json", "trajectories.npz"])
def test_a_corrupt_side_file_is_named(run_copy, evaluate_cli, name):
    (run_copy / name).write_bytes(b"\xff garbage")
    with pytest.raises(SystemExit) as exc:
        evaluate_cli.main(["--report-only", str(run_copy)])
    assert str(exc.value.code).startswith(f"error: {run_copy / name}")
    if name == "config.json":
        with pytest.raises(ValueError, match="config.json is not the JSON that evaluate.py writes"):
            run_evaluation(EvalConfig(**CONFIG, out=str(run_copy)), report=False)
