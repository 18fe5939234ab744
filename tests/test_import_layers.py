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


def _copy_package(dest: Path) -> None:
    """The package's sources and pyproject.toml under ``dest`` (not the config tree: not linted)."""
    shutil.copytree(ROOT / "hetnet_uav", dest / "hetnet_uav", symlinks=True,
                    ignore=shutil.ignore_patterns("__pycache__", "conf"))
    shutil.copy(ROOT / "pyproject.toml", dest / "pyproject.toml")


def test_layer_contract_is_kept():
    out = _lint(ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "2 kept, 0 broken" in out.stdout


def _lint_with(tmp_path, module: str, text: str):
    """Lint a copy of the package with ``text`` appended to ``module`` (a path under hetnet_uav/)."""
    _copy_package(tmp_path)
    path = tmp_path / "hetnet_uav" / module
    path.write_text(path.read_text() + text)
    return _lint(tmp_path)


def test_an_upward_import_breaks_the_contract(tmp_path):
    # A copy of the package where env imports learn (a layer above it): the same check must fail
    # and name the import, so a green test above means the contract is really read.
    planted = "\n\ndef _upward():\n    from hetnet_uav.learn import factory  # noqa\n"
    out = _lint_with(tmp_path, "env/core.py", planted)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "1 kept, 1 broken" in out.stdout
    assert "hetnet_uav.env.core -> hetnet_uav.learn.factory" in out.stdout


def test_the_neighbour_search_import_circle_stays_closed(tmp_path):
    # env.kernels importing the observation again (the circle env.neighbours ended) breaks the
    # env contract
    planted = "\n\ndef _circle():\n    from .observation import ObservationBuilder  # noqa\n"
    out = _lint_with(tmp_path, "env/kernels.py", planted)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "1 kept, 1 broken" in out.stdout
    assert "hetnet_uav.env.kernels -> hetnet_uav.env.observation" in out.stdout
