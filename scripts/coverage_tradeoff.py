"""How much coverage the regions-first order costs on the test objects (docs/results.md,
"Objects nobody tuned for"):

    python scripts/coverage_tradeoff.py [--objects scan suzanne] [--starts 20] [--out FILE]

On the visibility database of a default plan (M 9, seed 0), with a target counted as covered
when two cameras of the network see it (the count the feasibility step's bound uses), it climbs
by moving one camera at a time to the best grid direction that keeps the minimum spacing
(every camera, every direction, until no move gains), for two objectives:

- coverage alone, from the greedy network and from ``--starts`` random networks;
- regions captured first, then coverage (the order of the graded criterion), from the same
  starts.

It prints, per object, the greedy network's coverage, the best of each climb with the regions
it captures, and the feasibility step's upper bound, as JSON.
"""
import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                "tests"))

import numpy as np  # noqa: E402

from parisian_addon.core.engines import too_close  # noqa: E402

SCALE = 10 ** 6     # regions-first score: regions captured * SCALE + targets covered


class Climb:
    """Single-camera moves on a visibility table ``V`` (D, T) of the reconstructable targets,
    ``region`` (T,) their regions, ``need`` (R,) the targets each region needs covered."""

    def __init__(self, V, region, need, dirs, spacing_deg, cameras):
        self.V = V.astype(np.int16)
        self.onehot = np.zeros((len(need), V.shape[1]), np.float32)
        self.onehot[region, np.arange(V.shape[1])] = 1.0
        self.need = need
        self.dirs = dirs
        self.spacing_deg = spacing_deg
        self.M = cameras

    def scores(self, counts, regions_first):
        """The score of every direction added to a network whose view counts are ``counts``."""
        covered = (counts[None, :] + self.V) >= 2
        score = covered.sum(axis=1).astype(np.int64)
        if regions_first:
            per_region = covered.astype(np.float32) @ self.onehot.T
            score += SCALE * (per_region >= self.need[None]).sum(axis=1)
        return score

    def score(self, net, regions_first):
        covered = self.V[net].sum(axis=0) >= 2
        regions = int(((covered.astype(np.float32) @ self.onehot.T) >= self.need).sum())
        return int(covered.sum()) + (SCALE * regions if regions_first else 0), regions

    def run(self, net, regions_first):
        """The climb's end: (network, covered targets, regions captured)."""
        net = np.array(net)
        best, _ = self.score(net, regions_first)
        improved = True
        while improved:
            improved = False
            for i in range(self.M):
                others = np.delete(net, i)
                s = self.scores(self.V[others].sum(axis=0), regions_first)
                s[too_close(self.dirs @ self.dirs[others].T, self.spacing_deg).any(axis=1)] = -1
                d = int(np.argmax(s))
                if s[d] > best:
                    net[i], best, improved = d, int(s[d]), True
        covered = int((self.V[net].sum(axis=0) >= 2).sum())
        return net, covered, self.score(net, True)[1]

    def random_network(self, rng, tries=100000):
        """M random grid directions that keep the spacing (ValueError after ``tries`` draws)."""
        net = []
        for _ in range(tries):
            d = int(rng.integers(len(self.dirs)))
            if not net or not too_close(self.dirs[net] @ self.dirs[d], self.spacing_deg).any():
                net.append(d)
                if len(net) == self.M:
                    return net
        raise ValueError(f"no {self.M} directions found that keep the spacing")


def study(name, starts):
    import bpy

    import objects
    from parisian_addon.blender import mesh as bm
    from parisian_addon.core import feasibility as fe
    from parisian_addon.core import planner
    from parisian_addon.core.settings import PlanSettings
    bpy.ops.wm.read_factory_settings(use_empty=True)
    md = bm.mesh_data(objects.link(name, *objects.BUILDERS[name]()))
    planner._DATABASE_CACHE.clear()
    p = planner.prepare(md, PlanSettings(seed=0))
    s, valid = p.settings, ~p.excluded
    region = p.target_region[valid]
    need = np.array([max(1, int(np.ceil(s.capture_fraction * (region == r).sum() - 1e-9)))
                     for r in range(s.regions)])
    climb = Climb(p.database.visible[:, valid], region, need,
                  fe.direction_vectors(p.database.grid), s.min_camera_spacing_deg, s.cameras)
    T = int(valid.sum())
    # the greedy network as every plan's refinement gets it (padded to M when it stops early)
    greedy = list(fe.padded(p.greedy_directions[:s.cameras], fe.direction_vectors(p.database.grid),
                            s.cameras, fe.network_spacing(s, p.database.grid)))
    rng = np.random.default_rng(0)
    nets = [greedy] + [climb.random_network(rng) for _ in range(starts)]
    out = {"object": name, "cameras": s.cameras, "reconstructable_targets": T,
           "coverage_bound": p.feasibility["coverage_bound"]["share"],
           "greedy": {"coverage": climb.score(greedy, False)[0] / T,
                      "regions": climb.score(greedy, True)[1]}}
    for label, first in (("coverage_alone", False), ("regions_first", True)):
        ends = [climb.run(n, first) for n in nets]
        best = max(ends[1:], key=lambda e: (e[2], e[1]) if first else (e[1], e[2]))
        out[label] = {"from_greedy": {"coverage": ends[0][1] / T, "regions": ends[0][2]},
                      "best_of_random_starts": {"coverage": best[1] / T, "regions": best[2]},
                      "random_starts_regions": sorted(int(e[2]) for e in ends[1:])}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", nargs="+", default=["scan", "suzanne"])
    ap.add_argument("--starts", type=int, default=20)
    ap.add_argument("--out", help="also write the JSON here")
    args = ap.parse_args()
    res = [study(name, args.starts) for name in args.objects]
    text = json.dumps(res, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
