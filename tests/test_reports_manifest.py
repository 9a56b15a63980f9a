"""docs/results/manifest.json and ``python -m benchmarks.reports``: every committed report folder has its
commands, every command is one the repository's CLIs accept, and a report is made in a staging folder
that replaces the old one only when its commands succeed."""

import importlib.util
import json
import shlex
import sys

import pytest

from benchmarks import reports

DUMMY = {"out": "/tmp/report", "work": "/tmp/work"}


def _argv(line: str) -> list[str]:
    line = line.replace("{out}", DUMMY["out"]).replace("{work}", DUMMY["work"])
    return shlex.split(reports._SUBDIR.sub("/tmp/run", line))


def test_every_committed_report_folder_is_in_the_manifest_and_back(root):
    names = {r.name for r in reports.load_manifest()}
    folders = {p.name for p in (root / "docs" / "results").iterdir() if p.is_dir() and not p.name.startswith(".")}
    # (a folder starting with "." is a report being re-made: benchmarks.reports' staging)
    assert folders == names, {"folders without commands": folders - names, "entries without a folder": names - folders}
    assert [r.name for r in reports.load_manifest() if r.headline] == ["titan_paper_grid"]


def test_every_command_is_accepted_by_its_cli(root, monkeypatch, evaluate_cli):
    from conftest import load_script

    import agents
    from agents.evaluation.config import parse_variant

    evaluate, train = evaluate_cli, load_script("train")

    monkeypatch.chdir(root)
    registered = set(agents.available_policies())
    for report in reports.load_manifest():
        for c in report.commands:
            argv = _argv(c.run)
            assert argv[0] == "python", c.run
            if argv[1] == "evaluate.py":
                args = evaluate.parse_args(argv[2:])
                for name in (args.policies or "").split(","):
                    assert name in registered or (root / name).is_dir() or name.startswith("/tmp/run"), (
                        report.name,
                        name,
                    )
                for variant in args.variant or ():
                    assert variant[0].split("=", 1)[1] in registered, (report.name, variant)
                    parse_variant(variant)  # its options are fields of the policy's settings
            elif argv[1] == "train.py":
                train.build_parser().parse_args(argv[2:])
            else:
                assert argv[1] == "-m" and importlib.util.find_spec(argv[2]) is not None, c.run
            for name in report.keep:
                assert (root / "docs" / "results" / report.name / name).is_file(), (report.name, name)


def test_the_dry_run_prints_every_command_and_runs_nothing(tmp_path, capsys):
    assert reports.main(["--all", "--dry-run", "--root", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    for report in reports.load_manifest():
        assert f"== {report.name}:" in printed
        assert printed.count("python ") >= len(report.commands)
    assert not any(tmp_path.iterdir())


def test_a_report_replaces_its_folder_only_when_its_commands_succeed(tmp_path, capfd):
    write = "import pathlib, sys; pathlib.Path(sys.argv[1]).write_text(sys.argv[2])"
    manifest = {
        "reports": [
            {
                "name": "good",
                "keep": ["README.md"],
                "commands": [
                    f"python -c {shlex.quote(write)} {{out}}/result.txt new",
                    {"run": "python -c \"print('printed')\"", "stdout": "{out}/sub/printed.txt"},
                ],
            },
            {"name": "bad", "commands": ['python -c "import sys; sys.exit(3)"']},
        ]
    }
    path = tmp_path / "manifest.json"
    path.write_text(json.dumps(manifest))
    for name in ("good", "bad"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "result.txt").write_text("old")
    (tmp_path / "good" / "README.md").write_text("hand-written")
    args = ["--manifest", str(path), "--root", str(tmp_path), "--allow-dirty", "--only"]
    assert reports.main([*args, "good"]) == 0
    assert (tmp_path / "good" / "result.txt").read_text() == "new"
    assert (tmp_path / "good" / "sub" / "printed.txt").read_text() == "printed\n"
    assert (tmp_path / "good" / "README.md").read_text() == "hand-written"
    made = json.loads((tmp_path / "good" / "made_by.json").read_text())
    assert made["report"] == "good" and len(made["commit"]) == 40
    with pytest.raises(SystemExit, match="exit status 3"):
        reports.main([*args, "bad"])
    assert (tmp_path / "bad" / "result.txt").read_text() == "old"
    assert reports.main([*args, "nothing"]) == 2
    # --keep-going makes the reports after a failing one, and exits 1 naming the failure
    (tmp_path / "good" / "result.txt").write_text("old")
    assert reports.main(["--keep-going", *args, "bad", "good"]) == 1
    assert (tmp_path / "good" / "result.txt").read_text() == "new"
    assert (tmp_path / "bad" / "result.txt").read_text() == "old"
    assert "1 of 2 report(s) failed: bad" in capfd.readouterr().err


def test_a_bad_manifest_is_refused_with_what_is_allowed(tmp_path):
    path = tmp_path / "manifest.json"
    path.write_text(json.dumps({"reports": [{"name": "x", "commands": ["python evaluate.py --out {outdir}"]}]}))
    with pytest.raises(ValueError, match=r"placeholder \{outdir\}; allowed"):
        reports.load_manifest(path)
    path.write_text(json.dumps({"reports": [{"name": "x", "commands": []}]}))
    with pytest.raises(ValueError, match="no commands"):
        reports.load_manifest(path)
    assert sys.executable in reports.argv_of("python -m x")


def test_status_names_the_commit_of_each_report_and_whether_all_share_one(tmp_path, capsys):
    manifest = {"reports": [{"name": n, "commands": ["python -c pass"]} for n in ("a", "b")]}
    path = tmp_path / "manifest.json"
    path.write_text(json.dumps(manifest))
    args = ["--manifest", str(path), "--root", str(tmp_path), "--status"]
    head = reports._git("rev-parse", "HEAD")
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "made_by.json").write_text(json.dumps({"report": "a", "commit": head}))
    assert reports.main(args) == 1
    printed = capsys.readouterr().out
    assert f"a{' ' * 29} made at {head[:10]}" in printed and "b" + " " * 29 + " not made by the manifest" in printed
    assert "1 of 2 not made by the manifest" in printed
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "made_by.json").write_text(json.dumps({"report": "b", "commit": "0" * 40}))
    assert reports.main(args) == 1
    assert "a commit this clone does not have" in capsys.readouterr().out
    (tmp_path / "b" / "made_by.json").write_text(json.dumps({"report": "b", "commit": head}))
    assert reports.main(args) == 0
    assert f"every report made at one commit, {head[:10]}" in capsys.readouterr().out


def test_the_commands_name_the_report_folders_relative_to_the_repository(tmp_path):
    # an evaluation records its command line in config.json and report.md: no machine's path there
    from pathlib import Path

    assert reports._from_root(reports.RESULTS / ".x.new") == Path("docs/results/.x.new")
    assert reports._from_root(tmp_path / ".x.new") == tmp_path / ".x.new"
    line = reports.expand("python evaluate.py --out {out}", reports._from_root(reports.RESULTS / ".x.new"), tmp_path)
    assert line == "python evaluate.py --out docs/results/.x.new"
