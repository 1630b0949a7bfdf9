"""Genetic operators on camera angles, vectorised over a population.

An individual is a flat vector of (azimuth, elevation) pairs in degrees: genes 0, 2, 4, ... are
azimuths (periodic, wrapped into [0, 360)), genes 1, 3, ... elevations (bounded). The bounded
formulas are Deb's as written in DEAP (``cxSimulatedBinaryBounded``, ``mutPolynomialBounded``);
azimuths use the unbounded spread factor on parents brought within 180 degrees of each other, and
mutate as if bounded by +-180 degrees around their value, then wrap.
"""
from __future__ import annotations

import numpy as np

SBX_ETA = 15.0        # crossover distribution index (pymoo's default)
MUTATION_ETA = 20.0   # polynomial mutation distribution index (pymoo's default)


def sbx_bounded(x1, x2, eta, low, high, rng):
    """SBX children for bounded genes (arrays broadcasting together), per DEAP; every gene is
    crossed (the per-gene 0.5 choice is made by ``sbx``)."""
    lo_p, hi_p = np.minimum(x1, x2), np.maximum(x1, x2)
    span = hi_p - lo_p
    same = span <= 1e-14
    span = np.where(same, 1.0, span)
    rand = rng.random(np.shape(x1))

    def spread(beta):
        alpha = 2.0 - beta ** -(eta + 1.0)
        return np.where(rand <= 1.0 / alpha, (rand * alpha) ** (1.0 / (eta + 1.0)),
                        (1.0 / (2.0 - rand * alpha)) ** (1.0 / (eta + 1.0)))

    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        bq1 = spread(1.0 + 2.0 * (lo_p - low) / span)
        bq2 = spread(1.0 + 2.0 * (high - hi_p) / span)
    c1 = np.clip(0.5 * (lo_p + hi_p - bq1 * span), low, high)
    c2 = np.clip(0.5 * (lo_p + hi_p + bq2 * span), low, high)
    swap = rng.random(np.shape(x1)) <= 0.5
    a, b = np.where(swap, c2, c1), np.where(swap, c1, c2)
    return np.where(same, x1, a), np.where(same, x2, b)


def sbx_unbounded(x1, x2, eta, rng):
    """SBX children for unbounded genes, per DEAP's ``cxSimulatedBinary``."""
    rand = rng.random(np.shape(x1))
    beta = np.where(rand <= 0.5, (2.0 * rand) ** (1.0 / (eta + 1.0)),
                    (1.0 / (2.0 * (1.0 - rand))) ** (1.0 / (eta + 1.0)))
    return 0.5 * ((1 + beta) * x1 + (1 - beta) * x2), 0.5 * ((1 - beta) * x1 + (1 + beta) * x2)


def polynomial_bounded(x, eta, low, high, rng):
    """Polynomial mutation of every gene of x, per DEAP's ``mutPolynomialBounded``."""
    span = high - low
    d1 = (x - low) / span
    d2 = (high - x) / span
    rand = rng.random(np.shape(x))
    power = 1.0 / (eta + 1.0)
    lower = rand < 0.5
    val_lo = 2.0 * rand + (1.0 - 2.0 * rand) * (1.0 - d1) ** (eta + 1.0)
    val_hi = 2.0 * (1.0 - rand) + 2.0 * (rand - 0.5) * (1.0 - d2) ** (eta + 1.0)
    with np.errstate(invalid="ignore"):
        dq = np.where(lower, np.abs(val_lo) ** power - 1.0, 1.0 - np.abs(val_hi) ** power)
    return np.clip(x + dq * span, low, high)


def sbx(parents_a, parents_b, elevation_limits, eta, rng, gene_probability=0.5):
    """Cross pairs of individuals (K, 2n) gene by gene; each gene is crossed with probability
    ``gene_probability``."""
    a = np.array(parents_a, float)
    b = np.array(parents_b, float)
    lo, hi = elevation_limits
    az_a, az_b = a[:, 0::2], a[:, 0::2] + (np.mod(b[:, 0::2] - a[:, 0::2] + 180.0, 360.0) - 180.0)
    ca_az, cb_az = sbx_unbounded(az_a, az_b, eta, rng)
    ca_el, cb_el = sbx_bounded(a[:, 1::2], b[:, 1::2], eta, lo, hi, rng)
    cross = rng.random(a.shape) < gene_probability
    out_a, out_b = a.copy(), b.copy()
    out_a[:, 0::2] = np.where(cross[:, 0::2], np.mod(ca_az, 360.0), a[:, 0::2])
    out_b[:, 0::2] = np.where(cross[:, 0::2], np.mod(cb_az, 360.0), b[:, 0::2])
    out_a[:, 1::2] = np.where(cross[:, 1::2], ca_el, a[:, 1::2])
    out_b[:, 1::2] = np.where(cross[:, 1::2], cb_el, b[:, 1::2])
    return out_a, out_b


def mutate(population, elevation_limits, eta, probability, rng):
    """Polynomial mutation of each gene with ``probability``."""
    pop = np.array(population, float)
    lo, hi = elevation_limits
    az = pop[:, 0::2]
    new_az = np.mod(polynomial_bounded(az, eta, az - 180.0, az + 180.0, rng), 360.0)
    new_el = polynomial_bounded(pop[:, 1::2], eta, lo, hi, rng)
    hit = rng.random(pop.shape) < probability
    pop[:, 0::2] = np.where(hit[:, 0::2], new_az, az)
    pop[:, 1::2] = np.where(hit[:, 1::2], new_el, pop[:, 1::2])
    return pop


def stochastic_remainder(fitness, n, rng):
    """Indices of n selected individuals: floor(expected copies) each, the rest drawn with
    replacement in proportion to the fractional parts (Goldberg's stochastic remainder)."""
    f = np.clip(np.asarray(fitness, float), 0.0, None)
    total = f.sum()
    if not np.isfinite(total) or total <= 0:
        return rng.integers(0, len(f), n)
    expected = n * f / total
    whole = np.floor(expected).astype(np.int64)
    chosen = np.repeat(np.arange(len(f)), whole)
    rest = n - len(chosen)
    if rest > 0:
        frac = expected - whole
        p = frac / frac.sum() if frac.sum() > 0 else np.full(len(f), 1.0 / len(f))
        chosen = np.concatenate([chosen, rng.choice(len(f), rest, p=p)])
    return chosen[:n]


def reproduce(population, fitness, elevation_limits, rng, crossover_probability=0.95,
              mutation_probability=0.05, sbx_eta=SBX_ETA, mutation_eta=MUTATION_ETA):
    """One generational replacement: selection, pairwise SBX with ``crossover_probability``,
    polynomial mutation."""
    K = len(population)
    parents = population[rng.permutation(stochastic_remainder(fitness, K, rng))]
    half = K // 2
    a, b = parents[0:2 * half:2], parents[1:2 * half:2]
    ca, cb = sbx(a, b, elevation_limits, sbx_eta, rng)
    mate = rng.random(half) < crossover_probability
    children = parents.copy()
    children[0:2 * half:2] = np.where(mate[:, None], ca, a)
    children[1:2 * half:2] = np.where(mate[:, None], cb, b)
    return mutate(children, elevation_limits, mutation_eta, mutation_probability, rng)
