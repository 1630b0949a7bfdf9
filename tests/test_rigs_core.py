"""Capture rigs and the shot list without Blender (core/rigs.py, core/shots.py): the turntable's
structure and its search against every ring pair, the candidates' subset against every subset,
the band's shells, the routine, the shot list's round trip and bad rig input. The built-in
object at coarse cells with the numpy ray caster, 60 targets, a 30-degree grid (a few seconds)."""
import itertools
import json
import math

import numpy as np
import pytest

from parisian_addon.core import default_object, exact, planner, rigs, shots, turntable, visibility
from parisian_addon.core.network_cameras import PlanError, cameras_from_entries
from parisian_addon.core.report import evaluate_cameras, region_fitness
from parisian_addon.core.settings import PlanSettings


def box_mesh():
    verts, faces, face_region = default_object.build(cell=0.25)
    polygons = [list(map(int, f)) for f in faces]
    P = verts[np.asarray(polygons)]
    cross = (np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
             + np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 0]))
    tris, tri_faces = visibility.triangulate(polygons)
    return planner.MeshData("box", verts, polygons, P.mean(axis=1),
                            cross / np.linalg.norm(cross, axis=1, keepdims=True),
                            0.5 * np.linalg.norm(cross, axis=1), face_region,
                            visibility.BruteForceRayCaster(verts, tris, tri_faces))


def settings(**kw):
    base = dict(population=8, generations=2, grid_step=30.0, min_targets=60, max_targets=60,
                seed=1, exact=False)
    base.update(kw)
    return PlanSettings(**base)


def run(s, seed_cameras=None, candidates=None):
    pipe = planner.PlanPipeline(box_mesh(), s, seed_cameras, candidates=candidates)
    pipe.run()
    return pipe.problem, pipe.report


def exact_key(problem, matrices, spec=None):
    """(targets reconstructed, global fitness) from fresh ray casts at the cameras; with a spec
    (scene units), the targets within it first."""
    ev = evaluate_cameras(problem, [{"matrix_world": m} for m in matrices])
    f1 = np.where(problem.excluded, np.inf, ev["f1"])
    key = (int(np.isfinite(f1).sum()), region_fitness(problem, f1)[1])
    if spec is None:
        return key
    sigma = np.sqrt(np.trace(np.nan_to_num(ev["covariances"], nan=np.inf), axis1=1, axis2=2))
    return (int((np.isfinite(f1) & (sigma <= spec)).sum()),) + key


@pytest.mark.parametrize("spec_mm", [None, 0.05])
def test_turntable_rings_share_elevation_even_stops_and_beat_every_ring_pair(spec_mm):
    problem, report = run(settings(rig="turntable", rings=2, stops=6, sigma_max=spec_mm or 0.0))
    spec = None if spec_mm is None else spec_mm / 1000.0
    cams = report["cameras"]
    assert len(cams) == 12 and len(report["shots"]) == 12
    rings = {}
    for c, shot in zip(cams, report["shots"]):
        rings.setdefault(shot["ring"], []).append((c, shot))
    assert sorted(rings) == [1, 2]
    band = rigs.band_elevations(problem.settings)
    els = []
    for ring in rings.values():
        e = {round(c["elevation_deg"], 9) for c, _ in ring}
        assert len(e) == 1                      # one elevation per ring
        els.append(e.pop())
        assert np.isclose(els[-1], band).any()
        az = np.sort([s["turntable_deg"] for _, s in ring])
        step = np.diff(np.concatenate([az, [az[0] + 360.0]]))
        assert np.allclose(step, 60.0, atol=1e-9)   # exactly evenly spaced
        for c, s in ring:                        # the shot's angle is the camera's azimuth
            assert math.isclose(c["azimuth_deg"], s["turntable_deg"], abs_tol=1e-9)
    assert els[0] != els[1]
    # every pair of rings (distinct elevations, each start the plan could take) by ray casts
    npz = turntable.n_phase(6, 30.0)
    options = [(e, p * 60.0 / npz) for e in band for p in range(npz)]
    best = None
    for (e1, a1), (e2, a2) in itertools.combinations(options, 2):
        if e1 == e2:
            continue
        key = exact_key(problem, [c["matrix_world"] for c in turntable.turntable_cameras(
            problem, [(e1, 6, a1), (e2, 6, a2)])], spec)
        best = key if best is None or key > best else best
    plan = exact_key(problem, [np.asarray(c["matrix_world"]) for c in cams], spec)
    assert plan[:-1] == best[:-1]
    assert plan[-1] >= best[-1] * (1 - 1e-5)
    if spec is not None:    # the spec decides: fewer within it would be a different plan
        assert 0 < plan[0] < plan[1]


def test_turntable_chooses_stops_within_cameras_and_routine_is_evaluated_as_given():
    _, report = run(settings(rig="turntable", rings=2, cameras=12))
    per_ring = [r["stops"] for r in report["rig"]["rings"]]
    assert sum(per_ring) == 12 and min(per_ring) >= rigs.MIN_STOPS
    _, routine = run(settings(rig="turntable", method="none", ring_elevations=(15.0, 45.0),
                              stops=4))
    got = sorted((round(s["elevation_deg"], 6), round(s["turntable_deg"], 6))
                 for s in routine["shots"])
    assert got == sorted((e, a) for e in (15.0, 45.0) for a in (0.0, 90.0, 180.0, 270.0))


def candidate_entries():
    """Eight poses around the box at different distances, two aimed off the centre."""
    out = []
    for i in range(8):
        az, el, r = 45.0 * i, (10.0, 50.0)[i % 2], 3.5 + 0.1 * i
        loc = [r * math.cos(math.radians(el)) * math.cos(math.radians(az)),
               r * math.cos(math.radians(el)) * math.sin(math.radians(az)),
               0.25 + r * math.sin(math.radians(el))]
        e = {"name": f"pose{i}", "location": loc}
        if i in (2, 5):
            e["look_at"] = [0.2, -0.1, 0.3]
        out.append(e)
    return out


@pytest.mark.skipif(not exact.available(), reason="needs highspy")
def test_candidates_used_unmoved_and_subset_matches_brute_force():
    entries = candidate_entries()
    problem, report = run(settings(rig="candidates", candidates="given", cameras=3, exact=True,
                                   min_camera_spacing_deg=0.0), candidates=entries)
    names, Mw = rigs.candidate_poses(problem, entries)
    chosen = []
    for c in report["cameras"]:
        i = names.index(c["name"])
        assert np.array_equal(np.asarray(c["matrix_world"]), Mw[i])   # used where it is
        chosen.append(i)
        assert math.isclose(c["distance"], np.linalg.norm(
            Mw[i][:3, 3] - problem.sphere.center), rel_tol=1e-12)
    assert report["shots"][0]["candidate"] in names
    best = max(exact_key(problem, Mw[list(sub)])[0]
               for sub in itertools.combinations(range(len(Mw)), 3))
    assert report["summary"]["n_reconstructable"] == best
    assert report["rig"]["selection"] in ("milp", "greedy")
    assert report["summary"]["optimality"]["upper_bound"] >= best


def test_band_cameras_on_the_shells():
    problem, report = run(settings(radius_min=3.8, radius_max=4.6, shells=3, cameras=6))
    radii = np.linspace(3.8, 4.6, 3)
    for c in report["cameras"]:
        assert np.isclose(c["distance"], radii, rtol=1e-9).any()
        assert np.isclose(np.linalg.norm(np.asarray(c["location"]) - problem.sphere.center),
                          c["distance"], rtol=1e-12)


def test_shot_list_round_trips(tmp_path):
    problem, report = run(settings(rig="turntable", rings=2, stops=4))
    path = tmp_path / "shots.csv"
    shots.write_csv(report["shots"], path, "m")
    entries = shots.read_csv(path)
    again = cameras_from_entries(problem, entries)
    for a, c in zip(again, report["cameras"]):
        assert np.allclose(a["matrix_world"], c["matrix_world"], atol=1e-7)
    _, evaluated = run(settings(rig="turntable", rings=2, stops=4, method="none"),
                       seed_cameras=entries)
    assert evaluated["summary"]["n_reconstructable"] == report["summary"]["n_reconstructable"]
    assert math.isclose(evaluated["summary"]["worst_sigma_total"],
                        report["summary"]["worst_sigma_total"], rel_tol=1e-6)
    # a pose that does not look at the centre goes through the location and Euler angles
    M = np.asarray(report["cameras"][0]["matrix_world"]).copy()
    rot = np.array([[0.8, -0.6, 0.0], [0.6, 0.8, 0.0], [0.0, 0.0, 1.0]])
    M[:3, :3] = rot @ M[:3, :3]
    fake = dict(report, cameras=[dict(report["cameras"][0], matrix_world=M.tolist())])
    rows = shots.shots(fake, [{"candidate": "x"}])
    shots.write_csv(rows, path)
    back = shots.read_csv(path)[0]
    assert np.allclose(back["matrix_world"], M, atol=1e-7)


def test_bad_rig_input_is_refused():
    with pytest.raises(ValueError, match="needs the user's poses"):
        settings(rig="candidates").validate()
    with pytest.raises(ValueError, match="more rings"):
        settings(rig="turntable", rings=5, cameras=6).validate()
    with pytest.raises(ValueError, match="more rings"):
        settings(rig="turntable", ring_elevations=(10.0, 20.0, 30.0), cameras=4).validate()
    with pytest.raises(ValueError, match="radius min"):
        settings(radius_min=5.0, radius_max=4.0).validate()
    inside = [{"name": "in the wall", "location": [0.4, 0.0, 0.2]}] + candidate_entries()
    with pytest.raises(PlanError, match="'in the wall' is inside the object"):
        run(settings(rig="candidates", candidates="given", cameras=3), candidates=inside)
    # a point in the channel, above the floor and between the arms, is outside
    problem = planner.prepare(box_mesh(), settings())
    assert list(rigs.inside_object(problem, [[0.4, 0.0, 0.2], [0.0, 0.0, 0.4],
                                             [0.0, 0.0, -0.2]])) == [True, False, False]


@pytest.mark.skipif(not exact.available(), reason="needs highspy")
def test_candidates_cameras_auto_is_the_fewest_by_brute_force():
    entries = candidate_entries()
    problem, report = run(settings(rig="candidates", candidates="given", cameras_auto=True,
                                   exact=True, min_camera_spacing_deg=0.0),
                          candidates=entries)
    _, Mw = rigs.candidate_poses(problem, entries)
    # fresh ray casts at all eight, then every subset: targets seen twice
    seen = evaluate_cameras(problem, [{"matrix_world": m} for m in Mw])["mask"][~problem.excluded]
    keys = {k: max(int((seen[:, list(sub)].sum(axis=1) >= 2).sum())
                   for sub in itertools.combinations(range(len(Mw)), k))
            for k in range(2, len(Mw) + 1)}
    most = max(keys.values())
    fewest = min(k for k, v in keys.items() if v == most)
    assert len(report["cameras"]) == fewest
    assert report["summary"]["n_reconstructable"] == most
    assert report["rig"]["cameras_auto"]["optimal"]


def test_turntable_feasibility_names_what_low_rings_never_see():
    problem, report = run(settings(rig="turntable", ring_elevations=(0.0, 5.0), stops=4))
    f = report["rig"]["feasibility"]
    valid = ~problem.excluded
    normal_el = np.degrees(np.arcsin(problem.n[valid][:, 2]))
    # facing up more than the incidence limit above the highest ring: no stop sees them
    above = int((normal_el > 5.0 + problem.settings.max_incidence).sum())
    assert above > 0 and f["reasons"].get("facing above the highest pose") == above
    assert f["n_never_seen_twice"] >= above
    assert report["summary"]["n_reconstructable"] <= f["n_valid_targets"] - f["n_never_seen_twice"]
    assert f["coverage_bound"]["targets"] >= report["summary"]["n_reconstructable"]


def test_turntable_cameras_auto_takes_the_fewest_stops_that_reach_the_goal():
    problem, report = run(settings(rig="turntable", rings=2, cameras_auto=True))
    auto = report["rig"]["cameras_auto"]
    S = auto["stops"]
    assert len(report["cameras"]) == 2 * S and not auto["proven"]
    assert report["summary"]["n_reconstructable"] >= auto["goal_targets"]

    def reconstructed(stops):   # the turntable plan at that many stops, evaluated afresh
        import dataclasses
        sub = dataclasses.replace(problem, settings=dataclasses.replace(
            problem.settings, stops=stops, cameras_auto=False))
        rings, _, tables = visibility.run_steps(turntable.turntable_steps(sub))
        cams = turntable.turntable_cameras(problem, turntable.ring_spec_of(rings, tables))
        return exact_key(problem, [c["matrix_world"] for c in cams])[0]

    trials = (3, 4, 6, 8, 9, 12, 16, 18, 24, 36)
    smaller = [t for t in trials if t < S]
    if smaller:
        assert reconstructed(smaller[-1]) < auto["goal_targets"]
