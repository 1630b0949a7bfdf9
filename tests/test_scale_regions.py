"""Automatic region tagging on many faces (the sampled k-means of core/regions.tag_regions):
the answer is known by construction, and the same seed gives the same regions."""
import numpy as np

from parisian_addon.core import regions


def cube_faces(n):
    """Centroids, unit normals and areas of the 6 n x n grids of a unit cube's sides, and the
    side (0..5) of every face."""
    g = (np.arange(n) + 0.5) / n - 0.5
    u, v = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    c, nn, side = [], [], []
    for k in range(6):
        axis, sign = k // 2, 1.0 if k % 2 else -1.0
        p = np.zeros((n * n, 3))
        p[:, axis] = 0.5 * sign
        p[:, (axis + 1) % 3], p[:, (axis + 2) % 3] = u, v
        c.append(p)
        nn.append(np.tile(np.eye(3)[axis] * sign, (n * n, 1)))
        side.append(np.full(n * n, k))
    areas = np.full(6 * n * n, 1.0 / n ** 2)
    return np.concatenate(c), np.concatenate(nn), areas, np.concatenate(side)


def same_partition(a, b):
    """True when labels a and b split the faces the same way (up to renaming)."""
    pairs = np.unique(np.stack([a, b], 1), axis=0)
    return len(pairs) == len(np.unique(a)) == len(np.unique(b))


def test_sampled_tagging_finds_the_six_sides_of_a_dense_cube():
    c, n, a, side = cube_faces(60)              # 21,600 faces: the sampled path
    assert len(c) > regions.KMEANS_SAMPLE
    labels = regions.tag_regions(c, n, a, 6, seed=0)
    assert same_partition(labels, side)
    np.testing.assert_array_equal(labels, regions.tag_regions(c, n, a, 6, seed=0))


def test_sampled_and_full_tagging_agree_on_the_same_surface():
    # the same cube just below and just above the sampling threshold: both find the sides
    small = cube_faces(36)                      # 7,776 faces: the full k-means
    assert len(small[0]) <= regions.KMEANS_SAMPLE
    assert same_partition(regions.tag_regions(*small[:3], 6, seed=1), small[3])
    big = cube_faces(37)                        # 8,214 faces: the sample
    assert len(big[0]) > regions.KMEANS_SAMPLE
    assert same_partition(regions.tag_regions(*big[:3], 6, seed=1), big[3])
