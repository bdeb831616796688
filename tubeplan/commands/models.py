"""``tubeplan models-readme``: models/README.md from its template and the records."""

from __future__ import annotations

import argparse
from pathlib import Path

from tubeplan.commands.base import (
    CommandError,
)
from tubeplan.files import MODELS_DIR


def cmd_models_readme(args: argparse.Namespace) -> int:
    """models/README.md from models/README.template.md, each model file's record (its header only)
    and the recipes; --check: exit 1 when the file on disk differs from what would be written."""
    import difflib

    from tubeplan.evaluate.model_table import TEMPLATE_NAME, load_recipes, load_records, models_readme
    from tubeplan.files import PROJECT_ROOT, atomic_write_text

    models = Path(args.models) if args.models else MODELS_DIR
    recipes = Path(args.recipes) if args.recipes else PROJECT_ROOT / "recipes"
    template = models / TEMPLATE_NAME
    if not template.is_file():
        raise CommandError(f"{template}: template file not found")
    text = models_readme(load_records(models), load_recipes(recipes), template.read_text())
    readme = models / "README.md"
    current = readme.read_text() if readme.is_file() else ""
    if args.check:
        if current == text:
            print(f"{readme}: up to date")
            return 0
        changed = sum(
            1
            for line in difflib.unified_diff(current.splitlines(), text.splitlines(), lineterm="", n=0)
            if line[:1] in "+-" and line[:3] not in ("+++", "---")
        )
        print(f"{readme}: differs from the generated file ({changed} lines); run `tubeplan models-readme`")
        return 1
    atomic_write_text(readme, text)
    print(f"wrote {readme}" + ("" if current != text else " (unchanged)"))
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    readme = commands.add_parser(
        "models-readme",
        help="write models/README.md: its template with the tube tables from every model file's record and the recipes",
    )
    readme.add_argument("--check", action="store_true", help="write nothing; exit 1 if models/README.md is stale")
    readme.add_argument("--models", help="the models folder (default: the shipped models/)")
    readme.add_argument("--recipes", help="the recipes folder (default: the repository's recipes/)")
    readme.set_defaults(handler=cmd_models_readme)
