"""Engines: the paper variant reproduces the code that produced docs/results.md, the improved
variant beats it, the minimum camera spacing holds, the command line sets the new options."""
import bpy
import numpy as np
import pytest

from parisian_addon import cli
from parisian_addon.blender import mesh as bm
from parisian_addon.core import default_object, planner, report
from parisian_addon.core.engines import ENGINES, EngineSettings
from parisian_addon.core.settings import PlanSettings

# results of the code before the improved variant (commit 1d8c6ce) on the built-in object
PAPER_REFERENCE = [
    ("parisian", dict(population=30, generations=20, seed=3), 430722800692.9996,
     [335, 85, 230, 245, 320, 155, 40, 140, 185], [40, 55, 60, 40, 5, 25, 5, 30, 30]),
    ("parisian", dict(cameras=12, subnet_size=2, population=50, generations=15, seed=5),
     313374736830.3146, [55, 125, 235, 300, 75, 130, 260, 310, 80, 105, 105, 135],
     [0, 10, 0, 10, 45, 10, 45, 10, 40, 70, 5, 10]),
    ("canonical", dict(population=30, generations=20, seed=3), 471755496068.39343,
     [185, 70, 160, 315, 155, 345, 10, 125, 250], [20, 50, 50, 25, 5, 45, 35, 10, 45]),
]
PAPER = dict(parisian_variant="paper", criterion="paper", min_camera_spacing_deg=0.0)


@pytest.fixture(scope="module")
def problem():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return planner.prepare(bm.mesh_data(bm.create_default_object()), planner.PlanSettings(radius=default_object.REPRODUCTION_RADIUS))


def _run(problem, method, **kw):
    e = ENGINES[method](problem.evaluator, problem.database.grid, EngineSettings(**kw))
    e.run()
    return e.result()


def _exact(problem, net):
    ev = report.evaluate_cameras(problem, planner.cameras_from_network(problem, net))
    return report.region_fitness(problem, np.where(problem.excluded, np.inf, ev["f1"]))[1]


def _min_angle(net):
    a, e = np.radians(net.azimuth_deg), np.radians(net.elevation_deg)
    u = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], 1)
    g = np.clip(u @ u.T, -1, 1)
    return np.degrees(np.arccos(g[np.triu_indices(len(u), 1)])).min()


@pytest.mark.parametrize("method, kw, fitness, az, el", PAPER_REFERENCE)
def test_paper_variant_is_unchanged(problem, method, kw, fitness, az, el):
    net = _run(problem, method, **kw, **PAPER)
    assert net.fitness == pytest.approx(fitness, rel=1e-12)
    np.testing.assert_array_equal(net.azimuth_deg, az)
    np.testing.assert_array_equal(net.elevation_deg, el)
    if method == "parisian":  # the variant alone: its procedure ignores criterion and spacing
        again = _run(problem, method, **kw, parisian_variant="paper")
        np.testing.assert_array_equal(again.azimuth_deg, az)


def test_improved_beats_the_paper_procedure(problem):
    seeds = range(4)
    paper = [_exact(problem, _run(problem, "parisian", seed=s, generations=60, **PAPER)) for s in seeds]
    improved = [_run(problem, "parisian", seed=s, generations=60) for s in seeds]
    exact = [_exact(problem, n) for n in improved]
    # every improved run captures every region (the exact global fitness is not the paper's 1)
    assert min(exact) > 1e6
    assert np.mean(exact) > 1.5 * np.mean(paper)
    assert all(_min_angle(n) >= 10.0 - 1e-9 for n in improved)


@pytest.mark.parametrize("method", ["parisian", "canonical", "random"])
def test_minimum_spacing_is_honoured(problem, method):
    net = _run(problem, method, seed=2, generations=15, min_camera_spacing_deg=25.0)
    assert _min_angle(net) >= 25.0 - 1e-9


def test_settings_validation_and_command_line():
    with pytest.raises(ValueError, match="variant"):
        PlanSettings(parisian_variant="fast").validate()
    with pytest.raises(ValueError, match="spacing"):
        PlanSettings(min_camera_spacing_deg=-1).validate()
    assert EngineSettings().sharing_radius_in_use == 1.0
    assert EngineSettings(parisian_variant="paper").sharing_radius_in_use == 0.75
    args = cli.build_parser().parse_args(["--parisian-variant", "paper", "--no-refine",
                                          "--min-spacing", "7.5"])
    s = cli.settings_from_args(args)
    assert (s.parisian_variant, s.refine, s.min_camera_spacing_deg) == ("paper", False, 7.5)
    es = s.engine_settings()
    assert (es.parisian_variant, es.min_camera_spacing_deg, es.sharing_radius_in_use) == ("paper", 7.5, 0.75)
    d = cli.settings_from_args(cli.build_parser().parse_args([]))
    assert (d.parisian_variant, d.refine, d.min_camera_spacing_deg) == ("improved", True, 10.0)
