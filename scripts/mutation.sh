#!/usr/bin/env bash
# Mutation testing of the numpy core with mutmut (not run by CI; `make mutation`).
# The core modules and their fast, bpy-free tests are copied into a scratch folder (mutmut
# rewrites the code it mutates in a "mutants" copy), mutmut runs there, and the per-module
# scores are printed. The slow Monte Carlo tests are left out of the mutant runs (they check the
# same functions as the closed-form ones, at 40 s a run).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
py="${PYTHON:-$root/.venv/bin/python}"
work="${1:-$(mktemp -d)}"
modules="covariance fitness variation geometry camera"
tests="test_covariance test_fitness_regions test_geometry test_planner_inputs test_variation test_camera"
mkdir -p "$work/tests"
rm -rf "$work/parisian_addon" "$work/mutants"
cp -r "$root/parisian_addon" "$work/"
rm -rf "$work/parisian_addon/ui" "$work/parisian_addon/blender" "$work/parisian_addon/cli.py"
for t in $tests; do cp "$root/tests/$t.py" "$work/tests/"; done
cat > "$work/tests/conftest.py" <<'PY'
import sys
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
PY
{
  echo '[tool.pytest.ini_options]'
  echo 'testpaths = ["tests"]'
  echo '[tool.mutmut]'
  echo 'source_paths = ["parisian_addon/core/"]'
  printf 'only_mutate = ['; for m in $modules; do printf '"parisian_addon/core/%s.py", ' "$m"; done; echo ']'
  echo 'pytest_add_cli_args_test_selection = ["tests/", "-k", "not monte_carlo"]'
} > "$work/pyproject.toml"
cd "$work"
"$py" -m mutmut run --max-children "${JOBS:-2}" > mutmut.log 2>&1 || true
"$py" -m mutmut results --all true > results.txt 2>/dev/null || true
"$py" - "$modules" <<'PY'
import collections, re, sys
counts = collections.Counter()
for line in open("results.txt"):
    m = re.match(r"\s*parisian_addon\.core\.(\w+)\.\S+: (.+)", line)
    if m:
        counts[m.group(1), m.group(2).strip()] += 1
for mod in sys.argv[1].split():
    k, s = counts[mod, "killed"], counts[mod, "survived"]
    print(f"{mod:12s} killed {k:4d}  survived {s:4d}  score {k / max(k + s, 1):.2f}")
PY
echo "survivors: cd $work && $py -m mutmut results; $py -m mutmut show NAME"
