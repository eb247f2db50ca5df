"""Exact, permutation and bootstrap p-values of the elementary tests, valid on the data RL produces.

Per-seed returns are bounded, often tied at the task's maximum, bimodal and skewed, and an arm has
5-30 seeds. Welch's t and the one-sample t lean on normality there (a referee's simulation found
false rates of 0.06-0.12 against 0.05 on the suite's own data, and p = 0 from a zero standard
error). So every test here is a randomisation test whose level holds without a distribution:

- two samples (:func:`mean_difference`): a mean difference is decided only when two tests both reject
  (the larger p-value), so its size is at most the smaller of theirs:

  - the studentized permutation test (Welch's t as the statistic, its null distribution from
    relabelling the seeds), exact when the arms are exchangeable under the null (ties and caps
    included) and asymptotically valid for unequal variances and shapes (Janssen 1997; Chung and
    Romano 2013). A threshold ``c`` (a margin) is tested by shifting the method's values by ``c``;
  - the studentized bootstrap (bootstrap-t: each arm resampled on its own, Welch's t recentred on
    the estimate), which follows the skew of each arm's mean. Near a cap a location shift cannot
    hold (a method always at 500 shifted by a margin becomes values no run can have) and the
    permutation test alone said "no improvement that matters" in 0.06-0.085 of the samples where
    the truth was +40 over a margin of 25; the bootstrap's resamples without variance keep it from
    trusting a baseline that happened to show no bad seed.
- one sample against a level (:func:`sign_test`): the exact binomial sign test of the median. A
  median needs no variance, so all seeds at the cap are evidence, and it is exact with ties
  (a tie with the threshold counts against the alternative).
- slopes (:func:`slope`, :func:`slope_difference`): permutations of the points over the settings
  (of the labels within each setting for a difference of slopes), studentized slope statistics.
- spread (:func:`sd_ratio`): the ratio of standard deviations, median-centred values permuted
  between the arms after scaling the method's by the ratio under test.
- ranks (:func:`poi`): the probability of improvement, with every relabelling (ties exact).

Each function returns ``(p_greater, p_less)``: the one-sided p-values of H1 "statistic > c" and
H1 "statistic < c" (the orientation and the thresholds come from :mod:`.hypotheses`). Relabellings
are enumerated when there are at most ``EXACT_LIMIT`` of them, else ``n_perm`` are drawn from
``np.random.default_rng(seed)`` and ``p = (1 + hits) / (1 + n_perm)`` (a Monte Carlo test keeps its
level); a p-value below ``REFINE_BELOW`` is drawn again from ``N_FINE`` fresh draws, since Holm
over a figure's 18-24 tests at a look's share of alpha asks for levels below 1 / 2001. The same inputs give the same p-values, bit for bit.
"""

from __future__ import annotations

import math
from functools import lru_cache, wraps
from itertools import combinations

import numpy as np
from scipy import stats as st

EXACT_LIMIT = 20_000
N_PERM = 2000
REFINE_BELOW = 0.005  # a Monte Carlo p this small is drawn again, finer: Holm's levels go below 1 / N_PERM
N_FINE = 20_000


class _Quiet:
    def __enter__(self):
        self._err = np.seterr(all="ignore")

    def __exit__(self, *exc):
        np.seterr(**self._err)


def _refined(test):
    """A Monte Carlo p-value at most :data:`REFINE_BELOW` is replaced by one from :data:`N_FINE` fresh
    draws. That keeps the level: the final p is at most ``a`` only if the fresh one is (for ``a``
    below the cut) or the first one is (above it), and each of those is a valid p-value."""
    @wraps(test)
    def run(*args, n_perm: int = N_PERM, seed: int = 0):
        first = test(*args, n_perm=n_perm, seed=seed)
        if min(first) > REFINE_BELOW or n_perm >= N_FINE:
            return first
        fine = test(*args, n_perm=N_FINE, seed=seed + 1)
        return tuple(f if p <= REFINE_BELOW else p for p, f in zip(first, fine))
    return run


@lru_cache(maxsize=32)
def relabellings(n_a: int, n_b: int, n_perm: int = N_PERM, seed: int = 0) -> tuple[np.ndarray, bool]:
    """Indices ``(R, n_a)`` of the pooled values that form arm a in each relabelling, and True when
    they are all of them (exact). They depend on the sizes and the seed alone, so they are drawn once
    (looks and simulations reuse them)."""
    n = n_a + n_b
    if math.comb(n, n_a) <= EXACT_LIMIT:
        out = np.array(list(combinations(range(n), n_a)), dtype=np.intp).reshape(-1, n_a)
        exact = True
    else:
        rng = np.random.default_rng(seed)
        out = np.sort(np.argsort(rng.random((n_perm, n)), axis=1)[:, :n_a], axis=1)
        exact = False
    out.setflags(write=False)
    return out, exact


@lru_cache(maxsize=16)  # a float copy of the indices: up to 20,000 x 60 each
def _membership(n_a: int, n_b: int, n_perm: int = N_PERM, seed: int = 0) -> tuple[np.ndarray, bool]:
    """:func:`relabellings` as ``(R, n_a + n_b)`` 0/1 rows (which pooled values form arm a), and
    whether they are all of them. A sum over arm a is then one matrix product, several times faster
    than gathering ``(R, n_a)``."""
    idx, exact = relabellings(n_a, n_b, n_perm, seed)
    out = np.zeros((idx.shape[0], n_a + n_b))
    np.put_along_axis(out, idx, 1.0, axis=1)
    out.setflags(write=False)
    return out, exact


@lru_cache(maxsize=32)
def _orders(sizes: tuple[int, ...], n_perm: int, seed: int) -> np.ndarray:
    """``(n_perm, sum(sizes))`` index permutations that shuffle within each consecutive block of ``sizes``."""
    group = np.repeat(np.arange(len(sizes)), sizes)
    rng = np.random.default_rng(seed)
    out = np.argsort(rng.random((n_perm, group.size)) + 2.0 * group[None, :], axis=1)
    out.setflags(write=False)
    return out


def _p(null: np.ndarray, observed: float, exact: bool) -> tuple[float, float]:
    """(P(null >= observed), P(null <= observed)), with the Monte Carlo correction when sampled.
    A tiny tolerance keeps ties that differ by rounding counted as ties."""
    tol = 1e-9 * max(1.0, abs(observed)) if math.isfinite(observed) else 0.0
    ge = int(np.sum(null >= observed - tol))
    le = int(np.sum(null <= observed + tol))
    if exact:
        return ge / null.size, le / null.size
    return (1 + ge) / (1 + null.size), (1 + le) / (1 + null.size)


def _welch_t(d, va, vb, na: int, nb: int, scale: float) -> np.ndarray:
    """Welch's t from the difference and the two variances; a variance below rounding is zero, and
    a difference with no variance is +-inf (0 when there is no difference either)."""
    tiny = 1e-12 * (scale * scale + 1e-300)
    va, vb = np.where(va <= tiny, 0.0, va), np.where(vb <= tiny, 0.0, vb)
    se = np.sqrt(va / na + vb / nb)
    d = np.where(np.abs(d) <= 1e-9 * scale, 0.0, d)
    with _Quiet():
        known = np.where(d == 0, 0.0, np.sign(d) * np.inf)  # no variance: the difference is known exactly
        return np.where(se > 0, d / np.where(se > 0, se, 1.0), known)


def _welch_of_relabellings(pooled: np.ndarray, member: np.ndarray, n_a: int) -> tuple[np.ndarray, float]:
    """Welch's t of every relabelling ``(R,)`` (``member``: :func:`_membership`) and of the observed
    split (the first ``n_a`` values), from sums and sums of squares (the other arm's are the totals
    less arm a's)."""
    n_b = pooled.size - n_a
    scale = float(np.abs(pooled).max()) if pooled.size else 0.0
    z = pooled - pooled.mean()  # centred, so the sums of squares lose no precision
    total, total_sq = z.sum(), (z * z).sum()

    def stat(sa, qa):
        sb, qb = total - sa, total_sq - qa
        va = (qa - sa * sa / n_a) / (n_a - 1)
        vb = (qb - sb * sb / n_b) / (n_b - 1)
        return _welch_t(sa / n_a - sb / n_b, va, vb, n_a, n_b, max(scale, 1e-300))

    sums = member @ np.stack([z, z * z], axis=1)
    null = stat(sums[:, 0], sums[:, 1])
    obs = float(stat(np.array([z[:n_a].sum()]), np.array([(z[:n_a] ** 2).sum()]))[0])
    return null, obs


def _split(pooled: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both arms of every relabelling: ``(R, n_a)`` and ``(R, n_b)``."""
    mask = np.ones((idx.shape[0], pooled.size), dtype=bool)
    np.put_along_axis(mask, idx, False, axis=1)
    rest = np.broadcast_to(np.arange(pooled.size), mask.shape)[mask].reshape(idx.shape[0], -1)
    return pooled[idx], pooled[rest]


@_refined
def two_sample(a: np.ndarray, b: np.ndarray, c: float, n_perm: int = N_PERM, seed: int = 0) -> tuple[float, float]:
    """Studentized permutation test of ``mean(a) - mean(b)`` against ``c``: (p of "> c", p of "< c")."""
    x = np.asarray(a, dtype=float) - c
    y = np.asarray(b, dtype=float)
    member, exact = _membership(x.size, y.size, n_perm, seed)
    null, obs = _welch_of_relabellings(np.concatenate([x, y]), member, x.size)
    return _p(null, obs, exact)


@lru_cache(maxsize=32)
def _resamples(n: int, n_boot: int, seed: int, arm: int) -> np.ndarray:
    """``(n_boot, n)``: how many times each value is drawn in each bootstrap resample (the draws'
    counts, so a resample's sums are one matrix product)."""
    draws = np.random.default_rng([seed, arm, n]).integers(0, n, (n_boot, n))
    out = np.zeros((n_boot, n))
    np.add.at(out, (np.arange(n_boot)[:, None], draws), 1.0)
    out.setflags(write=False)
    return out


def _moments(v: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance (ddof 1) of every resample (``counts``: :func:`_resamples`), from sums of
    values centred on v's mean."""
    z = v - v.mean()
    sums = counts @ np.stack([z, z * z], axis=1)
    s = sums[:, 0]
    return s / v.size, (sums[:, 1] - s * s / v.size) / (v.size - 1)


def _resampled_moments(a, b, n_boot: int, seed: int):
    """(resampled difference minus the observed one, var a*, var b*): the bootstrap-t's null."""
    ma, va = _moments(a, _resamples(a.size, n_boot, seed, 0))
    mb, vb = _moments(b, _resamples(b.size, n_boot, seed, 1))
    return ma - mb, va, vb


@_refined
def bootstrap_t(a: np.ndarray, b: np.ndarray, c: float, n_perm: int = N_PERM, seed: int = 0) -> tuple[float, float]:
    """Studentized bootstrap test of ``mean(a) - mean(b)`` against ``c``: (p of "> c", p of "< c").
    A resample whose arms have no variance gives +-inf (its difference known without error)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = a.mean() - b.mean()
    scale = max(float(np.abs(np.concatenate([a, b])).max()), 1e-300)
    obs = float(_welch_t(np.array([d - c]), np.array([a.var(ddof=1)]), np.array([b.var(ddof=1)]),
                         a.size, b.size, scale)[0])
    diff, va, vb = _resampled_moments(a, b, n_perm, seed)
    null = _welch_t(diff, va, vb, a.size, b.size, scale)
    se = math.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size)
    if se > 1e-9 * scale:  # a resample that drew none of an arm's rare values: studentized by the data's se
        flat = va / a.size + vb / b.size <= 1e-12 * scale * scale
        null = np.where(flat, diff / se, null)
    return _p(null, obs, exact=False)


def cap_floor(a: np.ndarray, b: np.ndarray, c: float, cap: float | None) -> tuple[float, float]:
    """Lower bounds on the p-values of "> c" and "< c" from the seeds below a cap (0 where none binds).

    Returns lie in [0, cap] (CartPole pays 1 a step), so a seed falls at most ``cap`` below it. The
    null of "< c" is ``mean(a) - mean(b) >= c``; as ``mean(a) <= cap`` it needs the baseline's mean
    shortfall below the cap to be at least ``c``, so its seeds fall below the cap at a rate of at
    least ``q = c / cap``, and ``k`` or fewer of ``n`` below it has probability at most
    ``P(Bin(n, q) <= k)``: a p-value valid for any distribution of the baseline's returns. It binds
    where the method sits within ``c`` of the cap, where the other tests rest on the baseline's few
    bad seeds (4 of 5 at 500 and one at 480 say little of the next bad seed). The mirror bounds
    "> c" (``c < 0``: non-inferiority) for a baseline within ``-c`` of the cap."""
    if cap is None or not math.isfinite(cap) or cap <= 0:
        return 0.0, 0.0
    tol = 1e-9 * max(1.0, abs(cap))
    below_a, below_b = int(np.sum(a < cap - tol)), int(np.sum(b < cap - tol))
    floor_for = floor_against = 0.0
    if c > 0 and a.mean() >= cap - c and below_b < b.size:
        floor_against = float(st.binom.cdf(below_b, b.size, min(1.0, c / cap)))
    if c < 0 and b.mean() >= cap + c and below_a < a.size:
        floor_for = float(st.binom.cdf(below_a, a.size, min(1.0, -c / cap)))
    return floor_for, floor_against


def cap_floor_seeds(rate: float, level: float) -> int | None:
    """The fewest seeds per arm at which a cap floor of ``rate`` (``c / cap``) can fall to ``level``:
    every seed of the arm at risk at the cap, ``(1 - rate) ** n <= level``. It is the bound of the
    arithmetic, not of this test: a baseline at the cap on ``1 - rate`` of its seeds and at 0 on the
    rest sits on the null's boundary and shows no seed below the cap in ``n`` seeds with probability
    ``(1 - rate) ** n``, so no test valid for every distribution on [0, cap] rejects below it. None
    where no floor binds."""
    if not 0 < rate < 1 or not 0 < level < 1:
        return None
    return math.ceil(math.log(level) / math.log1p(-rate) - 1e-9)


def mean_difference(a: np.ndarray, b: np.ndarray, c: float, cap: float | None = None, n_perm: int = N_PERM,
                    seed: int = 0) -> tuple[float, float]:
    """The two-sample test of the module's docstring: the larger p-value of the permutation and the
    bootstrap-t tests, side by side, and of :func:`cap_floor` where the task has a cap."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    perm, boot = two_sample(a, b, c, n_perm=n_perm, seed=seed), bootstrap_t(a, b, c, n_perm=n_perm, seed=seed)
    floor = cap_floor(a, b, c, cap)
    return max(perm[0], boot[0], floor[0]), max(perm[1], boot[1], floor[1])


def sign_test(x: np.ndarray, c: float) -> tuple[float, float]:
    """Exact sign test of the median of ``x`` against ``c``: (p of "median > c", p of "median < c").
    Values equal to ``c`` count as neither above nor below (so against both alternatives)."""
    x = np.asarray(x, dtype=float)
    n = x.size
    above, below = int(np.sum(x > c)), int(np.sum(x < c))
    return float(st.binom.sf(above - 1, n, 0.5)), float(st.binom.sf(below - 1, n, 0.5))


@_refined
def poi(a: np.ndarray, b: np.ndarray, n_perm: int = N_PERM, seed: int = 0) -> tuple[float, float]:
    """Permutation test of the probability of improvement P(A > B) + P(A = B) / 2 against 0.5 (the
    Mann-Whitney statistic with every tie kept; values may be +-inf). PoI is a function of arm a's
    rank sum over the pooled values (mid-ranks for ties), so each relabelling only sums ranks."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ranks = st.rankdata(np.concatenate([a, b]))
    member, exact = _membership(a.size, b.size, n_perm, seed)
    offset, pairs = a.size * (a.size + 1) / 2, a.size * b.size
    null = (member @ ranks - offset) / pairs  # sums of half-integers: exact
    return _p(null, float((ranks[:a.size].sum() - offset) / pairs), exact)


def _ols_t(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(slope, standard error) of ``y`` ``(R, n)`` on the fixed positions ``x`` ``(n,)``, from sums."""
    xc = x - x.mean()
    sxx = float((xc**2).sum())
    y = y - y.mean()  # one shift for every row keeps the sums of squares precise
    b = (y @ xc) / sxx
    ss = (y * y).sum(axis=-1) - y.sum(axis=-1) ** 2 / x.size
    rss = np.maximum(ss - b * b * sxx, 0.0)
    rss = np.where(rss <= 1e-12 * (ss + 1e-300), 0.0, rss)
    return b, np.sqrt(rss / (x.size - 2) / sxx)


def _t(b: np.ndarray, se: np.ndarray) -> np.ndarray:
    with _Quiet():
        t = np.where(se > 0, b / np.where(se > 0, se, 1.0), np.sign(b) * np.inf)
    return np.where((se == 0) & (np.abs(b) <= 1e-12), 0.0, t)


@_refined
def slope(x: np.ndarray, y: np.ndarray, c: float, n_perm: int = N_PERM, seed: int = 0) -> tuple[float, float]:
    """Permutation test of the least-squares slope of ``y`` on ``x`` against ``c``: the points of
    ``y - c x`` are exchangeable over the positions when the slope is ``c`` and the seeds are i.i.d."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float) - c * np.asarray(x, dtype=float)
    b, se = _ols_t(x, y[_orders((y.size,), n_perm, seed)])
    b0, se0 = _ols_t(x, y[None, :])
    return _p(_t(b, se), float(_t(b0, se0)[0]), exact=False)


@_refined
def slope_difference(xm, ym, xb, yb, c: float, n_perm: int = N_PERM, seed: int = 0) -> tuple[float, float]:
    """Permutation test of slope(method) - slope(baseline) against ``c``.

    Each arm's values are centred on its own mean (its intercept is not under test) after the
    method's have ``c x`` taken off; under the null the two arms then have the same mean at every
    position, and the method/baseline labels are permuted within each position. The statistic is
    the slope difference over its standard error (the two fits' errors in quadrature)."""
    xm, xb = np.asarray(xm, dtype=float), np.asarray(xb, dtype=float)
    ym = np.asarray(ym, dtype=float) - c * xm
    yb = np.asarray(yb, dtype=float)
    ym, yb = ym - ym.mean(), yb - yb.mean()
    # both arms' points, ordered by position, so the labels can be shuffled within each position
    order = np.argsort(np.concatenate([xm, xb]), kind="stable")
    x = np.concatenate([xm, xb])[order]
    y = np.concatenate([ym, yb])[order]
    is_m = np.concatenate([np.ones(xm.size, bool), np.zeros(xb.size, bool)])[order]
    sizes = tuple(int(k) for k in np.unique(x, return_counts=True)[1])
    yp = y[_orders(sizes, n_perm, seed)]

    def stat(yy: np.ndarray) -> np.ndarray:
        bm, sem = _ols_t(x[is_m], yy[:, is_m])
        bb, seb = _ols_t(x[~is_m], yy[:, ~is_m])
        return _t(bm - bb, np.sqrt(sem**2 + seb**2))

    return _p(stat(yp), float(stat(y[None, :])[0]), exact=False)


def _log_sd_ratio(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    sx, sy = x.std(axis=-1, ddof=1), y.std(axis=-1, ddof=1)
    with _Quiet():
        out = np.log(sx) - np.log(sy)
    return np.where((sx == 0) & (sy == 0), 0.0, out)


@_refined
def sd_ratio(a: np.ndarray, b: np.ndarray, ratio: float, n_perm: int = N_PERM, seed: int = 0) -> tuple[float, float]:
    """Permutation test of SD(a) / SD(b) against ``ratio``: (p of "> ratio", p of "< ratio").

    Each arm is centred on its median (Brown and Forsythe's robust centring); the method's centred
    values are divided by ``ratio``, which makes the two arms' spreads equal under the null, and the
    centred values are relabelled. The statistic is the log ratio of the standard deviations (ddof 1,
    whose small-sample bias cancels in a ratio of equal-sized arms)."""
    x = (np.asarray(a, dtype=float) - np.median(a)) / ratio
    y = np.asarray(b, dtype=float) - np.median(b)
    idx, exact = relabellings(x.size, y.size, n_perm, seed)
    null = _log_sd_ratio(*_split(np.concatenate([x, y]), idx))
    return _p(null, float(_log_sd_ratio(x, y)), exact)
