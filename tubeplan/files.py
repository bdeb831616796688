"""File helpers shared by the CLI and the evaluation layer: atomic writes, shipped paths."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

PROJECT_ROOT = Path(__file__).resolve().parent.parent
MODELS_DIR = Path(os.environ.get("TUBEPLAN_MODELS", PROJECT_ROOT / "models"))
SCENARIOS_DIR = PROJECT_ROOT / "scenarios"


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename, so a reader never sees
    a half-written file and an existing file survives a failed write."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)  # mkstemp creates 0600; give the file normal permissions
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, data: Any) -> None:
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=False, allow_nan=False) + "\n")


def read_data_file(path: str | os.PathLike, what: str, error: type[Exception] = ValueError) -> Any:
    """Parse a YAML or JSON file (by its suffix; YAML otherwise). A missing file or a parse error
    raises ``error`` with one line naming the file and the reason."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: {what} file not found")
    text = path.read_text()
    if path.suffix == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as problem:
            raise error(f"{path}: not valid JSON ({problem.msg} at line {problem.lineno})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as problem:
        raise error(f"{path}: not valid YAML ({str(problem).splitlines()[0]})") from None


def load_scenario(path: str | os.PathLike):
    """Read a scenario YAML file into a validated :class:`tubeplan.planning.scenario.Scenario`;
    a missing file, bad YAML or a bad field raises ``ScenarioError`` naming the file."""
    from tubeplan.planning.scenario import ScenarioError, parse_scenario

    return parse_scenario(read_data_file(path, "scenario", ScenarioError), str(path))
