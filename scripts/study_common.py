"""What the study scripts share (reproduce_paper.py, engines_study.py, bench_islands.py,
bench_refine.py): the paper's procedure as engine settings, the built-in object's problem, the
exact evaluation of a network, and the writing of the results page's sections."""
import os

import numpy as np

# the paper's procedure exactly: what produced the published figures of docs/results.md
PAPER_ENGINE = dict(parisian_variant="paper", criterion="paper", min_camera_spacing_deg=0.0)


def setup_problem():
    """The prepared problem of the built-in object at the paper's reproduction radius, in a new
    empty scene."""
    import bpy

    from parisian_addon.blender import mesh as bm
    from parisian_addon.core import default_object
    from parisian_addon.core import planner
    bpy.ops.wm.read_factory_settings(use_empty=True)
    md = bm.mesh_data(bm.create_default_object())
    return planner.prepare(md, planner.PlanSettings(radius=default_object.REPRODUCTION_RADIUS))


def exact_regions(problem, network):
    """The exact evaluation of a network (fresh ray casts at its cameras), ``report``'s per-region
    capture and f1 and its global fitness: (evaluation, regions, global fitness)."""
    from parisian_addon.core import planner, report
    ev = report.evaluate_cameras(problem, planner.cameras_from_network(problem, network))
    regions, glob = report.region_fitness(problem, np.where(problem.excluded, np.inf, ev["f1"]))
    return ev, regions, glob


def exact(problem, network):
    """Exact global fitness and worst target sigma (mm) of a network."""
    from parisian_addon.core import covariance as cov
    ev, regions, glob = exact_regions(problem, network)
    diag = cov.covariance_diagonal(ev["sums"], ev["counts"], problem.settings.covariance)
    valid = ~problem.excluded
    sigma = np.sqrt(diag[valid].sum(axis=1))
    return float(glob), float(np.max(sigma) * 1000.0), all(r["captured"] for r in regions if r["n_targets"])


ENGINES_BEGIN, ENGINES_END = "<!-- ENGINES_BEGIN -->", "<!-- ENGINES_END -->"


def write_docs(path, paper=None, engines=None):
    """Write the paper's part and/or the engines section of the docs page, keeping the other and
    everything after the engines section (the pages other scripts write there)."""
    old = open(path).read() if os.path.exists(path) else ""
    tail = ""
    if ENGINES_BEGIN in old:
        a, b = old.index(ENGINES_BEGIN), old.index(ENGINES_END) + len(ENGINES_END)
        old_paper, old_engines, tail = old[:a].rstrip() + "\n", old[a:b], old[b:].strip()
    else:
        old_paper, old_engines = old, ""
    new_engines = f"{ENGINES_BEGIN}\n{engines}{ENGINES_END}" if engines is not None else old_engines
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w") as f:
        f.write((paper if paper is not None else old_paper) +
                ("\n" + new_engines + "\n" if new_engines else "") +
                ("\n" + tail + "\n" if tail else ""))
