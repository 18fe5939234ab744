"""The layer contract of docs/architecture.md, checked by import-linter (``[tool.importlinter]`` in
pyproject.toml): a layer imports only the layers below it, function-level imports included.
import-linter comes with the test extra (``pip install -e '.[test]'``); without it these tests fail."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINT = ("import sys; from importlinter.cli import lint_imports; "
        "sys.exit(lint_imports(config_filename='pyproject.toml', no_cache=True, no_logo=True))")


def _lint(root: Path) -> subprocess.CompletedProcess:
    """Run import-linter on the package under ``root`` (its pyproject.toml), in a fresh interpreter."""
    env = {**os.environ, "PYTHONPATH": str(root)}
    return subprocess.run([sys.executable, "-c", LINT], cwd=root, env=env, capture_output=True, text=True,
                          check=False)


def test_layer_contract_is_kept():
    out = _lint(ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "1 kept, 0 broken" in out.stdout


def test_an_upward_import_breaks_the_contract(tmp_path):
    # A copy of the package where env imports learn (a layer above it): the same check must fail
    # and name the import, so a green test above means the contract is really read.
    shutil.copytree(ROOT / "hetnet_uav", tmp_path / "hetnet_uav", symlinks=True,
                    ignore=shutil.ignore_patterns("__pycache__", "conf"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    core = tmp_path / "hetnet_uav" / "env" / "core.py"
    core.write_text(core.read_text() + "\n\ndef _upward():\n    from hetnet_uav.learn import factory  # noqa\n")
    out = _lint(tmp_path)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "0 kept, 1 broken" in out.stdout
    assert "hetnet_uav.env.core -> hetnet_uav.learn.factory" in out.stdout
