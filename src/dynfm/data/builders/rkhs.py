"""Builder of the synthetic RKHS corpora ``rkhs-pretrain`` (u ≡ 0) and ``rkhs-control`` (f(x, u)).

The paper's pipeline, step by step, vectorized over a batch of candidate trajectories:

1. sample one vector field per candidate: support points uniform in ``[x_min, x_max]^{d_x}``
   (times ``[u_min, u_max]^{d_u}`` for ``rkhs-control``, whose kernel acts on the joint space),
   coefficients ``α ~ N(0, σ_α²)``, each component rescaled to an RKHS norm drawn uniformly from
   ``[norm_min, norm_max]``;
2. integrate one trajectory per field with Euler steps of ``dt`` from a uniform initial state;
3. divergence guard: drop any trajectory that leaves ``|x| ≤ x_guard`` or is not finite;
4. total-variation selection: keep ``tv_min ≤ TV ≤ tv_max`` and
   ``|TV(context) − TV(prediction)| ≤ tv_delta`` (context = the first ``context`` steps);
5. bin the kept trajectories by TV into ``n_bins`` equal bins on ``[tv_min, tv_max]`` and
   downsample over-represented bins (`balance_bins`): a shard draws ``oversample · n`` kept
   candidates, then finds the smallest per-bin cap that leaves exactly ``n`` rows; rare bins
   keep everything, crowded bins are cut to the cap.

Every shard holds exactly ``n`` rows and depends only on its seed.

``generator.arith`` names the arithmetic (docs/design.md "Reproducible across CPUs"): ``numpy``
(the default, what an absent field means: the v1 corpora) computes in float32 with numpy's SIMD
``exp``, ``einsum``, FFT and pairwise sums; ``portable`` computes the field, the norms, the pink
noise and the TV with correctly rounded operations only, every sum in index order
(`dynfm.systems.portable_math`), so its bytes are the same on every CPU (``rkhs-control@v2``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dynfm.data.builders import BuildContext, ShardData, ShardSpec, as_range, register_builder
from dynfm.data.trajectory import DataError
from dynfm.systems.noise import pink_noise, pink_noise_portable
from dynfm.systems.portable_math import check_fp_environment
from dynfm.systems.rkhs import evaluate, evaluate_portable, rkhs_norms, rkhs_norms_portable

ARITHS = ("numpy", "portable")


def validate_generator(cfg: dict[str, Any]) -> dict[str, Any]:
    """Check the generator section; every error names the field."""
    where = f"datasets/{cfg.get('id', '?')}/config.yaml"
    g = dict(cfg.get("generator") or {})
    need = (
        "x_min",
        "x_max",
        "n_support",
        "lengthscale",
        "sigma2",
        "sigma_alpha",
        "norm_min",
        "norm_max",
        "dt",
        "tv_min",
        "tv_max",
        "tv_delta",
        "n_bins",
        "d_x",
        "context",
    )
    missing = [k for k in need if k not in g]
    if missing:
        raise DataError(f"{where}: generator lacks field(s) {missing}")

    def num(k: str) -> float:
        if not isinstance(g[k], (int, float)) or isinstance(g[k], bool) or not math.isfinite(g[k]):
            raise DataError(f"{where}: generator.{k} must be a finite number, got {g[k]!r}")
        return float(g[k])

    if num("x_min") >= num("x_max"):
        raise DataError(f"{where}: generator.x_min ({g['x_min']}) must be < generator.x_max ({g['x_max']})")
    if num("norm_min") > num("norm_max") or num("norm_min") <= 0:
        raise DataError(f"{where}: generator.norm_min ({g['norm_min']}) must be > 0 and <= norm_max ({g['norm_max']})")
    if num("tv_min") > num("tv_max") or num("tv_min") < 0:
        raise DataError(f"{where}: generator.tv_min ({g['tv_min']}) must be >= 0 and <= tv_max ({g['tv_max']})")
    if num("dt") <= 0:
        raise DataError(f"{where}: generator.dt must be > 0, got {g['dt']}")
    if num("tv_delta") < 0:
        raise DataError(f"{where}: generator.tv_delta must be >= 0, got {g['tv_delta']}")
    for k in ("sigma2", "sigma_alpha"):
        if num(k) <= 0:
            raise DataError(f"{where}: generator.{k} must be > 0, got {g[k]}")
    for k in ("n_support", "n_bins", "context"):
        if not isinstance(g[k], int) or g[k] < 1:
            raise DataError(f"{where}: generator.{k} must be a positive integer, got {g[k]!r}")
    L, d_max = cfg["schema"]["L"], cfg["schema"]["d_x"]
    if not 1 <= g["context"] < L:
        raise DataError(f"{where}: generator.context must be in [1, L-1 = {L - 1}], got {g['context']}")
    dims = g["d_x"] if isinstance(g["d_x"], list) else [g["d_x"]]
    if not dims or any(not isinstance(d, int) or not 1 <= d <= d_max for d in dims):
        raise DataError(
            f"{where}: generator.d_x entries must be integers in [1, schema.d_x = {d_max}], got {g['d_x']!r}"
        )
    g["d_x"] = dims
    g["lengthscale"] = as_range(g["lengthscale"], "lengthscale", where)
    if g["lengthscale"][0] <= 0:
        raise DataError(f"{where}: generator.lengthscale must be > 0")
    g.setdefault("x_guard", 10.0 * max(abs(g["x_min"]), abs(g["x_max"])))
    g.setdefault("batch", 4096)
    g.setdefault("max_attempts_factor", 50)
    g.setdefault("oversample", 2.0)
    g.setdefault("actions", None)
    g.setdefault("arith", "numpy")  # absent: the arithmetic that made the v1 corpora
    if g["arith"] not in ARITHS:
        raise DataError(f"{where}: generator.arith must be one of {list(ARITHS)}, got {g['arith']!r}")
    if g["actions"] is not None:
        a = g["actions"]
        for k in ("u_min", "u_max"):
            if k not in a:
                raise DataError(f"{where}: generator.actions lacks field {k!r}")
        if a["u_min"] >= a["u_max"]:
            raise DataError(f"{where}: generator.actions.u_min must be < u_max")
        a.setdefault("p_step", 0.5)
    return g


def _actions(
    rng: np.random.Generator, b: int, L: int, d_u: int, a: dict[str, Any], portable: bool = False
) -> np.ndarray:
    """Per trajectory either pink noise or a piecewise-constant step signal, inside [u_min, u_max]."""
    lo, hi = float(a["u_min"]), float(a["u_max"])
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    noise = (pink_noise_portable if portable else pink_noise)(rng, b * d_u, L)
    pink = np.clip(noise.reshape(b, d_u, L).transpose(0, 2, 1) * half / 2.5, -half, half)
    n_switch = rng.integers(1, 5, size=b)
    steps = np.empty((b, L, d_u))
    t = np.arange(L)
    for k in range(b):  # tiny per-trajectory loop over switch times only
        cuts = np.sort(rng.integers(1, L, size=n_switch[k]))
        seg = np.searchsorted(cuts, t, side="right")
        levels = rng.uniform(-half, half, size=(n_switch[k] + 1, d_u))
        steps[k] = levels[seg]
    use_step = rng.random(b) < float(a["p_step"])
    return (mid + np.where(use_step[:, None, None], steps, pink)).astype(np.float32)


def simulate_batch(
    rng: np.random.Generator, g: dict[str, Any], b: int, L: int, d_max: int, d_u: int
) -> dict[str, np.ndarray]:
    """Steps 1–3 for ``b`` candidates; returns the arrays of all of them plus a ``valid`` mask."""
    n = int(g["n_support"])
    dims = np.asarray(g["d_x"])
    d = dims[rng.integers(0, len(dims), size=b)]
    mask = (np.arange(d_max)[None, :] < d[:, None]).astype(np.float32)  # [b, d_max]
    ctrl = g["actions"] is not None
    d_in = d_max + (d_u if ctrl else 0)
    support = rng.uniform(g["x_min"], g["x_max"], size=(b, n, d_in)).astype(np.float32)
    support[:, :, :d_max] *= mask[:, None, :]
    if ctrl:
        support[:, :, d_max:] = rng.uniform(g["actions"]["u_min"], g["actions"]["u_max"], size=(b, n, d_u))
    lo, hi = g["lengthscale"]
    ell = rng.uniform(lo, hi, size=b).astype(np.float32) if hi > lo else np.full(b, lo, np.float32)
    sigma2 = float(g["sigma2"])
    alpha = (rng.standard_normal((b, d_max, n)) * g["sigma_alpha"]).astype(np.float32) * mask[:, :, None]
    target = rng.uniform(g["norm_min"], g["norm_max"], size=(b, d_max)).astype(np.float32) * mask
    portable = g.get("arith", "numpy") == "portable"
    if portable:
        check_fp_environment()
        norm = rkhs_norms_portable(support, alpha, ell, sigma2).astype(np.float32)
    else:
        norm = rkhs_norms(support, alpha, ell, sigma2)
    alpha *= (target / np.where(norm > 0, norm, 1.0))[:, :, None]
    # time-major buffer: each step reads and writes one contiguous [b, d] slab
    xt = np.zeros((L, b, d_max), dtype=np.float32)
    xt[0] = rng.uniform(g["x_min"], g["x_max"], size=(b, d_max)).astype(np.float32) * mask
    u = _actions(rng, b, L, d_u, g["actions"], portable) if ctrl else np.zeros((b, L, d_u), np.float32)
    ut = np.ascontiguousarray(u.transpose(1, 0, 2))
    dt = np.float32(g["dt"])
    guard = np.float32(g["x_guard"])
    if portable:  # float64 copies once, not at every step
        sup64, alpha64 = support.astype(np.float64), alpha.astype(np.float64)

        def field(z: np.ndarray) -> np.ndarray:
            return evaluate_portable(z, sup64, alpha64, ell, sigma2).astype(np.float32)
    else:
        s_sq = (support * support).sum(-1)

        def field(z: np.ndarray) -> np.ndarray:
            return evaluate(z, support, alpha, ell, sigma2, s_sq)

    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(L - 1):
            z = np.concatenate([xt[k], ut[k]], axis=1) if ctrl else xt[k]
            f = field(z)
            f *= dt
            np.add(xt[k], f, out=xt[k + 1])
            # keep a diverging row finite (it is dropped below) so no overflow spreads
            np.clip(xt[k + 1], -4 * guard, 4 * guard, out=xt[k + 1])
    x = np.ascontiguousarray(xt.transpose(1, 0, 2))
    valid = np.isfinite(x).all(axis=(1, 2)) & (np.abs(x).max(axis=(1, 2)) <= guard)
    return {"x": x, "u": u, "support": support, "alpha": alpha, "ell": ell, "d": d, "valid": valid, "norm": target}


def total_variation(x: np.ndarray) -> np.ndarray:
    """``TV = Σ_k ‖x_k − x_{k−1}‖`` along axis 1, for ``x [B, T, d]``."""
    if x.shape[1] < 2:
        return np.zeros(x.shape[0], dtype=x.dtype)
    return np.linalg.norm(np.diff(x, axis=1), axis=-1).sum(axis=1)


def total_variation_portable(x: np.ndarray) -> np.ndarray:
    """`total_variation` in float64 with every sum in index order (over d, then over k): ``[B]``."""
    x = np.asarray(x, dtype=np.float64)
    tv = np.zeros(x.shape[0])
    for k in range(1, x.shape[1]):
        diff = x[:, k, 0] - x[:, k - 1, 0]
        sq = diff * diff
        for j in range(1, x.shape[2]):
            diff = x[:, k, j] - x[:, k - 1, j]
            sq += diff * diff
        tv += np.sqrt(sq)
    return tv


def tv_selection(x: np.ndarray, g: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Step 4: the keep mask and each trajectory's TV."""
    c = int(g["context"])
    tv_of = total_variation_portable if g.get("arith", "numpy") == "portable" else total_variation
    tv = tv_of(x)
    tv_ctx = tv_of(x[:, :c])
    tv_pred = tv_of(x[:, c:])
    keep = (tv >= g["tv_min"]) & (tv <= g["tv_max"]) & (np.abs(tv_ctx - tv_pred) <= g["tv_delta"])
    return keep, tv


def balance_bins(bins: np.ndarray, n_bins: int, n: int) -> tuple[np.ndarray, int]:
    """Step 5, water-filling: the smallest per-bin cap that still leaves ``n`` rows.

    Bins with fewer than ``cap`` members keep all of them (rare behaviour is never thrown away);
    over-represented bins keep their first ``cap`` in arrival order. Ties at the cap are cut in
    arrival order so the result has exactly ``n`` rows. Returns positions (sorted) and the cap.
    """
    counts = np.bincount(bins, minlength=n_bins)
    lo, hi = 0, int(counts.max())
    while lo < hi:  # smallest cap with sum(min(counts, cap)) >= n
        mid = (lo + hi) // 2
        if np.minimum(counts, mid).sum() >= n:
            hi = mid
        else:
            lo = mid + 1
    cap = lo
    rank = np.zeros(bins.size, dtype=np.int64)
    for b in range(n_bins):
        where = np.flatnonzero(bins == b)
        rank[where] = np.arange(where.size)
    below = np.flatnonzero(rank < cap - 1)  # everything strictly under the cap is kept
    at_cap = np.flatnonzero(rank == cap - 1)[: n - below.size]
    return np.sort(np.concatenate([below, at_cap])), cap


@register_builder("rkhs")
class RKHSBuilder:
    """Shards of exactly ``shard_size`` rows per split, one seed per shard."""

    def plan(self, cfg: dict[str, Any], ctx: BuildContext) -> list[ShardSpec]:
        validate_generator(cfg)
        size = int(cfg.get("shard_size", 50_000))
        specs = []
        for s_index, split in enumerate(("train", "val", "test")):
            total = int((cfg["splits"] or {}).get(split, 0))
            for i in range(math.ceil(total / size)):
                n = min(size, total - i * size)
                specs.append(ShardSpec(split, i, seed=int(cfg["seed"]) * 1_000_003 + s_index * 100_003 + i, n=n))
        return specs

    def build_shard(self, cfg: dict[str, Any], spec: ShardSpec, ctx: BuildContext) -> ShardData:
        g = validate_generator(cfg)
        L, d_max, d_u = cfg["schema"]["L"], cfg["schema"]["d_x"], cfg["schema"]["d_u"]
        n = int(spec.n or 0)
        rng = np.random.default_rng(spec.seed)
        n_bins = int(g["n_bins"])
        edges = np.linspace(g["tv_min"], g["tv_max"], n_bins + 1)
        want = int(math.ceil(float(g["oversample"]) * n))
        chunks: list[dict[str, np.ndarray]] = []
        kept = attempts = diverged = rejected_tv = 0
        while kept < want and attempts < g["max_attempts_factor"] * max(n, 1):
            rate = kept / attempts if attempts else 1.0
            b = int(min(g["batch"], max(256, math.ceil(1.2 * (want - kept) / max(rate, 0.05)))))
            sim = simulate_batch(rng, g, b, L, d_max, d_u)
            attempts += b
            diverged += int((~sim["valid"]).sum())
            keep, tv = tv_selection(np.where(sim["valid"][:, None, None], sim["x"], 0.0), g)
            keep &= sim["valid"]
            rejected_tv += int((sim["valid"] & ~keep).sum())
            idx = np.flatnonzero(keep)
            sel = {k: v[idx] for k, v in sim.items() if k != "valid"}
            sel["tv"] = tv[idx]
            sel["bin"] = np.clip(np.searchsorted(edges, sel["tv"], side="right") - 1, 0, n_bins - 1)
            kept += idx.size
            chunks.append(sel)
        pool = {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]} if chunks else {}
        if not pool or len(pool["tv"]) < n:
            raise DataError(
                f"datasets/{cfg['id']}/config.yaml: only {len(pool.get('tv', []))} of {n} trajectories passed the "
                f"selection after {attempts} candidates; widen generator.tv_min/tv_max/tv_delta or the norms"
            )
        chosen, cap = balance_bins(pool["bin"], n_bins, n)
        return self._rows(
            cfg,
            g,
            pool,
            chosen,
            spec,
            counts={
                "candidates": attempts,
                "diverged": diverged,
                "rejected_tv": rejected_tv,
                "rebalance_dropped": int(len(pool["tv"]) - n),
            },
        )

    def _rows(
        self,
        cfg: dict[str, Any],
        g: dict[str, Any],
        pool: dict[str, np.ndarray],
        chosen: np.ndarray,
        spec: ShardSpec,
        counts: dict[str, int],
    ) -> ShardData:
        d_max, d_u = cfg["schema"]["d_x"], cfg["schema"]["d_u"]
        ctrl = g["actions"] is not None
        m = len(chosen)
        params: list[str] = [""] * m
        f_support: list[np.ndarray] = [np.empty(0, np.float32)] * m
        f_alpha: list[np.ndarray] = [np.empty(0, np.float32)] * m
        dims = pool["d"][chosen]
        ell = pool["ell"][chosen].tolist()
        tv = pool["tv"][chosen].tolist()
        head = (
            f'{{"kind":"rkhs","kernel":"rbf","sigma2":{float(g["sigma2"])!r},"n_support":{int(g["n_support"])},'
            f'"dt":{float(g["dt"])!r},'
        )
        for d in np.unique(dims):  # one vectorized slice per state dimension, then cheap row views
            rows = np.flatnonzero(dims == d)
            cols = list(range(d)) + (list(range(d_max, d_max + d_u)) if ctrl else [])
            sup = pool["support"][chosen[rows]][:, :, cols].reshape(rows.size, -1)
            alp = pool["alpha"][chosen[rows]][:, :d].reshape(rows.size, -1)
            norms = pool["norm"][chosen[rows]][:, :d].tolist()
            for r, row in enumerate(rows.tolist()):
                f_support[row], f_alpha[row] = sup[r], alp[r]
                # the same text json.dumps gives, without its per-call overhead (50,000 rows a shard)
                params[row] = (
                    f'{head}"d_in":{len(cols)},"d_x":{int(d)},"lengthscale":{ell[row]!r},'
                    f'"norm":[{",".join(map(repr, norms[r]))}],"tv":{tv[row]!r}}}'
                )
        x = pool["x"][chosen]
        return ShardData(
            x=x,
            u=pool["u"][chosen],
            dt=np.full(len(chosen), g["dt"], np.float32),
            params=params,
            columns={"d_x": pool["d"][chosen].astype(np.int8), "f_support": f_support, "f_alpha": f_alpha},
            counts=counts,
        )
