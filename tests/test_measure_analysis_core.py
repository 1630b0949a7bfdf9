"""Fast tests of the validation's analysis (core/measure.py) on synthetic points: the noise model
fit, the disc radii, triangulation and predicted covariances, the chi-square(3) statistics, the
decision and the whole analysis, each against a closed form, a recount or a numerical derivative."""
import math

import numpy as np
import pytest

from parisian_addon.core import covariance as cov
from parisian_addon.core import measure as me

F, CX, CY = 800.0, 320.0, 240.0
K0 = np.array([[F, 0, CX], [0, F, CY], [0, 0, 1.0]])


def _look_at(C, target=(0.0, 0.0, 0.0)):
    """OpenCV world-to-camera rotation R and t of a camera at C looking at ``target``."""
    C = np.asarray(C, float)
    z = np.asarray(target, float) - C
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-9:
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return R, -R @ C


def _cameras(n=6, radius=5.0, el=20.0):
    P, C = [], []
    for k in range(n):
        a = math.radians(360.0 * k / n)
        e = math.radians(el if k % 2 else -el)
        c = radius * np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
        R, t = _look_at(c)
        P.append(K0 @ np.hstack([R, t[:, None]]))
        C.append(c)
    return np.array(P), np.array(C)


def _proj(P, X):
    x = P @ np.append(X, 1.0)
    return x[:2] / x[2]


def test_disc_radii():
    P, C = _cameras(4)
    X = np.array([[0.0, 0.0, 0.0], [0.5, 0.2, 0.1], [0.1, 0.1, 0.1]])
    rep = {"targets": [{"position": X[0].tolist(), "observations": [{"camera": 0}, {"camera": 1},
                                                                   {"camera": 3}]},
                       {"position": X[1].tolist(), "observations": [{"camera": 2}]},
                       {"position": X[2].tolist(), "observations": []}]}
    r = me.disc_radii(rep, P, target_px=10.0)
    depth = lambda t, c: float(np.linalg.norm(X[t] - C[c]) * 0 + (P[c] @ np.append(X[t], 1))[2])
    want0 = 5.0 * np.median([depth(0, c) / F for c in (0, 1, 3)])
    assert r[0] == pytest.approx(want0) and r[1] == pytest.approx(5.0 * depth(1, 2) / F)
    assert np.isnan(r[2])
    r = me.disc_radii(rep, P, target_px=4.0, limit=[1.0, 1e-4, 1.0])
    assert r[0] == pytest.approx(want0 * 0.4) and r[1] == 1e-4


def test_noise_by_incidence_recount():
    rng = np.random.default_rng(3)
    inc = np.concatenate([rng.uniform(0, 5, 30), rng.uniform(5, 10, 4), rng.uniform(10, 15, 12),
                          [15.0] * 5])
    res = rng.normal(0, 0.3, (len(inc), 2))
    bins = me.noise_by_incidence(inc, res)
    r2 = (res ** 2).sum(axis=1)
    assert [(b["lo"], b["hi"], b["n"]) for b in bins] == [(0.0, 5.0, 30), (10.0, 15.0, 12),
                                                          (15.0, 20.0, 5)]
    for b in bins:
        m = (inc >= b["lo"]) & (inc < b["hi"])
        s = math.sqrt(np.median(r2[m]) / (2 * math.log(2)))
        assert b["sigma"] == pytest.approx(s)
        assert b["x"] == pytest.approx(inc[m].mean())
        assert b["sigma_rms"] == pytest.approx(math.sqrt(r2[m].mean() / 2))
        assert b["se"] == pytest.approx(0.72 * s / math.sqrt(m.sum()))
    assert len(me.noise_by_incidence(inc, res, min_count=4)) == 4
    assert [b["lo"] for b in me.noise_by_incidence(inc, res, bin_width=10.0)] == [0.0, 10.0]
    assert me.noise_by_incidence([], np.zeros((0, 2))) == []


def _bins(xs, a, b, g, n=400):
    s = b * (np.exp(a / (90 - xs)) + np.exp(a / (90 + xs))) + g
    return [{"x": float(x), "sigma": float(v), "se": 0.72 * float(v) / math.sqrt(n)}
            for x, v in zip(xs, s)]


def test_fit_noise_model_recovers_a_model():
    xs = np.arange(2.5, 80, 5.0)
    fit = me.fit_noise_model(_bins(xs, 60.0, 2e-3, 0.01))
    assert fit["a_free"] and fit["a"] == pytest.approx(60.0) and fit["a_best"] == fit["a"]
    assert fit["b"] == pytest.approx(2e-3, rel=1e-6) and fit["g"] == pytest.approx(0.01, rel=1e-6)
    assert fit["chi2"] == pytest.approx(0.0, abs=1e-12) and fit["r2"] == pytest.approx(1.0)
    assert fit["dof"] == len(xs) - 3 and fit["reduced_chi2"] == fit["chi2"] / fit["dof"]
    lo, hi = fit["a_interval"]
    assert lo <= 60.0 <= hi and hi - lo < 30
    # g = 0: the g = 0 fit (b only); b = 0 (flat noise): the b = 0 fit
    fit = me.fit_noise_model(_bins(xs, 60.0, 2e-3, 0.0))
    assert fit["g"] == pytest.approx(0.0, abs=1e-12) and fit["b"] == pytest.approx(2e-3, rel=1e-6)
    fit = me.fit_noise_model(_bins(xs, 60.0, 0.0, 0.05))
    assert fit["b"] == pytest.approx(0.0, abs=1e-12) and fit["g"] == pytest.approx(0.05)
    assert not fit["a_free"] and fit["a"] == me.PAPER_A and fit["dof"] == len(xs) - 2


def test_fit_noise_model_fixes_an_ill_determined_a():
    # three bins: a is not free (fewer than 4), the paper's a with b and g refitted
    xs = np.array([10.0, 40.0, 70.0])
    fit = me.fit_noise_model(_bins(xs, me.PAPER_A, 1e-3, 0.02))
    assert not fit["a_free"] and fit["a"] == me.PAPER_A
    assert fit["b"] == pytest.approx(1e-3, rel=1e-6) and fit["g"] == pytest.approx(0.02)
    assert fit["dof"] == 1
    # a model whose a lies at the grid's end: not free
    xs = np.arange(2.5, 80, 5.0)
    fit = me.fit_noise_model(_bins(xs, 300.0, 1e-6, 0.01), a_grid=np.linspace(100, 300, 21))
    assert not fit["a_free"] and fit["a_best"] == 300.0 and fit["a_interval"][1] == 300.0
    # equal sigmas everywhere: r2 is 1 by convention (nothing to explain)
    bins = [{"x": x, "sigma": 0.1, "se": 0.01} for x in (10.0, 30.0, 50.0, 70.0)]
    assert me.fit_noise_model(bins)["r2"] == 1.0
    with pytest.raises(ValueError, match="at least two incidence bins"):
        me.fit_noise_model(bins[:1])


def test_fit_bg_against_least_squares():
    xs = np.array([5.0, 20.0, 45.0, 60.0, 75.0])
    rng = np.random.default_rng(1)
    s = 1e-3 * (np.exp(70 / (90 - xs)) + np.exp(70 / (90 + xs))) + 0.02 + rng.normal(0, 1e-3, 5)
    se = np.full(5, 1e-3)
    b, g, chi2 = me._fit_bg(xs, s, se, 70.0)
    f = np.exp(70 / (90 - xs)) + np.exp(70 / (90 + xs))
    A = np.stack([f, np.ones(5)], 1) / 1e-3
    coef = np.linalg.lstsq(A, s / 1e-3, rcond=None)[0]
    assert (b, g) == pytest.approx(tuple(coef))
    assert chi2 == pytest.approx(float(np.sum(((s - coef[0] * f - coef[1]) / 1e-3) ** 2)))


def test_triangulation_and_reprojection():
    P, _ = _cameras(5)
    X = np.array([0.2, -0.1, 0.3])
    uv = np.array([_proj(p, X) for p in P])
    assert me.triangulate_linear(P, uv) == pytest.approx(X, abs=1e-9)
    assert me.triangulate_ml(P, uv, np.ones(5)) == pytest.approx(X, abs=1e-9)
    assert me.reprojection(P, X, uv) == pytest.approx(np.zeros((5, 2)), abs=1e-9)
    assert me.reprojection(P, X, uv + [1.0, -2.0])[3] == pytest.approx([1.0, -2.0])
    # with noise: the ML point minimises the weighted reprojection error (zero gradient), the
    # linear one does not in general
    rng = np.random.default_rng(5)
    noisy = uv + rng.normal(0, 2.0, uv.shape)
    sig = np.array([1.0, 2.0, 0.5, 1.0, 3.0])
    cost = lambda Y: float(np.sum((me.reprojection(P, Y, noisy) / sig[:, None]) ** 2))
    Xml = me.triangulate_ml(P, noisy, sig, iterations=20)
    h = 1e-6
    grad = [(cost(Xml + h * e) - cost(Xml - h * e)) / (2 * h) for e in np.eye(3)]
    assert np.abs(grad).max() < 1e-3
    Xlin = me.triangulate_linear(P, noisy)
    assert cost(Xml) < cost(Xlin)
    # from a start 0.05 away, one iteration gets most of the way, the default all of it
    X0 = Xml + 0.05
    one = me.triangulate_ml(P, noisy, sig, X0=X0, iterations=1)
    assert np.linalg.norm(one - Xml) < 0.01 * np.linalg.norm(X0 - Xml)
    assert me.triangulate_ml(P, noisy, sig, X0=X0) == pytest.approx(Xml, abs=1e-9)
    assert me.triangulate_ml(P, noisy, sig, X0=X0, iterations=0) == pytest.approx(X0)


def test_predicted_covariances_against_numerical_propagation():
    P, _ = _cameras(4)
    X = np.array([[0.1, 0.2, 0.0], [-0.3, 0.1, 0.2], [0.0, 0.0, 0.5]])
    obs = [(0, 0), (0, 1), (0, 3), (1, 1), (1, 2), (2, 0)]       # target 2 seen once
    t = np.array([o[0] for o in obs])
    c = np.array([o[1] for o in obs])
    sig = np.array([1.0, 0.5, 2.0, 1.5, 1.0, 1.0])
    for model in (cov.LINEAR, cov.ML):
        L = me.predicted_covariances(P, X, t, c, sig, model)
        assert L.shape == (3, 3, 3) and np.isnan(L[2]).all()
        for k in (0, 1):
            rows = np.nonzero(t == k)[0]
            Pk = P[c[rows]]
            uv = np.array([_proj(p, X[k]) for p in Pk])
            if model == cov.ML:
                J = []
                for p in Pk:
                    d = []
                    for e in np.eye(3):
                        d.append((_proj(p, X[k] + 1e-6 * e) - _proj(p, X[k] - 1e-6 * e)) / 2e-6)
                    J.append(np.array(d).T)
                J = np.concatenate(J)
                W = np.diag(np.repeat(1 / sig[rows] ** 2, 2))
                want = np.linalg.inv(J.T @ W @ J)
            else:          # first-order propagation of the pixel noise through the linear LS
                flat = uv.ravel()
                D = np.zeros((3, len(flat)))
                for i in range(len(flat)):
                    e = np.zeros(len(flat))
                    e[i] = 1e-5
                    D[:, i] = (me.triangulate_linear(Pk, (flat + e).reshape(-1, 2))
                               - me.triangulate_linear(Pk, (flat - e).reshape(-1, 2))) / 2e-5
                want = D @ np.diag(np.repeat(sig[rows] ** 2, 2)) @ D.T
            assert L[k] == pytest.approx(want, rel=1e-4, abs=1e-12), (model, k)


def test_chi2_3_functions():
    x = np.linspace(0, 40, 400001)
    pdf = me.chi2_3_pdf(x)
    # the density integrates to the CDF (trapezoids)
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (pdf[1:] + pdf[:-1]) * np.diff(x))])
    for v in (0.5, 2.366, 3.0, 7.815, 20.0):
        i = int(round(v / 1e-4))
        assert me.chi2_3_cdf(x[i]) == pytest.approx(cdf[i], abs=1e-7)
    assert me.chi2_3_pdf(-1.0) == 0.0 and me.chi2_3_cdf(-1.0) == 0.0
    assert me.chi2_3_pdf(2.0) == pytest.approx(math.sqrt(2) * math.exp(-1) / math.sqrt(2 * math.pi))
    assert me.chi2_3_quantile(0.5) == pytest.approx(2.365974, abs=1e-5)
    assert me.chi2_3_quantile(0.95) == pytest.approx(7.814728, abs=1e-5)
    assert me.chi2_3_quantile(0.999) == pytest.approx(16.26624, abs=1e-4)
    assert me.chi2_3_quantile(0.1) == pytest.approx(0.5843744, abs=1e-6)


def test_ks_statistic_against_its_definition():
    rng = np.random.default_rng(8)
    e = (rng.normal(size=(50, 3)) ** 2).sum(axis=1)
    d, p = me.ks_chi2_3(e)
    s = np.sort(e)
    F_ = me.chi2_3_cdf(s)
    n = len(s)
    want = max(max((i + 1) / n - F_[i], F_[i] - i / n) for i in range(n))
    assert d == pytest.approx(want)
    t = (math.sqrt(n) + 0.12 + 0.11 / math.sqrt(n)) * d
    series = 2 * sum((-1) ** (j - 1) * math.exp(-2 * j * j * t * t) for j in range(1, 200))
    assert p == pytest.approx(min(max(series, 0.0), 1.0))
    assert 0.01 < p <= 1.0
    d, p = me.ks_chi2_3(e * 3)                     # far off: p near 0
    assert p < 1e-6 and d > 0.4
    d, p = me.ks_chi2_3([2.366])                   # one value at the median: d = 1/2
    assert d == pytest.approx(0.5, abs=1e-4)


def test_e_statistics_recount():
    e = np.array([0.5, 1.0, 2.0, 3.0, 10.0])
    st = me.e_statistics(e)
    assert st["n"] == 5 and st["mean"] == pytest.approx(3.3) and st["median"] == 2.0
    assert st["max"] == 10.0
    assert st["quantiles"] == {"0.5": 2.0, "0.9": pytest.approx(7.2),
                               "0.99": pytest.approx(9.72)}
    assert st["chi2_3_quantiles"]["0.5"] == pytest.approx(2.366, abs=1e-3)
    assert st["chi2_3_quantiles"]["0.9"] == pytest.approx(6.2514, abs=1e-3)
    assert st["chi2_3_quantiles"]["0.99"] == pytest.approx(11.3449, abs=1e-3)
    assert (st["ks"], st["ks_p"]) == me.ks_chi2_3(e)


def test_measured_keeps_the_ok_ones():
    ms = [{"status": "ok", "target": 3, "camera": 1, "uv": [1.0, 2.0], "incidence_deg": 10.0},
          {"status": "far", "target": 4, "camera": 0, "uv": [5.0, 6.0], "incidence_deg": 20.0},
          {"status": "ok", "target": 0, "camera": 2, "uv": [3.0, 4.0], "incidence_deg": 30.0}]
    ok, t, c, uv, inc = me.measured(ms)
    assert ok == [ms[0], ms[2]] and t.tolist() == [3, 0] and c.tolist() == [1, 2]
    assert uv.tolist() == [[1.0, 2.0], [3.0, 4.0]] and inc.tolist() == [10.0, 30.0]
    assert t.dtype == np.int64 and c.dtype == np.int64
    ok, t, c, uv, inc = me.measured(ms[1:2])
    assert ok == [] and uv.shape == (0, 2)


def _decide_input(measured=98, planned=100, crowded=0, mean=3.0, median=2.0, mx=8.0, n=50,
                  ratio=1.0, vf=1.0):
    return {"observations": {"measured": measured, "planned": planned,
                             "by_status": {"ok": measured, "crowded": crowded}},
            "normalised_error": {"mean": mean, "median": median, "max": mx, "n": n},
            "triangulation": {"rms_ratio": ratio}, "variance_factor": {"value": vf}}


def test_max_e_limit_and_decide():
    q = me.chi2_3_quantile(1 - 0.001 / 50)
    assert me.max_e_limit({"median": 2.0, "n": 50}) == pytest.approx(q)
    k = 4.0 / me.chi2_3_quantile(0.5)
    assert me.max_e_limit({"median": 4.0, "n": 50}) == pytest.approx(k * q)
    d = me.decide(_decide_input())
    assert d["pass"] and set(d["checks"]) == {"detected", "mean_e", "rms_ratio", "max_e",
                                              "variance_factor"}
    assert d["checks"]["detected"] == {"value": 0.98, "range": [0.95, 1.0], "pass": True}
    assert d["checks"]["mean_e"] == {"value": 3.0, "range": [2.0, 4.5], "pass": True}
    assert d["checks"]["rms_ratio"]["range"] == [pytest.approx(1 / 1.5), 1.5]
    assert d["checks"]["max_e"]["range"] == [0.0, pytest.approx(q)]
    assert d["checks"]["variance_factor"]["range"] == [0.5, 2.0]
    # each rule fails alone, at its limits
    for kw, name in ((dict(measured=94), "detected"), (dict(mean=4.51), "mean_e"),
                     (dict(mean=1.99), "mean_e"), (dict(ratio=1.51), "rms_ratio"),
                     (dict(ratio=0.66), "rms_ratio"), (dict(mx=q + 0.01), "max_e"),
                     (dict(vf=2.01), "variance_factor"), (dict(vf=0.49), "variance_factor")):
        d = me.decide(_decide_input(**kw))
        assert not d["pass"] and [k for k, c in d["checks"].items() if not c["pass"]] == [name]
    for kw in (dict(measured=95), dict(mean=4.5), dict(mean=2.0), dict(ratio=1.5),
               dict(vf=2.0), dict(vf=0.5), dict(measured=100)):
        assert me.decide(_decide_input(**kw))["pass"], kw
    # crowded observations do not count against detection
    d = me.decide(_decide_input(measured=88, crowded=6))
    assert d["checks"]["detected"]["value"] == pytest.approx(88 / 94) and not d["pass"]
    d = me.decide(_decide_input(measured=90, crowded=10))
    assert d["checks"]["detected"]["value"] == 1.0 and d["pass"]
    assert me.decide(_decide_input(measured=0, planned=0))["checks"]["detected"]["value"] == 0


def _scene(seed=0, n_targets=40, model_noise=1.0):
    """Six cameras, targets in a ball, measurements with the paper's noise at random incidence."""
    P, C = _cameras(6)
    rng = np.random.default_rng(seed)
    X = rng.uniform(-0.5, 0.5, (n_targets, 3))
    ms = []
    noise = dict(a=me.PAPER_A, b=1.31e-3 * model_noise, g=8e-3 * model_noise)
    for t in range(n_targets):
        cams = rng.choice(6, 2 + t % 4, replace=False)
        for c in cams:
            inc = float(rng.uniform(0, 75))
            s = float(cov.sigma_incidence(inc, **noise)) * 20      # pixels
            uv = _proj(P[c], X[t]) + rng.normal(0, s, 2)
            ms.append({"target": t, "camera": int(c), "incidence_deg": inc, "status": "ok",
                       "uv": uv.tolist()})
    return P, X, ms


@pytest.mark.parametrize("model", [cov.LINEAR, cov.ML, "bundle"])
def test_analyse_against_a_recount(model):
    P, X, ms = _scene()
    ms.append({"target": 0, "camera": 5, "incidence_deg": 10.0, "status": "no_blob", "uv": None})
    ms.append({"target": 1, "camera": 5, "incidence_deg": 10.0, "status": "crowded", "uv": None})
    # target 39 measured once only: no triangulation
    ms = [m for m in ms if m["target"] != 39] + [dict(ms[-3], target=39, camera=0)]
    rep = {"fitness": {"covariance_model": model}}
    res = me.analyse(rep, P, ms, X, mm_per_unit=10.0)
    kind = cov.ML if model == "bundle" else model
    assert res["covariance_model"] == kind
    ok = [m for m in ms if m["status"] == "ok"]
    assert res["observations"] == {"planned": len(ms), "measured": len(ok),
                                   "missed": len(ms) - len(ok),
                                   "by_status": {"ok": len(ok), "no_blob": 1, "crowded": 1}}
    resid = np.array([np.asarray(m["uv"]) - _proj(P[m["camera"]], X[m["target"]]) for m in ok])
    assert np.array([m["residual"] for m in ok]) == pytest.approx(resid)
    inc = np.array([m["incidence_deg"] for m in ok])
    assert res["noise"]["bins"] == me.noise_by_incidence(inc, resid)
    fit = res["noise"]["fit"]
    assert fit == me.fit_noise_model(res["noise"]["bins"])
    assert res["noise"]["residual_rms_px"] == pytest.approx(
        math.sqrt(np.mean((resid ** 2).sum(axis=1)) / 2))
    sig = cov.sigma_incidence(inc, fit["a"], fit["b"], fit["g"])
    targets = res["targets"]
    assert [p["target"] for p in targets] == list(range(39))
    chi2, dof, d2, tr = 0.0, 0, [], []
    for p in targets:
        rows = [i for i, m in enumerate(ok) if m["target"] == p["target"]]
        Pk = P[[ok[i]["camera"] for i in rows]]
        uv = np.array([ok[i]["uv"] for i in rows])
        sk = sig[rows]
        Xl = me.triangulate_linear(Pk, uv)
        Xm = me.triangulate_ml(Pk, uv, sk, Xl)
        Xt = Xl if kind == cov.LINEAR else Xm
        assert p["n_obs"] == len(rows) and p["position"] == X[p["target"]].tolist()
        assert p["measured"] == pytest.approx(Xt.tolist())
        d = Xt - X[p["target"]]
        assert p["error"] == pytest.approx(np.linalg.norm(d))
        assert p["error_ml"] == pytest.approx(np.linalg.norm(Xm - X[p["target"]]))
        assert p["error_linear"] == pytest.approx(np.linalg.norm(Xl - X[p["target"]]))
        Lam = me.predicted_covariances(Pk, X[p["target"]][None], np.zeros(len(rows), int),
                                       np.arange(len(rows)), sk, kind)[0]
        assert np.array(p["covariance"]) == pytest.approx(Lam)
        assert p["sigma_predicted"] == pytest.approx(math.sqrt(np.trace(Lam)))
        assert p["e"] == pytest.approx(float(d @ np.linalg.inv(Lam) @ d))
        r = np.array([(uv[i] - _proj(Pk[i], Xm)) / sk[i] for i in range(len(rows))])
        chi2 += float((r ** 2).sum())
        dof += 2 * len(rows) - 3
        d2.append(d @ d)
        tr.append(np.trace(Lam))
    tri = res["triangulation"]
    rms, pred = math.sqrt(np.mean(d2)), math.sqrt(np.mean(tr))
    assert tri["method"] == ("linear" if kind == cov.LINEAR else "ml")
    assert tri["n_targets"] == 39
    assert tri["rms_error"] == pytest.approx(rms) and tri["rms_error_mm"] == pytest.approx(10 * rms)
    worst = max(p["error"] for p in targets)
    assert tri["worst_error"] == pytest.approx(worst)
    assert tri["worst_error_mm"] == pytest.approx(10 * worst)
    assert tri["predicted_rms"] == pytest.approx(pred)
    assert tri["predicted_rms_mm"] == pytest.approx(10 * pred)
    assert tri["rms_ratio"] == pytest.approx(rms / pred)
    assert tri["rms_error_linear_mm"] == pytest.approx(
        10 * math.sqrt(np.mean([p["error_linear"] ** 2 for p in targets])))
    assert tri["rms_error_ml_mm"] == pytest.approx(
        10 * math.sqrt(np.mean([p["error_ml"] ** 2 for p in targets])))
    assert res["variance_factor"] == {"value": pytest.approx(chi2 / dof), "dof": dof}
    assert res["normalised_error"] == me.e_statistics([p["e"] for p in targets])
    assert res["mm_per_unit"] == 10.0
    assert res["decision"] == me.decide(res)
    # the prediction holds on these measurements (the noise is the model's)
    assert res["decision"]["checks"]["mean_e"]["pass"]


def test_analyse_defaults_and_refusals():
    P, X, ms = _scene(1)
    res = me.analyse({}, P, ms, X)
    assert res["covariance_model"] == cov.LINEAR and res["mm_per_unit"] == 1000.0
    assert me.analyse({"fitness": {}}, P, ms, X, model=cov.ML)["covariance_model"] == cov.ML
    with pytest.raises(ValueError, match="no target was measured in any image"):
        me.analyse({}, P, [dict(m, status="far") for m in ms], X)
    # the first target measured once: left out, every later one kept
    first = [i for i, m in enumerate(ms) if m["target"] == 0]
    few = [m for i, m in enumerate(ms) if i not in first[1:]]
    twice = sorted({m["target"] for m in few
                    if sum(1 for q in few if q["target"] == m["target"]) >= 2})
    assert 0 not in twice and len(twice) > 1
    assert [p["target"] for p in me.analyse({}, P, few, X)["targets"]] == twice
    P, X, ms = _scene(2, n_targets=200)
    one = list({m["target"]: m for m in ms}.values())          # one measurement per target
    with pytest.raises(ValueError, match="no target was measured in two images or more"):
        me.analyse({}, P, one, X)


def test_fit_noise_model_interval_at_the_grid_edges_and_its_figures_on_noisy_bins():
    """Four bins (the fewest with a free a) whose chi-square profile is within 1 of its minimum
    on exactly the second to the second-last grid value: a free, interval [50, 70]. On bins off
    the model the figures follow their definitions: chi2 the weighted residual sum of the
    returned model, r2 = 1 - SS_res / SS_tot."""
    xs = np.array([10.0, 30.0, 50.0, 70.0])
    fit = me.fit_noise_model(_bins(xs, 60.0, 2e-3, 0.01),
                             a_grid=np.array([30.0, 50.0, 60.0, 70.0, 90.0]))
    assert fit["a_free"] and fit["a"] == 60.0 and fit["a_interval"] == [50.0, 70.0]
    assert fit["dof"] == 1
    xs = np.arange(2.5, 80, 5.0)
    bins = _bins(xs, 60.0, 2e-3, 0.01)
    for i, b in enumerate(bins):
        b["sigma"] *= 1.0 + 0.03 * (-1) ** i * (1 + i % 3)
    fit = me.fit_noise_model(bins)
    s = np.array([b["sigma"] for b in bins])
    se = np.array([b["se"] for b in bins])
    a, bb, g = fit["a"], fit["b"], fit["g"]
    model = bb * (np.exp(a / (90 - xs)) + np.exp(a / (90 + xs))) + g
    assert fit["chi2"] == pytest.approx(float(np.sum(((s - model) / se) ** 2)), rel=1e-9)
    assert fit["r2"] == pytest.approx(1 - np.sum((s - model) ** 2) / np.sum((s - s.mean()) ** 2))
    assert 0.5 < fit["r2"] < 1.0
    dof = len(xs) - (3 if fit["a_free"] else 2)
    assert fit["dof"] == dof and fit["reduced_chi2"] == pytest.approx(fit["chi2"] / dof)
    assert fit["reduced_chi2"] > 1                       # the interval widened by it
    # the interval: where the profile's chi2 is within max(1, its reduced minimum) of it
    grid = np.linspace(1.0, 300.0, 300)
    prof = []
    for av in grid:
        B = np.stack([np.exp(av / (90 - xs)) + np.exp(av / (90 + xs)), np.ones_like(xs)], 1)
        best = np.inf
        for cols in ([0, 1], [0], [1]):                 # b, g >= 0: the full fit or one of them
            coef, *_ = np.linalg.lstsq(B[:, cols] / se[:, None], s / se, rcond=None)
            if np.all(coef >= 0):
                best = min(best, float(np.sum(((s - B[:, cols] @ coef) / se) ** 2)))
        prof.append(best)
    prof = np.array(prof)
    k = int(np.argmin(prof))
    inside = np.nonzero(prof <= prof[k] + max(1.0, prof[k] / (len(xs) - 3)))[0]
    assert fit["a_best"] == grid[k]
    assert fit["a_interval"] == [grid[inside[0]], grid[inside[-1]]]
