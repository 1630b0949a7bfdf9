#!/usr/bin/env bash
# Mutation testing of the numpy core with mutmut (not run by CI; `make mutation`).
# The core modules and their fast, bpy-free tests are copied into a scratch folder (mutmut
# rewrites the code it mutates in a "mutants" copy), mutmut runs there, and the per-module
# scores are printed. The slow Monte Carlo tests are left out of the mutant runs (they check the
# same functions as the closed-form ones, at 40 s a run).
#
# usage: scripts/mutation.sh [SCRATCH] (default a fresh temporary folder); the environment picks
# what is mutated and what runs:
#   GROUP    base (default: the first scored modules) or stages (the modules added since:
#            feasibility, refine, bundle, adjust, measure, report, planner), the defaults of
#   MODULES  core modules to mutate (names without .py, separated by spaces),
#   TESTS    test files of tests/ to run against them and the helpers they import (names
#            without .py),
#   SELECT   the pytest -k expression the mutant runs use,
#   JOBS     mutmut's --max-children (default 2), PYTHON the interpreter (default .venv);
#   SCORE_ONLY=1 scores the run already in SCRATCH again (no copy, no mutmut run);
#   RESUME=1 copies the test files of TESTS into a run in SCRATCH that was stopped and tests the
#            mutants it had not reached (with RETEST=1 too: then the survivors again);
#   RETEST=1 copies the test files of TESTS into the run already in SCRATCH (mutmut does not
#            copy a test file over one it copied before) and runs only its survivors and the
#            mutants no test reached again (mutmut finds the new tests, collects which
#            functions they cover, keeps every other verdict), then scores.
# e.g. MODULES=feasibility TESTS="test_feasibility test_feasibility_core" scripts/mutation.sh /tmp/m
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
py="${PYTHON:-$root/.venv/bin/python}"
work="${1:-$(mktemp -d)}"
case "${GROUP:-base}" in
  base)
    default_modules="covariance fitness variation geometry camera"
    default_tests="test_covariance test_fitness_regions test_fitness_order test_geometry test_planner_inputs test_variation test_camera" ;;
  stages)
    default_modules="feasibility refine bundle adjust measure report planner"
    default_tests="core_problem adjust_network test_feasibility test_feasibility_core test_feasibility_advice_core test_refine_core test_refine_reference_core test_bundle test_bundle_core test_adjust test_adjust_core test_measure_core test_measure_analysis_core test_report_core test_report_lines_core test_planner_wiring_core test_planner_pipeline_core" ;;
  *) echo "GROUP is base or stages" >&2; exit 2 ;;
esac
modules="${MODULES:-$default_modules}"
tests="${TESTS:-$default_tests}"
select="${SELECT:-not monte_carlo and not builtin_object}"
if [ -n "${RETEST:-}${RESUME:-}" ]; then
for t in $tests; do cp "$root/tests/$t.py" "$work/tests/"; cp "$root/tests/$t.py" "$work/mutants/tests/"; done
cd "$work"
if [ -n "${RESUME:-}" ]; then   # a run that was stopped: the mutants it had not tested yet
  "$py" -m mutmut run --max-children "${JOBS:-2}" >> mutmut.log 2>&1 || true
fi
"$py" -m mutmut results --all true > results.txt 2>/dev/null || true
names=$(sed -n 's/^ *\(parisian_addon\.core\.[^:]*\): \(survived\|no tests\)$/\1/p' results.txt)
if [ -n "${RETEST:-}" ] && [ -n "$names" ]; then
  "$py" -m mutmut run --max-children "${JOBS:-2}" $names > mutmut-retest.log 2>&1 || true
fi
elif [ -z "${SCORE_ONLY:-}" ]; then
mkdir -p "$work/tests"
rm -rf "$work/parisian_addon" "$work/mutants"
cp -r "$root/parisian_addon" "$work/"
rm -rf "$work/parisian_addon/ui" "$work/parisian_addon/cli.py"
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
  echo "timeout_multiplier = 3.0   # a mutant running past 6x its tests' time is killed (default 15: 30x)"
  echo 'source_paths = ["parisian_addon/core/"]'
  echo 'also_copy = ["parisian_addon/__init__.py", "parisian_addon/blender/"]'
  printf 'only_mutate = ['; for m in $modules; do printf '"parisian_addon/core/%s.py", ' "$m"; done; echo ']'
  echo "pytest_add_cli_args_test_selection = [\"tests/\", \"-k\", \"$select\"]"
} > "$work/pyproject.toml"
cd "$work"
"$py" -m mutmut run --max-children "${JOBS:-2}" > mutmut.log 2>&1 || true
fi
cd "$work"
"$py" -m mutmut results --all true > results.txt 2>/dev/null || true
"$py" - "$py" "$modules" <<'PY'
"""Per-module scores; a survivor whose only change is a warning filter (np.errstate) or the
dtype of an array that already has it (np.asarray/np.array/np.zeros/np.full dtype float, bool,
object or np.* dropped or None) is counted as equivalent, one that only changes a message string
separately; then the open survivors, one line each (survivors.txt)."""
import collections, re, subprocess, sys
py, modules = sys.argv[1], sys.argv[2].split()
counts = collections.Counter()
survivors = []
for line in open("results.txt"):
    m = re.match(r"\s*(parisian_addon\.core\.(\w+)\.\S+): (.+)", line)
    if m:
        counts[m.group(2), m.group(3).strip()] += 1
        if m.group(3).strip() in ("survived", "no tests"):
            survivors.append((m.group(2), m.group(1), m.group(3).strip()))
DTYPE = re.compile(r"(dtype=(float|bool|object|np\.\w+)|, (float|bool|object|np\.\w+)\))")
DROP = r"dtype=\w+(\.\w+)?|, (float|bool|object|np\.\w+)\)|, None\)|, \)"
try:    # mutmut's own diff in this process (one interpreter, not one per survivor)
    from mutmut.__main__ import find_mutant, get_diff_for_mutant
except ImportError:
    find_mutant = None
def own_diff(name):
    """The mutant's function against the original in mutants/ (where mutmut's diff comes back
    empty: a mutant on a function's first line)."""
    import difflib
    mod, func = name.split("__mutmut_")[0].rsplit(".", 1)
    src = open("mutants/" + mod.replace(".", "/") + ".py").read()
    def body(f):
        i = src.find(f"\ndef {f}(")
        if i < 0:
            return []
        j = src.find("\ndef ", i + 1)
        return src[i + 1:j if j > 0 else None].splitlines()[1:]   # without the def line's name
    a, b = body(func + "__mutmut_orig"), body(name.rsplit(".", 1)[1])
    head = lambda f: src[src.find(f"\ndef {f}("):].split("\n", 2)[1].split("(", 1)[1]
    a, b = [head(func + "__mutmut_orig")] + a, [head(name.rsplit(".", 1)[1])] + b
    return "\n".join(difflib.unified_diff(a, b, lineterm="", n=0))
def diff_of(name):
    out = ""
    if find_mutant is not None:
        try:
            out = get_diff_for_mutant(name, path=find_mutant(name).path)
        except Exception:
            pass
    if not out:
        out = subprocess.run([py, "-m", "mutmut", "show", name], capture_output=True,
                             text=True).stdout
    if not any(l.startswith(("-", "+")) and not l.startswith(("---", "+++"))
               for l in out.splitlines()):
        try:
            out = own_diff(name)
        except Exception:
            pass
    return out
# survivors found equivalent by inspection (docs/mutation.md says why): the function, the text
# the mutant replaces and its replacement; one counts when its only change is that replacement
INSPECTED = [
    # np.dtype(None) is float64
    ("", ".astype(np.float64)", ".astype(None)"),
    # float() reads "inf" in any case
    ("", 'float("inf")', 'float("INF")'),
    # report: a covariance is NaN as a whole or not at all (covariance_matrices, bundle), so any
    # entry tells
    ("x_evaluate_cameras", "Q[:, 0, 0]", "Q[:, 1, 0]"),
    ("x_evaluate_cameras", "Q[:, 0, 0]", "Q[:, 0, 1]"),
    ("x_build_report", "Q[:, 0, 0]", "Q[:, 1, 0]"),
    ("x_build_report", "Q[:, 0, 0]", "Q[:, 0, 1]"),
    # report: sigma is read only where mask is set (terms masked, the bundle given the mask)
    ("x_evaluate_cameras", "incidence, 0.0)", "incidence, 1.0)"),
    ("x_evaluate_cameras", "incidence, 0.0)", "incidence, None)"),
    # report: sigma_total is read only where known; f1_exact only where valid
    ("x_build_report", "Q, 0.0), axis1", "Q, 1.0), axis1"),
    ("x_build_report", "np.where(problem.excluded, np.inf", "np.where(None, np.inf"),
    # report: diag is 2-D
    ("x_estimated_worst_sigma", "axis=-1", "axis=+1"),
    # report: no float lies exactly 1e-9 * mm from mm = 1, 10, 1000 or 25.4 (the difference of
    # two floats near mm has fewer significant bits than 1e-9 * mm)
    ("x_unit_name", "<= 1e-9 * mm", "< 1e-9 * mm"),
    # adjust.similarity: D is +-1 (x / D = x * D); b enters only b^T a with a centred, so
    # B + mb adds mb (sum a)^T = 0 (round-off)
    ("x_similarity", "(U * D)", "(U / D)"),
    ("x_similarity", "(sv * D)", "(sv / D)"),
    ("x_similarity", "B - mb", "B + mb"),
    # adjust.rotation_angle_deg: d is a norm, never below 0
    ("x_rotation_angle_deg", "d / (2.0 * math.sqrt(2.0)), 0.0,", "d / (2.0 * math.sqrt(2.0)), None,"),
    # adjust.covariance_spread: E spans the null space of S, and S^-'s part along E reaches Sigma
    # only through P Y E = -P G = 0, whatever its sign; G's rotation columns with the other sign
    # span the same motions (P, and Z Phi Z^T, unchanged)
    ("x_covariance_spread", "inv(S + np.trace(S)", "inv(S - np.trace(S)"),
    ("x_covariance_spread", "-bundle._skew(x), x[", "+bundle._skew(x), x["),
    # numpy 1.26 reads any negative size in reshape as -1
    ("", ".reshape(-1, 2)", ".reshape(-2, 2)"),
    ("", "reshape(3 * T, -1)", "reshape(3 * T, -2)"),
    # adjust._inverse3: s is (T, 6), the adjugate's entries (T,): axis 1 is the last axis
    ("x__inverse3", "np.moveaxis(s, -1, 0)", "np.moveaxis(s, +1, 0)"),
    ("x__inverse3", "np.stack(adj, axis=-1)", "np.stack(adj, axis=+1)"),
    # feasibility.spread_enough: the loop's condition only picks the targets that need the pair
    # check; for the others it gives what ``far`` says (a target seen from fewer than two
    # directions has no pair; one seen from exactly two has its pair in ``far``)
    ("x_spread_enough", "~far & (V.sum(axis=0) >= 2)", "~far | (V.sum(axis=0) >= 2)"),
    ("x_spread_enough", "~far & (V.sum(axis=0) >= 2)", "~far & (V.sum(axis=None) >= 2)"),
    ("x_spread_enough", "~far & (V.sum(axis=0) >= 2)", "~far & (V.sum(axis=0) > 2)"),
    ("x_spread_enough", "~far & (V.sum(axis=0) >= 2)", "~far & (V.sum(axis=0) >= 3)"),
    # feasibility: greedy_network's needed defaults to every target; in analyse the subnetwork's
    # count is only compared with need, which the greedy steps reach in both or in neither
    ("x_greedy_sequence", "np.shape(visible)[1], network_spacing", "None, network_spacing"),
    ("x_analyse", "greedy_network(vis, s.subnet_size, dirs, need, sep)",
     "greedy_network(vis, s.subnet_size, dirs, None, sep)"),
    # feasibility.analyse: with no valid target the bound share is only compared with 1
    # (``suggestions``: bound_share < 1); a stalled pair given beside a greedy count of at most M
    # cameras is never read (the branch needs more than M), above M the first branch is taken
    ("x_analyse", "bound / n_valid if n_valid else 1.0", "bound / n_valid if n_valid else 2.0"),
    ("x_analyse", "stalled=None if greedy_all else", "stalled=None if (greedy_all) and False else"),
    # feasibility.suggestions: every region in need has a greedy camera count of at least 1
    ("x_suggestions", "[greedy_all or 0]", "[greedy_all or 1]"),
    ("x_suggestions", "bound_share=1.0, stalled", "bound_share=2.0, stalled"),
    # feasibility.greedy_network: the gains are counts of targets, exact in float32 and float64,
    # and any negative value keeps a direction that is not allowed from being chosen
    ("x_greedy_network", "vis.astype(np.float32)", "vis.astype(None)"),
    ("x_greedy_network", "(counts < 2).astype(np.float32)", "(counts < 2).astype(None)"),
    ("x_greedy_network", "gain[~allowed] = -1.0", "gain[~allowed] = -2.0"),
    # feasibility.lens_suggestions: gsd is 2-D, np.sort's default axis is its last
    ("x_lens_suggestions", "np.sort(gsd, axis=1)", "np.sort(gsd, )"),
    # int to float64: astype(None) is astype(float)
    ("", ".astype(float)", ".astype(None)"),
    # measure: np.convolve reads its mode in any case; label_components' neighbour offsets with
    # the column step negated are the same undirected edges, and ok[ok] is all True before &=;
    # measure_target always has a blob (the peak pixel is above the threshold), so the first
    # label replaces any start, and label n + 1 is empty (a NaN distance, never nearer);
    # bright_blobs' labels 1..n all occur, so bincount has n bins without minlength;
    # edge_distance's edges rolled the other way are the same edges; nearest_distance's chunk
    # only splits the work
    ("x_degrade", 'np.convolve(v, k, "valid")', 'np.convolve(v, k, "VALID")'),
    ("x_label_components", "cols + dc", "cols - dc"),
    ("x_label_components", "ok[ok] &= mask", "ok[ok] = mask"),
    ("x_measure_target", "best, best_d = 0, np.inf", "best, best_d = 1, np.inf"),
    ("x_measure_target", "range(1, n + 1)", "range(1, n + 2)"),
    ("x_bright_blobs", "np.bincount(lab, minlength=n)", "np.bincount(lab, minlength=None)"),
    ("x_bright_blobs", "np.bincount(lab, minlength=n)", "np.bincount(lab, )"),
    ("x_bright_blobs", "np.bincount(lab, jj + 0.5, n)", "np.bincount(lab, jj + 0.5, None)"),
    ("x_bright_blobs", "np.bincount(lab, jj + 0.5, n)", "np.bincount(lab, jj + 0.5, )"),
    ("x_bright_blobs", "np.bincount(lab, ii + 0.5, n)", "np.bincount(lab, ii + 0.5, None)"),
    ("x_bright_blobs", "np.bincount(lab, ii + 0.5, n)", "np.bincount(lab, ii + 0.5, )"),
    ("x_edge_distance", "np.roll(V, -1, axis=0)", "np.roll(V, +1, axis=0)"),
    ("x_nearest_distance", "range(0, len(X), chunk)", "range(0, len(X), )"),
    ("x_nearest_distance", "X, chunk=512)", "X, chunk=513)"),
    # measure: slices 2:4 of an axis of length 3 (homogeneous points, projection rows) are 2:3;
    # np.argsort reads its kind in any case
    ("x_project", "x[..., 2:3]", "x[..., 2:4]"),
    ("x_triangulate_ml", "xh[:, 2:3]", "xh[:, 2:4]"),
    ("x_triangulate_ml", "P[:, 2:3, :3]", "P[:, 2:4, :3]"),
    ("", ".reshape(-1, 3)", ".reshape(-2, 3)"),
    ("x_analyse", 'kind="stable"', 'kind="STABLE"'),
]
def inspected(name, old, new):
    func = name.rsplit("__mutmut_", 1)[0].rsplit(".", 1)[-1]
    for f, a, b in INSPECTED:
        if f and func != f:
            continue
        def one(o, n):   # n is o with one occurrence of a replaced by b
            i = o.find(a)
            while i >= 0:
                if o[:i] + b + o[i + len(a):] == n:
                    return True
                i = o.find(a, i + 1)
            return False
        if len(old) == len(new) and old and all(o == n or one(o, n) for o, n in zip(old, new)) \
                and any(o != n for o, n in zip(old, new)):
            return True
    return False
def kind(old, new, name=""):
    text = " ".join(old)
    if "errstate" in text:
        return "equivalent"
    if inspected(name, old, new):
        return "equivalent"
    # np.einsum's subscripts in capitals: the same labels
    subs = re.compile(r'"[a-z,.]*->[a-z]*"')
    if old and len(old) == len(new) and old != new and all(
            o == n or (o.lower() == n.lower() and subs.search(o)
                       and subs.sub("", o) == re.sub(r'"[A-Z,.]*->[A-Z]*"', "", n))
            for o, n in zip(old, new)):
        return "equivalent"
    if DTYPE.search(text) and all(re.sub(DROP, "", o) == re.sub(DROP, "", n)
                                  for o, n in zip(old, new)):
        return "equivalent"
    if "XX" in " ".join(new):
        return "message"
    return "open"
kinds = collections.Counter()
with open("survivors.txt", "w") as out:
    for mod, name, status in survivors:
        diff = diff_of(name)
        old = [l[1:] for l in diff.splitlines() if l.startswith("-") and not l.startswith("---")]
        new = [l[1:] for l in diff.splitlines() if l.startswith("+") and not l.startswith("+++")]
        k = kind(old, new, name) if status == "survived" else "no tests"
        kinds[mod, k] += 1
        out.write(f"{k:10s} {name}: {' / '.join(o.strip() for o in old)} -> "
                  f"{' / '.join(n.strip() for n in new)}\n")
# a mutant no test reaches ("no tests") is counted as a survivor (kind "no tests" beside it)
print(f"{'module':12s} killed survived  (equivalent, message only, no tests)  killed share  "
      f"of non-equivalent")
for mod in modules:
    counts[mod, "survived"] += counts[mod, "no tests"]
    counts[mod, "killed"] += counts[mod, "timeout"]       # a mutant that hangs is caught
    k, s = counts[mod, "killed"], counts[mod, "survived"]
    e, msg = kinds[mod, "equivalent"], kinds[mod, "message"]
    print(f"{mod:12s} {k:6d} {s:8d}  ({e:3d}, {msg:3d}, {counts[mod, 'no tests']:3d})  "
          f"{k / max(k + s, 1):12.2f}  "
          f"{k / max(k + s - e, 1):.2f}")
K = sum(counts[m, "killed"] for m in modules)
S = sum(counts[m, "survived"] for m in modules)
E = sum(kinds[m, "equivalent"] for m in modules)
print(f"all: {K} killed, {S} survived ({E} equivalent): {K / max(K + S - E, 1):.3f} of the "
      f"non-equivalent mutants killed")
PY
echo "survivors (kind, name: old -> new): $work/survivors.txt; cd $work && $py -m mutmut show NAME"
