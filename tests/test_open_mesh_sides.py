"""An open mesh has two surfaces: each side of a face is its own target, observed from its own
side only (planner.prepare, tagging.both_sides); a back side no network can reconstruct is no
target. An open cup: its outer bottom is never measured from cameras that see the inside through
the opening."""
import os
import sys

import bpy
import numpy as np
import pytest

from parisian_addon.blender import mesh as bm
from parisian_addon.core import planner
from parisian_addon.core.settings import PlanSettings

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))   # tests/objects.py
import objects  # noqa: E402


@pytest.fixture(scope="module")
def cup_plan():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    v, f = objects.open_cup()
    mesh = bm.mesh_data(objects.link("cup", v, f))
    return planner.plan(mesh, PlanSettings(seed=2, population=12, generations=20))


def test_every_observation_comes_from_the_side_the_target_faces(cup_plan):
    _, report = cup_plan
    C = np.array([c["location"] for c in report["cameras"]])
    n_obs = 0
    for t in report["targets"]:
        X, n = np.array(t["position"]), np.array(t["normal"])
        for o in t["observations"]:
            assert (C[o["camera"]] - X) @ n > 0, "a camera behind the side it observes"
            n_obs += 1
    assert n_obs > 1000


def test_the_outer_bottom_is_not_a_target_the_inner_bottom_is_seen_from_above(cup_plan):
    problem, report = cup_plan
    assert problem.sides_split and not problem.two_sided
    bottom = [t for t in report["targets"] if abs(t["position"][2]) < 1e-9]
    up = [t for t in bottom if t["normal"][2] > 0.99]
    down = [t for t in bottom if t["normal"][2] < -0.99]
    # cameras stand at elevations 0-80: none faces the outside of the bottom, which is no target
    assert up and not down
    seen = [t for t in up if t["covariance"] is not None]
    assert seen
    C = np.array([c["location"] for c in report["cameras"]])
    for t in seen:
        assert all(C[o["camera"], 2] > 0 for o in t["observations"])


def test_the_wall_has_an_inside_and_an_outside_target_on_the_same_faces(cup_plan):
    problem, _ = cup_plan
    wall = np.abs(problem.n[:, 2]) < 1e-6
    radial = np.einsum("ij,ij->i", problem.n[wall, :2], problem.X[wall, :2])
    faces_out = set(problem.target_faces[wall][radial > 0].tolist())
    faces_in = set(problem.target_faces[wall][radial < 0].tolist())
    assert faces_out and faces_in and faces_out & faces_in


def test_a_closed_mesh_keeps_one_target_per_point():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    v, f = objects.scan()          # closed, with mixed windings
    problem = planner.prepare(bm.mesh_data(objects.link("scan", v, f)), PlanSettings(seed=0))
    assert problem.check.two_sided and not problem.sides_split
    assert len(problem.X) == len(np.unique(problem.X, axis=0))
