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
# torch first, and on Linux its CPU build: there PyPI's plain torch 2.13.0 is a CUDA build of
# several GB. The CPU wheel comes from a local wheel folder where one holds it (TUBEPLAN_WHEELS,
# default /opt/wheels: the project's machines keep it there), else from PyTorch's CPU index.
if [ "$(uname -s)" = Linux ]; then
  wheels="${TUBEPLAN_WHEELS:-/opt/wheels}"
  if compgen -G "$wheels/torch-2.13.0+cpu-*.whl" > /dev/null; then
    torch_source=(--find-links "$wheels")
  else
    torch_source=(--extra-index-url https://download.pytorch.org/whl/cpu)
  fi
  "$venv/bin/python" -m pip install --quiet "${torch_source[@]}" "torch==2.13.0+cpu"
fi
# The constraints file pins torch 2.13.0 (which the CPU build above satisfies); everything else
# follows pyproject.toml.
"$venv/bin/python" -m pip install --quiet -c "$root/constraints.txt" -e "$root[dev]"
"$venv/bin/python" - <<'PY'
import torch, casadi, ompl, shapely
cuda = torch.version.cuda
print(f"tubeplan environment ready: torch {torch.__version__} ({'CUDA ' + cuda if cuda else 'CPU build'}), "
      f"casadi {casadi.__version__}, shapely {shapely.__version__}")
PY
