"""scripts/reproduce_paper.py --quick: every experiment runs and its bookkeeping is right."""
import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    docs = out / "docs" / "results.md"
    r = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "reproduce_paper.py"), "--quick",
                        "--jobs", "2", "--out", str(out), "--docs", str(docs)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return out, json.loads((out / "results.json").read_text()), docs.read_text()


def test_outputs_exist(results):
    out, data, docs = results
    for name in ("fig4_convergence.png", "table1_m12_convergence.png", "fig6_lambdas.png",
                 "time_to_quality.png", "summary.md"):
        assert (out / name).stat().st_size > 1000
    assert "Table 1" in docs and "](../" in docs   # images linked relative to the docs page


def test_evaluation_work_is_counted_exactly(results):
    _, data, _ = results
    T = data["object"]["targets"] - data["object"]["excluded"]
    gens = data["settings"]["generations"]
    rows = {r["N"]: r for r in data["table1"]}
    # canonical: population x M camera slots per generation; Parisian: population x N for the
    # local fitness plus the M cameras of the aggregate
    assert rows[12]["mean_pairs"] == gens * 50 * 12 * T
    for N in (2, 3, 4, 6):
        assert rows[N]["mean_pairs"] == gens * (50 * N + 12) * T
        assert rows[N]["speedup_pairs"] == pytest.approx((50 * 12) / (50 * N + 12))
    assert rows[12]["speedup_wall"] == pytest.approx(1.0)


def test_curves_and_tables_are_consistent(results):
    _, data, _ = results
    gens = data["settings"]["generations"]
    for method in ("parisian", "canonical"):
        c = data["fig4"][method]
        assert len(c["best"]) == gens
        assert all(w <= m <= b for w, m, b in zip(c["worst"], c["mean"], c["best"]))
        so_far = c["best_aggregate_so_far"]
        assert all(a <= b for a, b in zip(so_far, so_far[1:]))
    assert set(data["fig6"]) == {"lambda1=1.0, lambda2=1.0", "lambda1=0.8, lambda2=0.2",
                                 "lambda1=0.0, lambda2=1.5"}
    methods = data["time_to_quality"]["methods"]
    assert set(methods) == {"Parisian N=3", "canonical GA", "random search", "ring heuristic"}
    ring = methods["ring heuristic"]["summary"]
    assert ring["runs"] == 1 and ring["complete_fraction"] == 1.0 and ring["median_worst_sigma_mm"] > 0


def test_writing_the_docs_keeps_the_other_sections(tmp_path):
    """The paper part and the engines section are rewritten; what other scripts wrote after the
    engines section (the objects table) stays."""
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    import study_common as sc
    page = tmp_path / "results.md"
    page.write_text(f"# old paper\n\n{sc.ENGINES_BEGIN}\nold engines\n{sc.ENGINES_END}\n\n"
                    "## Objects nobody tuned for\n\ntable\n")
    sc.write_docs(str(page), engines="new engines\n")
    text = page.read_text()
    assert "old engines" not in text and "new engines" in text and "# old paper" in text
    assert text.rstrip().endswith("## Objects nobody tuned for\n\ntable")
    sc.write_docs(str(page), paper="# new paper\n")
    text = page.read_text()
    assert text.startswith("# new paper") and "new engines" in text and "table" in text
