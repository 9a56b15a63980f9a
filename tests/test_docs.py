"""The product's text describes the product: no development history in it (that is git's and
CHANGELOG.md's), and every benchmark it tells a reader to run exists and runs as cited."""

import re
import subprocess

import pytest

# Words of a work log, not of a reference: sessions, issue numbers, retirements, hand-overs.
HISTORY = re.compile(r"\bsessions?\b|\bissues? #?\d+|\bretired in\b|\bthe next (?:person|developer)\b", re.IGNORECASE)
BENCHMARK = re.compile(r"python -m benchmarks\.([a-z_][a-z0-9_]*)|python benchmarks/([a-z_][a-z0-9_]*)\.py")
BENCHMARK_FILE = re.compile(r"\bbenchmarks/([a-z_][a-z0-9_]*)\.py")


def _product_texts(root):
    listed = subprocess.run(["git", "ls-files", "*.md"], cwd=root, capture_output=True, text=True, check=True)
    paths = [root / p for p in listed.stdout.split() if p != "CHANGELOG.md"]
    if not paths:
        pytest.skip("not a git checkout")
    return paths


def test_the_docs_hold_no_development_history(root):
    hits = []
    for path in _product_texts(root):
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if HISTORY.search(line):
                hits.append(f"{path.relative_to(root)}:{n}: {line.strip()[:100]}")
    assert not hits, "history belongs in git and CHANGELOG.md:\n" + "\n".join(hits)


def test_every_benchmark_the_docs_cite_exists_and_is_run_as_a_module(root):
    missing, as_script = [], []
    for path in _product_texts(root):
        text = path.read_text()
        names = {module or script for module, script in BENCHMARK.findall(text)} | set(BENCHMARK_FILE.findall(text))
        gone = [n for n in sorted(names) if not (root / "benchmarks" / f"{n}.py").is_file()]
        missing += [f"{path.relative_to(root)}: benchmarks/{n}.py" for n in gone]
        for _, script in BENCHMARK.findall(text):
            if script:  # run as a file, a benchmark cannot import the project's packages
                as_script.append(f"{path.relative_to(root)}: python benchmarks/{script}.py")
    assert not missing, "cited benchmarks that do not exist:\n" + "\n".join(missing)
    assert not as_script, "cite benchmarks as `python -m benchmarks.NAME`:\n" + "\n".join(as_script)
