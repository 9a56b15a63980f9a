"""Shared fixtures. The repository root's scripts are loaded by path (no sys.path edits)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load_script(name: str):
    """The module of the repository-root script ``name`` (e.g. "evaluate"), loaded from its file."""
    spec = importlib.util.spec_from_file_location(f"_script_{name}", ROOT / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def evaluate_cli():
    """evaluate.py as a module (``evaluate_cli.main(argv)``)."""
    return load_script("evaluate")


@pytest.fixture
def tiny_config(tmp_path):
    """``tiny_config(name, **overrides)``: an EvalConfig of homing and unguided on the paper grid in
    still air, 1 seed, 1 worker, writing to ``tmp_path / name``."""
    from agents.evaluation import EvalConfig

    def make(name: str = "run", **kw) -> EvalConfig:
        base = {
            "policies": ("homing", "unguided"),
            "grid": "paper",
            "wind": "none",
            "seeds": 1,
            "workers": 1,
            "out": str(tmp_path / name),
        }
        return EvalConfig(**{**base, **kw})

    return make


@pytest.fixture(scope="session")
def cli_run(tmp_path_factory):
    """``evaluate.py --policies homing,unguided --wind none --seeds 1 --workers 2`` run once, in a
    subprocess; its output directory."""
    out = tmp_path_factory.mktemp("eval") / "run"
    cmd = [sys.executable, str(ROOT / "evaluate.py"), "--policies", "homing,unguided", "--grid", "paper"]
    cmd += ["--wind", "none", "--seeds", "1", "--workers", "2", "--out", str(out), "--no-progress"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    (out / "console.txt").write_text(proc.stdout)
    return out
