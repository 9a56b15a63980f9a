"""Re-make the committed reports of docs/results/ at the current commit, from their manifest.

    python -m benchmarks.reports --list
    python -m benchmarks.reports --all [--dry-run] [--allow-dirty] [--keep-going] [--root docs/results]
    python -m benchmarks.reports --only NAME [NAME ...] [--dry-run]
    python -m benchmarks.reports --status

``docs/results/manifest.json`` lists every report folder and the commands that make it, in order.
In a command ``{out}`` is the report's folder, ``{work}`` a scratch folder, ``{subdir:PATH}`` the
one directory inside PATH (the run directory that ``train.py --out PATH`` makes); a command given as
``{"run": ..., "stdout": FILE}`` writes its standard output to FILE, and ``"fresh": PATH`` removes
PATH before it runs (a merge's output, so that a resumed report merges again).

A report is made in ``ROOT/.NAME.new`` and replaces ``ROOT/NAME`` only when every command has
succeeded; the files named in its ``keep`` (hand-written READMEs) are carried over from the old
folder, and ``made_by.json`` records the commit and the commands. An interrupted report resumes:
run the same command again (``evaluate.py`` resumes its folders; training starts afresh).
A failing command stops the queue, unless ``--keep-going``: then the reports after it are made, the
failures are listed at the end and the exit status is 1. ``--dry-run`` prints the commands and runs
nothing. Without ``--allow-dirty`` a working tree with uncommitted changes is refused, so that the
commit in ``made_by.json`` is the code that flew.

``--status`` says, for each report, the commit that made it (or that the manifest has not made it)
and whether the code has changed since: any file outside ``docs/`` and ``tests/`` other than a
markdown file. It exits 0 only when every report was made by the manifest at one commit.
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
MANIFEST = RESULTS / "manifest.json"
PLACEHOLDERS = ("out", "work")
_SUBDIR = re.compile(r"\{subdir:([^{}]+)\}")
_FIELD = re.compile(r"\{([a-z]+)(?::[^{}]*)?\}")


@dataclass(frozen=True)
class Command:
    run: str  # the command line as the manifest writes it
    stdout: str | None = None
    fresh: str | None = None


@dataclass(frozen=True)
class Report:
    name: str
    what: str
    commands: tuple[Command, ...]
    keep: tuple[str, ...] = ()
    headline: bool = False


def load_manifest(path: Path = MANIFEST) -> list[Report]:
    """The manifest's reports, checked: unique folder names, known placeholders, at least one command."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: cannot read the manifest ({exc})") from exc
    reports, seen = [], set()
    for i, entry in enumerate(doc.get("reports", [])):
        name = entry.get("name", "")
        if not re.fullmatch(r"[a-z0-9_]+", name) or name in seen:
            raise ValueError(f"{path}: report {i} has name {name!r}; allowed: a new folder name of [a-z0-9_]")
        seen.add(name)
        commands = []
        for c in entry.get("commands", []):
            c = {"run": c} if isinstance(c, str) else dict(c)
            unknown = set(c) - {"run", "stdout", "fresh"}
            if unknown or not isinstance(c.get("run"), str):
                raise ValueError(f"{path}: {name}: command {c!r}; allowed: a string or {{run, stdout, fresh}}")
            for text in filter(None, (c["run"], c.get("stdout"), c.get("fresh"))):
                bad = [f for f in _FIELD.findall(text) if f not in (*PLACEHOLDERS, "subdir")]
                if bad:
                    raise ValueError(
                        f"{path}: {name}: placeholder {{{bad[0]}}}; allowed: {{out}}, {{work}}, {{subdir:PATH}}"
                    )
            commands.append(Command(c["run"], c.get("stdout"), c.get("fresh")))
        if not commands:
            raise ValueError(f"{path}: {name} has no commands")
        reports.append(
            Report(
                name,
                entry.get("what", ""),
                tuple(commands),
                tuple(entry.get("keep", ())),
                bool(entry.get("headline", False)),
            )
        )
    if not reports:
        raise ValueError(f"{path}: no reports")
    return reports


def expand(text: str, out: Path, work: Path, resolve: bool = True) -> str:
    """``text`` with {out} and {work} filled in and, when ``resolve``, each {subdir:PATH} by the one
    directory inside PATH (a ``ValueError`` unless there is exactly one)."""
    text = text.replace("{out}", str(out)).replace("{work}", str(work))
    if not resolve:
        return text

    def one(m: re.Match) -> str:
        parent = Path(m.group(1))
        where = parent if parent.is_absolute() else ROOT / parent  # the commands run in ROOT
        dirs = [d.name for d in where.iterdir() if d.is_dir()] if where.is_dir() else []
        if len(dirs) != 1:
            raise ValueError(f"{{subdir:{parent}}}: {len(dirs)} directories in {parent}; allowed: exactly one")
        return str(parent / dirs[0])

    return _SUBDIR.sub(one, text)


def argv_of(line: str) -> list[str]:
    """The argument vector of a manifest command; ``python`` is this interpreter."""
    argv = shlex.split(line)
    return [sys.executable, *argv[1:]] if argv and argv[0] == "python" else argv


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()


def _from_root(path: Path) -> Path:
    """``path`` relative to ROOT when it lies inside it (without resolving links), else as given."""
    path = Path(path).absolute()
    return path.relative_to(ROOT) if path.is_relative_to(ROOT) else path


def make(report: Report, root: Path, commit: str, dry_run: bool = False) -> None:
    """Run ``report``'s commands into ``root/.NAME.new``, then put it in place of ``root/NAME``."""
    final, out, work = root / report.name, root / f".{report.name}.new", root / f".{report.name}.work"
    print(f"== {report.name}: {report.what}", flush=True)
    # the command lines name the folders relative to ROOT, where they run, so that the reports record
    # no machine's path (an evaluation writes its command into config.json and report.md)
    out_arg, work_arg = _from_root(out), _from_root(work)
    for c in report.commands:
        line = expand(c.run, out_arg, work_arg, resolve=not dry_run)
        redirect = f" > {expand(c.stdout, out_arg, work_arg, False)}" if c.stdout else ""
        print(f"   {line}{redirect}", flush=True)
        if dry_run:
            continue
        if c.fresh:
            shutil.rmtree(expand(c.fresh, out, work, False), ignore_errors=True)
        out.mkdir(parents=True, exist_ok=True)
        work.mkdir(parents=True, exist_ok=True)
        if c.stdout:
            target = Path(expand(c.stdout, out, work, False))
            target.parent.mkdir(parents=True, exist_ok=True)
            with target.open("w") as fh:
                done = subprocess.run(argv_of(line), cwd=ROOT, stdout=fh)
        else:
            done = subprocess.run(argv_of(line), cwd=ROOT)
        if done.returncode != 0:
            raise SystemExit(
                f"error: {report.name}: exit status {done.returncode} from: {line}\n(resume: the same command)"
            )
    if dry_run:
        return
    for name in report.keep:
        if (final / name).is_file():
            shutil.copy2(final / name, out / name)
    made = {"report": report.name, "commit": commit, "commands": [c.run for c in report.commands]}
    (out / "made_by.json").write_text(json.dumps(made, indent=2) + "\n")
    shutil.rmtree(work, ignore_errors=True)
    if final.exists():
        shutil.rmtree(final)
    out.rename(final)
    print(f"   -> {final}", flush=True)


DOCS_ONLY = (":(exclude)docs", ":(exclude)tests", ":(exclude,glob)**/*.md")


def made_at(report: Report, root: Path) -> str | None:
    """The commit recorded in ``root/NAME/made_by.json``; ``None`` when the folder has none."""
    try:
        return json.loads((root / report.name / "made_by.json").read_text())["commit"]
    except (OSError, json.JSONDecodeError, KeyError, TypeError):
        return None


def code_changed_since(commit: str) -> list[str] | None:
    """The files outside the docs (``DOCS_ONLY``) that differ between ``commit`` and the working tree;
    ``None`` when this clone does not have ``commit``."""
    try:
        _git("cat-file", "-e", f"{commit}^{{commit}}")
    except subprocess.CalledProcessError:
        return None
    return _git("diff", "--name-only", commit, "--", ".", *DOCS_ONLY).splitlines()


def _state(commit: str | None, changed: list[str] | None) -> str:
    if commit is None:
        return "not made by the manifest"
    if changed is None:
        return f"made at {commit[:10]}, a commit this clone does not have"
    if not changed:
        return f"made at {commit[:10]}, code unchanged since"
    more = " ..." if len(changed) > 3 else ""
    return f"made at {commit[:10]}, code changed since in {len(changed)} file(s): {', '.join(changed[:3])}{more}"


def status(reports: list[Report], root: Path) -> int:
    """Print each report's state; 0 when all were made by the manifest at one commit, else 1."""
    commits = {r.name: made_at(r, root) for r in reports}
    made = {c for c in commits.values() if c is not None}
    changed = {c: code_changed_since(c) for c in made}  # one git diff per commit, not per report
    for r in reports:
        c = commits[r.name]
        print(f"{r.name:<30} {_state(c, changed.get(c))}")
    missing = sum(c is None for c in commits.values())
    one = len(made) == 1 and not missing
    print(
        f"every report made at one commit, {next(iter(made))[:10]}"
        if one
        else f"not at one commit: {missing} of {len(reports)} not made by the manifest, "
        f"the rest at {len(made)} commit(s)"
    )
    return 0 if one else 1


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--all", action="store_true", help="every report of the manifest")
    which.add_argument("--only", nargs="+", metavar="NAME", help="these reports")
    which.add_argument("--list", action="store_true", help="list the reports and exit")
    which.add_argument(
        "--status", action="store_true", help="which reports were made, at which commit; exit 1 unless all at one"
    )
    p.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    p.add_argument(
        "--keep-going", action="store_true", help="after a failing report, make the others; exit 1 at the end"
    )
    p.add_argument("--allow-dirty", action="store_true", help="run with uncommitted changes in the working tree")
    p.add_argument("--root", type=Path, default=RESULTS, help="where the report folders go (default: docs/results)")
    p.add_argument("--manifest", type=Path, default=MANIFEST, help="the manifest (default: docs/results/manifest.json)")
    a = p.parse_args(argv)
    try:
        reports = load_manifest(a.manifest)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if a.list:
        for r in reports:
            print(f"{r.name:<30} {r.what}")
        return 0
    if a.status:
        return status(reports, a.root)
    by_name = {r.name: r for r in reports}
    unknown = [n for n in a.only or () if n not in by_name]
    if unknown:
        print(f"error: unknown report(s) {unknown}; allowed: {sorted(by_name)}", file=sys.stderr)
        return 2
    chosen = reports if a.all else [by_name[n] for n in a.only]
    commit = _git("rev-parse", "HEAD")
    if not a.dry_run and not a.allow_dirty and _git("status", "--porcelain", "--untracked-files=no"):
        print("error: the working tree has uncommitted changes; commit them or pass --allow-dirty", file=sys.stderr)
        return 2
    print(f"commit {commit}{' (dry run)' if a.dry_run else ''}", flush=True)
    failed = []
    for r in chosen:
        try:
            make(r, a.root, commit, a.dry_run)
        except SystemExit as exc:
            if not a.keep_going:
                raise
            print(exc, file=sys.stderr, flush=True)
            failed.append(r.name)
    if failed:
        print(f"error: {len(failed)} of {len(chosen)} report(s) failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
