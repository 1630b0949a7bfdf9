"""The camera network of the bundle adjustment tests (tests/test_adjust.py,
test_adjust_core.py): known poses and targets, each observation's image sigma."""
import numpy as np

from parisian_addon.core import camera as cam

INTR = cam.Intrinsics(lens_mm=35.0, width=1200, height=900)


def network(n_cams, n_targets, seed, share=0.8):
    """Cameras on a sphere of radius 4.5 around targets in a 1.6-unit cube; every target seen by
    cameras 0 and 1 and by each other camera with probability ``share``."""
    rng = np.random.default_rng(seed)
    az = np.linspace(0, 360, n_cams, endpoint=False) + rng.uniform(-10, 10, n_cams)
    el = rng.uniform(5, 50, n_cams)
    Mw, _ = cam.ViewingSphere((0.0, 0.0, 0.0), 4.5).cameras(az, el, INTR.K())
    R = np.array([cam.world_to_camera_cv(m)[0] for m in Mw])
    C = Mw[:, :3, 3].copy()
    X = rng.uniform(-0.8, 0.8, (n_targets, 3))
    visible = rng.uniform(size=(n_targets, n_cams)) < share
    visible[:, :2] = True
    t, c = np.nonzero(visible)
    sigma = rng.uniform(0.3, 1.2, len(t))
    return rng, R, C, X, t, c, sigma


def pixels(R, C, X, t, c, K=None):
    """Plain projection of each observation: K R (X - C), divided by its depth."""
    K = INTR.K() if K is None else K
    p = np.einsum("ij,nj->ni", K, np.einsum("nij,nj->ni", R[c], X[t] - C[c]))
    return p[:, :2] / p[:, 2:]
