"""The layering the docs promise (docs/architecture.md), checked on the source: the math core
(systems, certify, planning, sim, fitting, the scenario schema) reads and writes no file, prints nothing, runs no git
and draws nothing; it imports no edge module.  The edge is cli.py, commands/, evaluate/,
plots/, files.py, storage.py, provenance.py and certify/models/model_file.py (the model-file format).
The layers between the packages are import-linter's contracts ([tool.importlinter] in
pyproject.toml), run by CI."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "tubeplan"
CORE = sorted(
    [p for folder in ("systems", "certify", "planning", "sim") for p in (PACKAGE / folder).rglob("*.py")]
    + [PACKAGE / "fitting.py", PACKAGE / "scenario.py"]
)
EDGE_FILES = {PACKAGE / "certify" / "models" / "model_file.py"}
EDGE_MODULES = (
    "tubeplan.files",
    "tubeplan.storage",
    "tubeplan.provenance",
    "tubeplan.cli",
    "tubeplan.commands",
    "tubeplan.evaluate",
    "tubeplan.plots",
    "tubeplan.certify.models.model_file",
)
FOREIGN_IO = ("yaml", "matplotlib", "subprocess", "shutil", "tempfile")
FILE_METHODS = {"read_text", "write_text", "read_bytes", "write_bytes", "mkdir", "unlink", "rename", "touch"}


def _violations(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(), str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import | ast.ImportFrom):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            for name in names:
                if name.startswith(EDGE_MODULES) or name.split(".")[0] in FOREIGN_IO:
                    found.append(f"line {node.lineno}: imports {name}")
        elif isinstance(node, ast.Call):
            function = node.func
            if isinstance(function, ast.Name) and function.id in ("print", "open", "input"):
                found.append(f"line {node.lineno}: calls {function.id}()")
            elif isinstance(function, ast.Attribute) and function.attr in FILE_METHODS:
                found.append(f"line {node.lineno}: calls .{function.attr}()")
    return found


@pytest.mark.parametrize("path", [p for p in CORE if p not in EDGE_FILES], ids=lambda p: str(p.relative_to(PACKAGE)))
def test_the_math_core_touches_no_file_and_prints_nothing(path):
    assert _violations(path) == []


def test_the_checker_finds_what_it_looks_for(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text(
        "import yaml\nfrom tubeplan.files import load_system\n\ndef f(p):\n    print(p)\n    return p.read_text()\n"
    )
    assert _violations(sample) == [
        "line 1: imports yaml",
        "line 2: imports tubeplan.files",
        "line 5: calls print()",
        "line 6: calls .read_text()",
    ]


def test_plotting_modules_leave_the_backend_alone():
    """A notebook's backend stays: the plotting modules never call matplotlib.use (the CLI picks Agg)."""
    import importlib

    import matplotlib

    matplotlib.use("svg")
    for name in (
        "plan_figures",
        "batch_figures",
        "record_figures",
        "reproduce_figures",
        "rope_figures",
        "plan_animation",
    ):
        importlib.import_module(f"tubeplan.plots.{name}")
    assert matplotlib.get_backend() == "svg"
    matplotlib.use("Agg")
