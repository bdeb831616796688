#!/usr/bin/env bash
# Create (or reuse) a virtual environment and install tubeplan with its test tools.
#   bash scripts/setup.sh            -> .venv in the repository
#   VENV=/path bash scripts/setup.sh -> another location
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${VENV:-$root/.venv}"
python="${PYTHON:-python3}"

"$python" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' \
  || { echo "tubeplan needs Python >= 3.11 (found $("$python" --version 2>&1))" >&2; exit 1; }

[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
# The constraints file pins torch to the CPU build; everything else follows pyproject.toml.
"$venv/bin/python" -m pip install --quiet -c "$root/constraints.txt" -e "$root[dev]"
"$venv/bin/python" - <<'PY'
import torch, casadi, ompl, shapely
cuda = torch.version.cuda
print(f"tubeplan environment ready: torch {torch.__version__} ({'CUDA ' + cuda if cuda else 'CPU build'}), "
      f"casadi {casadi.__version__}, shapely {shapely.__version__}")
PY
