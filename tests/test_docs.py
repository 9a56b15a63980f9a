"""The product's text describes the product: no development history in it (that is git's and
CHANGELOG.md's), and every benchmark it tells a reader to run exists and runs as cited."""

import re
import subprocess

import pytest

# The guard names what it guards against: the vocabulary of a work log, not of a reference.
HISTORY = re.compile(r"\bsessions?\b|\bissues? #?\d+|\bretired in\b|\bthe next (?:person|developer)\b", re.IGNORECASE)
MODULE = re.compile(r"python -m benchmarks\.([a-z_]\w*)")
PATH = re.compile(r"\bbenchmarks/([a-z_]\w*)\.py")  # a path, or a file run as a script
AS_SCRIPT = re.compile(r"python benchmarks/\w+\.py")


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
        text, where = path.read_text(), path.relative_to(root)
        names = set(MODULE.findall(text)) | set(PATH.findall(text))
        gone = sorted(n for n in names if not (root / "benchmarks" / f"{n}.py").is_file())
        missing += [f"{where}: benchmarks/{n}.py" for n in gone]
        # run as a file, a benchmark cannot import the project's packages
        as_script += [f"{where}: {cited}" for cited in AS_SCRIPT.findall(text)]
    assert not missing, "cited benchmarks that do not exist:\n" + "\n".join(missing)
    assert not as_script, "cite benchmarks as `python -m benchmarks.NAME`:\n" + "\n".join(as_script)
