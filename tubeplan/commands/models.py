"""``tubeplan models``: the shipped models from their records; ``tubeplan models-readme``:
models/README.md from its template and the records."""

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

    from tubeplan.evaluate.model_table import TEMPLATE_NAME, load_recipes, load_records, model_rows, models_readme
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
        if args.models is None:
            results = PROJECT_ROOT / "docs" / "results.md"
            table = render_model_rows(model_rows(load_records(models), load_recipes(recipes)))
            if with_generated_table(results.read_text(), table, str(results)) != results.read_text():
                print(f"{results}: its status table differs from the records; run `tubeplan models-readme`")
                return 1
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
    if args.models is None:  # the shipped models: docs/results.md's status table is theirs too
        results = PROJECT_ROOT / "docs" / "results.md"
        rows = model_rows(load_records(models), load_recipes(recipes))
        written = with_generated_table(results.read_text(), render_model_rows(rows), str(results))
        if written != results.read_text():
            atomic_write_text(results, written)
            print(f"wrote {results} (the status table)")
    return 0


RESULTS_BEGIN, RESULTS_END = "<!-- status:begin -->", "<!-- status:end -->"


def with_generated_table(text: str, table: str, source: str) -> str:
    """``text`` with the block between RESULTS_BEGIN and RESULTS_END replaced by ``table``."""
    if RESULTS_BEGIN not in text or RESULTS_END not in text:
        raise CommandError(f"{source}: no {RESULTS_BEGIN} ... {RESULTS_END} block for the status table")
    head, rest = text.split(RESULTS_BEGIN, 1)
    _, tail = rest.split(RESULTS_END, 1)
    return f"{head}{RESULTS_BEGIN}\n{table}\n{RESULTS_END}{tail}"


def cmd_models(args: argparse.Namespace) -> int:
    """One row per model file: system, method, outputs, certificate kind, sigma_c and the tubes
    it plans with, all read from the record (never from the file name); ``*`` marks the model
    each system's recipes recommend."""
    import json

    from tubeplan.evaluate.model_table import load_recipes, load_records, model_rows
    from tubeplan.files import PROJECT_ROOT

    models = Path(args.models) if args.models else MODELS_DIR
    recipes_dir = Path(args.recipes) if args.recipes else PROJECT_ROOT / "recipes"
    rows = model_rows(load_records(models), load_recipes(recipes_dir) if recipes_dir.is_dir() else {})
    if not rows:
        raise CommandError(f"{models}: no model files with a record")
    if args.json:
        print(json.dumps([row.to_data() for row in rows], indent=2))
        return 0
    print(render_model_rows(rows))
    return 0


def render_model_rows(rows) -> str:
    """The rows as a Markdown table (``*``: recommended)."""
    lines = [
        "| model | system | method | outputs | certificate | sigma_c | position / input tube (sigma = 1) |",
        "|---|---|---|---|---|---:|---|",
    ]
    for row in rows:
        sigma_c = "-" if row.sigma_c is None else f"{row.sigma_c:.3g}"
        mark = " *" if row.recommended else ""
        lines.append(
            f"| `{row.name}`{mark} | {row.system} | {row.method} | {', '.join(row.outputs)} | {row.certificate} | "
            f"{sigma_c} | {row.tubes} |"
        )
    lines.append("")
    lines.append("`*` recommended for its system (its recipe says `recommended: true`).")
    return "\n".join(lines)


def register(commands: argparse._SubParsersAction) -> None:
    listing = commands.add_parser(
        "models", help="the shipped models: system, method, outputs, certificate, sigma_c, tubes (from their records)"
    )
    listing.add_argument("--json", action="store_true", help="print the rows as JSON")
    listing.add_argument("--models", help="the models folder (default: the shipped models/)")
    listing.add_argument("--recipes", help="the recipes folder (default: the repository's recipes/)")
    listing.set_defaults(handler=cmd_models)

    readme = commands.add_parser(
        "models-readme",
        help="write models/README.md: its template with the tube tables from every model file's record and the recipes",
    )
    readme.add_argument("--check", action="store_true", help="write nothing; exit 1 if models/README.md is stale")
    readme.add_argument("--models", help="the models folder (default: the shipped models/)")
    readme.add_argument("--recipes", help="the recipes folder (default: the repository's recipes/)")
    readme.set_defaults(handler=cmd_models_readme)
