"""Mesh hygiene on hand-built meshes: unusable faces counted by kind, closed and consistent
windings recognised, an all-inward mesh flipped, open or inconsistent meshes two-sided."""
import numpy as np
import pytest

from parisian_addon.core import geometry

CUBE_V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
# outward windings (counter-clockwise seen from outside)
CUBE_F = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]


def faces_of(V, F):
    P = [V[f] for f in F]
    c = np.array([p.mean(0) for p in P])
    cross = np.array([np.cross(p[1] - p[0], p[2] - p[0]) + np.cross(p[2] - p[0], p[3] - p[0])
                      if len(p) == 4 else np.cross(p[1] - p[0], p[2] - p[0]) for p in P])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = cross / np.linalg.norm(cross, axis=1, keepdims=True)
    return c, n, area


def check(V, F):
    return geometry.inspect(V, F, *faces_of(V, F))


def test_outward_cube_is_closed_and_culls_back_faces():
    c = check(CUBE_V, CUBE_F)
    assert c.closed_consistent and not c.flipped and not c.two_sided
    assert c.usable.all() and (c.n_nonfinite, c.n_zero_area, c.n_duplicate) == (0, 0, 0)
    # the divergence theorem gives the unit cube's volume
    assert geometry.signed_volume(*faces_of(CUBE_V, CUBE_F)) == pytest.approx(1.0)


def test_inward_cube_is_flipped():
    c = check(CUBE_V, [f[::-1] for f in CUBE_F])
    assert c.closed_consistent and c.flipped and not c.two_sided
    assert c.orientation() == "flipped to point outwards"


@pytest.mark.parametrize("faces", [CUBE_F[:-1], CUBE_F[:-1] + [CUBE_F[-1][::-1]]],
                         ids=["open box", "one face wound the other way"])
def test_open_or_inconsistent_meshes_are_two_sided(faces):
    c = check(CUBE_V, faces)
    assert not c.closed_consistent and c.two_sided and not c.flipped
    assert c.orientation() == "two-sided (open or inconsistently wound mesh)"


def test_unusable_faces_are_counted_by_kind():
    V = np.vstack([CUBE_V, [[np.nan, 0, 0], [2, 2, 2]]])
    F = CUBE_F + [[0, 1, 8], [0, 0, 1], [3, 2, 0, 1][::-1], [1, 9, 9]]
    c = check(V, F)
    assert (c.n_nonfinite, c.n_zero_area, c.n_duplicate) == (1, 2, 1)
    assert c.usable.tolist() == [True] * 6 + [False] * 4
    assert c.closed_consistent   # judged on the usable faces
    assert c.to_dict() == {"dropped_nonfinite": 1, "dropped_zero_area": 2, "dropped_duplicate": 1,
                           "normals": "outwards"}


def test_closed_for_the_parity_of_crossings_whatever_the_winding():
    one_reversed = CUBE_F[:-1] + [CUBE_F[-1][::-1]]
    assert geometry.is_closed_mod2(CUBE_F, CUBE_V)
    assert geometry.is_closed_mod2(one_reversed, CUBE_V)
    assert not geometry.is_closed_mod2(CUBE_F[:-1], CUBE_V)                 # an open box
    assert not geometry.is_closed_mod2(CUBE_F + [CUBE_F[0]], CUBE_V)        # a face twice
    assert geometry.is_closed_mod2(CUBE_F + [CUBE_F[0], CUBE_F[0]], CUBE_V)  # three times: odd
    V = CUBE_V.copy()
    V[7] = np.nan                     # the three faces at that corner leave the ray caster
    assert not geometry.is_closed_mod2(CUBE_F, V)
    # inspect gives the same from its own edges
    assert check(CUBE_V, one_reversed).closed_mod2 and not check(CUBE_V, CUBE_F[:-1]).closed_mod2
    assert not check(V, CUBE_F).closed_mod2
