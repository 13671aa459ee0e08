"""Builder ``rkhs-mech``: RKHS fields with the structure of mechanical systems, driven by inputs.

Why a third RKHS corpus: ``rkhs-pretrain`` and ``rkhs-control`` hold first-order fields
``x' = f(x, u)`` that slow into attractors and in which an input acts only through a smooth kernel
term, so a model pretrained on them can ignore its inputs at no cost. Every evaluation system is
second order (a position's rate is a state), oscillates or falls away from an unstable
equilibrium, responds to its input directly, is sampled at 0.01–0.05 s, is measured with noise and
quantization, and is often recorded under feedback. This corpus has all of that, and keeps the
paper's recipe for the unknown part: RBF-kernel RKHS functions with rescaled norms, one trajectory
per sampled field, total-variation (TV) selection and TV-bin balancing, and the stored function so
the oracle is exact. The dynamics are in `dynfm.systems.mech`.

Per candidate trajectory (all vectorized over a batch; one simulation per ``(k, d_u)`` group):

1. ``k ∈ generator.k`` coordinates (``d_x = 2k``) and ``d_u ∈ generator.d_u`` inputs;
2. structure: per mode a frequency ``ω_i = r_i ω`` (``ω`` and ``r_i`` log-uniform) and a kind —
   stable (stiffness ``+ω_i²``), unstable (``−ω_i²``) or free (0) — with damping ratio ``ζ_i``;
   for ``k = 2`` the modes are mixed by a random rotation (coupled coordinates); a share of the
   trajectories is a van der Pol limit cycle instead of damped; the input gain ``B`` has columns
   of length ``b · ω²`` in random directions, so an input of order 1 moves the state as much as
   the stiffness does;
3. the RKHS term: ``n_support`` support points uniform on the kernel space ``(q, q̇/ω, u)``,
   ``α ~ N(0, σ_α²)``, each component rescaled to the RKHS norm ``norm · ω²``;
4. inputs: a step signal, pink noise, or feedback ``u = −K_p (q − r) − K_d q̇ + noise`` from the
   clean state with ``K_p, K_d`` along the pseudo-inverse of ``B`` and a step reference ``r``;
   all saturated at ``±u_max``;
5. ``dt`` log-uniform, ``substeps`` semi-implicit Euler steps per sample, initial state of
   amplitude ``a₀`` (log-uniform): ``q₀ = a₀ U[−1, 1]``, ``q̇₀ = ω a₀ U[−1, 1]``;
6. divergence guard on the scale-free state ``(q, q̇/ω)``: a trajectory that leaves
   ``|·| ≤ x_guard`` (or is not finite) is dropped and counted (``diverged``), never written;
7. TV selection and balancing as in ``rkhs-pretrain`` — on the scale-free clean state, so fast and
   slow systems are judged alike — with ``n_bins`` bins (``tv_bins: log`` for geometric bins);
8. measurement noise (relative to each channel's std) and quantization of positions (relative to
   the channel's range) on a share of the kept rows; the clean states are kept (``x_clean``);
9. the state order: the evaluation sets' orders (``blocked`` ``[q, q̇]`` as the Furuta data,
   ``interleaved`` ``[q_1, q̇_1, q_2, q̇_2]`` as the cart-poles) or a random permutation per row.

Every shard holds exactly ``n`` rows and depends only on its seed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from dynfm.data.builders import BuildContext, ShardData, ShardSpec, as_range, register_builder
from dynfm.data.builders.cartpole_sim import plan_generated
from dynfm.data.builders.rkhs import balance_bins, total_variation
from dynfm.data.trajectory import DataError
from dynfm.systems.mech import MechField, rkhs_norms
from dynfm.systems.noise import pink_noise

ORDER_KINDS = ("blocked", "interleaved", "random")
MODE_KINDS = ("stable", "unstable", "free")
INPUT_KINDS = ("step", "pink", "feedback")
INPUT_NONE = 3  # input-kind code of a row without inputs (d_u = 0)
INPUT_NAMES = (*INPUT_KINDS, "none")


# ---------------------------------------------------------------------------------------- config
class _Checker:
    """Typed reads of the generator section; every error names the file and the field."""

    def __init__(self, where: str, section: dict[str, Any], prefix: str = "generator") -> None:
        self.where, self.g, self.prefix = where, section, prefix

    def fail(self, field: str, msg: str) -> DataError:
        return DataError(f"{self.where}: {self.prefix}.{field} {msg}")

    def sub(self, field: str) -> _Checker:
        v = self.g.get(field)
        if not isinstance(v, dict):
            raise self.fail(field, f"must be a mapping, got {v!r}")
        return _Checker(self.where, v, f"{self.prefix}.{field}")

    def get(self, field: str) -> Any:
        if field not in self.g:
            raise DataError(f"{self.where}: {self.prefix} lacks field {field!r}")
        return self.g[field]

    def number(self, field: str, *, lo: float | None = None, lo_open: bool = False, hi: float | None = None) -> float:
        v = self.get(field)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise self.fail(field, f"must be a finite number, got {v!r}")
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise self.fail(field, f"must be {'>' if lo_open else '>='} {lo}, got {v}")
        if hi is not None and v > hi:
            raise self.fail(field, f"must be <= {hi}, got {v}")
        return float(v)

    def integer(self, field: str, lo: int) -> int:
        v = self.get(field)
        if not isinstance(v, int) or isinstance(v, bool) or v < lo:
            raise self.fail(field, f"must be an integer >= {lo}, got {v!r}")
        return int(v)

    def range(self, field: str, *, lo: float | None = None, lo_open: bool = False) -> tuple[float, float]:
        v = self.get(field)
        if isinstance(v, (list, tuple)) and len(v) != 2:
            raise self.fail(field, f"must be a number or [low, high]; got the empty or malformed range {v!r}")
        a, b = as_range(v, field, self.where) if self.prefix == "generator" else _sub_range(v, self, field)
        if not (math.isfinite(a) and math.isfinite(b)):
            raise self.fail(field, f"must be finite, got {v!r}")
        if lo is not None and (a <= lo if lo_open else a < lo):
            raise self.fail(field, f"must lie {'above' if lo_open else 'at or above'} {lo}, got {v!r}")
        return a, b

    def int_range(self, field: str, lo: int) -> tuple[int, int]:
        v = self.get(field)
        ints = isinstance(v, (list, tuple)) and all(isinstance(x, int) and not isinstance(x, bool) for x in v)
        ok = ints and len(v) == 2
        if not ok:
            raise self.fail(field, f"must be [low, high] of integers, got {v!r}")
        if v[0] > v[1]:
            raise self.fail(field, f"range {list(v)} is inverted (low > high)")
        if v[0] < lo:
            raise self.fail(field, f"must be >= {lo}, got {list(v)}")
        return int(v[0]), int(v[1])

    def choices(self, field: str, allowed: Sequence[int]) -> list[int]:
        v = self.get(field)
        vals = v if isinstance(v, list) else [v]
        if not vals or any(not isinstance(x, int) or isinstance(x, bool) or x not in allowed for x in vals):
            raise self.fail(field, f"must be a non-empty list of values in {list(allowed)}, got {v!r}")
        if len(set(vals)) != len(vals):
            raise self.fail(field, f"lists a value twice: {v!r}")
        return [int(x) for x in vals]

    def weights(self, field: str, names: Sequence[str], n: int | None = None) -> np.ndarray:
        """Non-negative weights, by name (a mapping over ``names``) or by position (a list of ``n``)."""
        v = self.get(field)
        if isinstance(v, dict):
            unknown = sorted(set(v) - set(names))
            if unknown:
                raise self.fail(field, f"has unknown kind(s) {unknown}; known: {list(names)}")
            vals = [v.get(name, 0) for name in names]
        elif isinstance(v, list) and n is not None:
            if len(v) != n:
                raise self.fail(field, f"must have {n} entries (one per choice), got {len(v)}")
            vals = v
        else:
            raise self.fail(field, f"must be a mapping of {list(names)} to weights, got {v!r}")
        if any(not isinstance(x, (int, float)) or isinstance(x, bool) or not math.isfinite(x) or x < 0 for x in vals):
            raise self.fail(field, f"weights must be finite numbers >= 0, got {v!r}")
        w = np.asarray(vals, dtype=np.float64)
        if w.sum() <= 0:
            raise self.fail(field, f"weights must not all be zero (an empty choice), got {v!r}")
        return w / w.sum()

    def prob(self, field: str) -> float:
        return self.number(field, lo=0.0, hi=1.0)


def _sub_range(v: Any, c: _Checker, field: str) -> tuple[float, float]:
    """`as_range` for a nested section: the error names the full dotted field."""
    try:
        return as_range(v, field, c.where)
    except DataError as exc:
        raise DataError(str(exc).replace(f"generator.{field}", f"{c.prefix}.{field}")) from None


def validate_generator(cfg: dict[str, Any]) -> dict[str, Any]:
    """Check the generator section of an ``rkhs-mech`` config; returns it parsed (ranges as tuples)."""
    where = f"datasets/{cfg.get('id', '?')}/config.yaml"
    raw = cfg.get("generator")
    if not isinstance(raw, dict):
        raise DataError(f"{where}: missing 'generator' section")
    c = _Checker(where, raw)
    g: dict[str, Any] = {}
    g["k"] = c.choices("k", (1, 2))
    g["k_weights"] = c.weights("k_weights", [str(k) for k in g["k"]], len(g["k"]))
    g["d_u"] = c.choices("d_u", (0, 1, 2))
    g["d_u_weights"] = c.weights("d_u_weights", [str(d) for d in g["d_u"]], len(g["d_u"]))
    g["order_weights"] = c.weights("order", ORDER_KINDS)
    g["dt"] = c.range("dt", lo=0.0, lo_open=True)
    g["substeps"] = c.integer("substeps", 1)
    g["omega"] = c.range("omega", lo=0.0, lo_open=True)
    g["mode_ratio"] = c.range("mode_ratio", lo=0.0, lo_open=True)
    g["mode_weights"] = c.weights("modes", MODE_KINDS)
    g["zeta"] = c.range("zeta", lo=0.0)
    lc = c.sub("limit_cycle")
    g["lc_p"] = lc.prob("p")
    g["lc_mu"] = lc.range("mu", lo=0.0, lo_open=True)
    g["lc_amplitude"] = lc.range("amplitude", lo=0.0, lo_open=True)
    g["input_gain"] = c.range("input_gain", lo=0.0)
    g["x0_amplitude"] = c.range("x0_amplitude", lo=0.0, lo_open=True)
    rk = c.sub("rkhs")
    g["n_support"] = rk.integer("n_support", 1)
    g["lengthscale"] = rk.range("lengthscale", lo=0.0, lo_open=True)
    g["sigma2"] = rk.number("sigma2", lo=0.0, lo_open=True)
    g["sigma_alpha"] = rk.number("sigma_alpha", lo=0.0, lo_open=True)
    g["norm"] = rk.range("norm", lo=0.0)
    g["z_range"] = rk.range("z_range")
    if g["z_range"][0] == g["z_range"][1]:
        raise rk.fail("z_range", f"must be a range of positive width, got {rk.get('z_range')!r}")
    inp = c.sub("inputs")
    g["u_max"] = inp.number("u_max", lo=0.0, lo_open=True)
    g["input_weights"] = inp.weights("kinds", INPUT_KINDS)
    g["step_switches"] = inp.int_range("step_switches", 0)
    g["pink_std"] = inp.range("pink_std", lo=0.0)
    g["fb_kp"] = inp.range("feedback_kp", lo=0.0)
    g["fb_kd"] = inp.range("feedback_kd", lo=0.0)
    g["fb_noise"] = inp.range("feedback_noise", lo=0.0)
    g["ref_switches"] = inp.int_range("reference_switches", 0)
    nz = c.sub("noise")
    g["noise_p"] = nz.prob("p")
    g["noise_std"] = nz.range("std", lo=0.0)
    g["quant_p"] = nz.prob("p_quant")
    g["quant_step"] = nz.range("quant", lo=0.0)
    g["x_guard"] = c.number("x_guard", lo=0.0, lo_open=True)
    g["context"] = c.integer("context", 1)
    g["tv_min"] = c.number("tv_min", lo=0.0)
    g["tv_max"] = c.number("tv_max", lo=0.0)
    if g["tv_min"] >= g["tv_max"]:
        raise c.fail("tv_min", f"({g['tv_min']}) must be < generator.tv_max ({g['tv_max']}): the TV range is empty")
    g["tv_delta"] = c.number("tv_delta", lo=0.0)
    g["n_bins"] = c.integer("n_bins", 1)
    g["tv_bins"] = raw.get("tv_bins", "linear")
    if g["tv_bins"] not in ("linear", "log"):
        raise c.fail("tv_bins", f"must be 'linear' or 'log', got {g['tv_bins']!r}")
    if g["tv_bins"] == "log" and g["tv_min"] <= 0:
        raise c.fail("tv_min", "must be > 0 for log-spaced TV bins (generator.tv_bins: log)")
    g["batch"] = int(raw.get("batch", 8192))
    g["oversample"] = float(raw.get("oversample", 2.0))
    g["max_attempts_factor"] = int(raw.get("max_attempts_factor", 50))
    if g["batch"] < 1 or g["oversample"] < 1.0 or g["max_attempts_factor"] < 1:
        raise c.fail("batch", "batch, max_attempts_factor must be >= 1 and oversample >= 1.0")

    schema = cfg.get("schema") or {}
    L, d_x, d_u = schema.get("L"), schema.get("d_x"), schema.get("d_u")
    if not isinstance(L, int) or L < 3:
        raise DataError(f"{where}: schema.L must be an integer >= 3, got {L!r}")
    if not 1 <= g["context"] < L:
        raise c.fail("context", f"must be in [1, L-1 = {L - 1}], got {g['context']}")
    if not isinstance(d_x, int) or d_x < 2 * max(g["k"]):
        raise DataError(f"{where}: schema.d_x ({d_x!r}) must hold 2 * max(generator.k) = {2 * max(g['k'])} states")
    if not isinstance(d_u, int) or d_u < max(max(g["d_u"]), 1):
        raise DataError(f"{where}: schema.d_u ({d_u!r}) must hold max(generator.d_u) = {max(g['d_u'])} inputs")
    return g


# ---------------------------------------------------------------------------------------- sampling
def _log_uniform(rng: np.random.Generator, r: tuple[float, float], size: Any) -> np.ndarray:
    lo, hi = r
    return np.full(size, lo) if lo == hi else np.exp(rng.uniform(math.log(lo), math.log(hi), size=size))


def _uniform(rng: np.random.Generator, r: tuple[float, float], size: Any) -> np.ndarray:
    lo, hi = r
    return np.full(size, lo) if lo == hi else rng.uniform(lo, hi, size=size)


def step_signals(
    rng: np.random.Generator, b: int, L: int, dims: int, switches: tuple[int, int], level: np.ndarray
) -> np.ndarray:
    """``[b, L, dims]`` piecewise-constant signals: a number of switches in ``switches`` at uniform
    times, levels uniform in ``[−level, level]`` (``level [b]``); vectorized, no per-row loop."""
    lo, hi = switches
    width = max(hi, 1)
    n_sw = rng.integers(lo, hi + 1, size=b)
    cuts = rng.integers(1, L, size=(b, width))
    cuts[np.arange(width)[None, :] >= n_sw[:, None]] = L  # unused switches fall after the end
    count = np.zeros((b, L + 1), np.int64)
    rows = np.arange(b)
    for j in range(width):  # each row once per column: a plain fancy add is exact
        count[rows, cuts[:, j]] += 1
    seg = np.cumsum(count[:, :L], axis=1)  # switches so far at each step
    levels = rng.uniform(-1.0, 1.0, size=(b, width + 1, dims)) * level[:, None, None]
    return levels[rows[:, None], seg]


def _rotation(theta: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # [b, 2, 2]


def simulate_group(
    rng: np.random.Generator, g: dict[str, Any], b: int, k: int, d_u: int, L: int
) -> dict[str, np.ndarray]:
    """Steps 2–6 for ``b`` candidates with ``k`` coordinates and ``d_u`` inputs.

    Returns canonical clean states ``x [b, L, 2k]`` (physical units), inputs ``u [b, L, d_u]``, the
    drawn parameters and a ``valid`` mask (the divergence guard). The draw order is fixed, so a
    seed always gives the same candidates.
    """
    f32 = np.float32
    dt = _log_uniform(rng, g["dt"], b).astype(f32)
    omega = _log_uniform(rng, g["omega"], b).astype(f32)
    ratio = _log_uniform(rng, g["mode_ratio"], (b, k))
    mode = rng.choice(len(MODE_KINDS), size=(b, k), p=g["mode_weights"])
    sign = np.array([1.0, -1.0, 0.0])[mode]
    w_mode = ratio * omega[:, None]
    zeta = _uniform(rng, g["zeta"], (b, k))
    lc = rng.random(b) < g["lc_p"]
    mu = _uniform(rng, g["lc_mu"], b)
    amp = _uniform(rng, g["lc_amplitude"], b)
    lam = sign * w_mode**2
    damp = np.where(lc[:, None], 0.0, 2.0 * zeta * w_mode)
    if k == 2:
        R = _rotation(rng.uniform(-np.pi / 2, np.pi / 2, size=b))
        K = np.einsum("bij,bj,bkj->bik", R, lam, R)
        C = np.einsum("bij,bj,bkj->bik", R, damp, R)
    else:
        K, C = lam[:, :, None], damp[:, :, None]
    C = C - np.where(lc, mu * omega, 0.0)[:, None, None] * np.eye(k)  # negative linear damping ...
    c2 = np.where(lc, mu * omega / amp**2, 0.0)[:, None] * np.ones(k)  # ... bounded by a quadratic one
    # input gain: columns of length b·ω² in random directions (a second input at 45-135° to the first)
    gain_len = _uniform(rng, g["input_gain"], (b, max(d_u, 1)))[:, :d_u] * (omega.astype(np.float64) ** 2)[:, None]
    phi = rng.uniform(-np.pi, np.pi, size=b)
    phi2 = phi + rng.uniform(np.pi / 4, 3 * np.pi / 4, size=b) * rng.choice([-1.0, 1.0], size=b)
    dirs = []
    for m, ph in enumerate((phi, phi2)[:d_u]):
        dirs.append(np.stack([np.cos(ph), np.sin(ph)], -1)[:, :k] if k == 2 else np.sign(np.cos(ph))[:, None])
        dirs[-1] = dirs[-1] * gain_len[:, m : m + 1]
    G = np.stack(dirs, -1) if d_u else np.zeros((b, k, 0))
    # RKHS term on (q, q̇/ω, u), norms rescaled to norm·ω²
    n, d_in = g["n_support"], 2 * k + d_u
    zlo, zhi = g["z_range"]
    support = rng.uniform(zlo, zhi, size=(b, n, d_in)).astype(f32)
    support[:, :, 2 * k :] *= f32(g["u_max"] / max(abs(zlo), abs(zhi)))  # the u coordinates span ±u_max
    ell = _uniform(rng, g["lengthscale"], b).astype(f32)
    alpha = (rng.standard_normal((b, k, n)) * g["sigma_alpha"]).astype(f32)
    norm_rel = _uniform(rng, g["norm"], (b, k)).astype(f32)
    norm = rkhs_norms(support, alpha, ell, float(g["sigma2"]))
    alpha *= (norm_rel * omega[:, None] ** 2 / np.where(norm > 0, norm, 1.0))[:, :, None]
    # initial state and inputs
    a0 = _log_uniform(rng, g["x0_amplitude"], b)
    q0 = rng.uniform(-1.0, 1.0, size=(b, k)) * a0[:, None]
    v0 = rng.uniform(-1.0, 1.0, size=(b, k)) * (a0 * omega)[:, None]
    # rows are exchangeable, so the kinds come sorted: the feedback rows are one contiguous block
    kind = np.sort(rng.choice(len(INPUT_KINDS), size=b, p=g["input_weights"])) if d_u else np.full(b, INPUT_NONE)
    u_max = float(g["u_max"])
    u_open = np.zeros((b, L, d_u))
    pink_std = _uniform(rng, g["pink_std"], b)
    fb_noise = _uniform(rng, g["fb_noise"], b)
    kp = _uniform(rng, g["fb_kp"], b)
    kd = _uniform(rng, g["fb_kd"], b)
    if d_u:
        steps = step_signals(rng, b, L, d_u, g["step_switches"], np.full(b, u_max))
        pink = pink_noise(rng, b * d_u, L).reshape(b, d_u, L).transpose(0, 2, 1)
        std = np.where(kind == 1, pink_std, fb_noise)
        u_open = np.where((kind == 0)[:, None, None], steps, pink * std[:, None, None])
        ref = step_signals(rng, b, L, k, g["ref_switches"], a0)
        Gp = np.linalg.pinv(G)  # [b, d_u, k]
        Kp = (kp * omega**2)[:, None, None] * Gp
        Kd = (kd * omega)[:, None, None] * Gp
    field = MechField(
        k=k,
        d_u=d_u,
        dt=dt,
        substeps=g["substeps"],
        omega=omega,
        stiffness=K.astype(f32),
        damping=C.astype(f32),
        damping_q2=c2.astype(f32),
        input_gain=G.astype(f32),
        support=support,
        alpha=alpha,
        lengthscale=ell,
        sigma2=float(g["sigma2"]),
        dtype=f32,
    )
    # time-major buffers: each step writes contiguous [b] rows
    xt = np.empty((L, 2 * k, b), f32)
    ut = np.ascontiguousarray(np.clip(u_open, -u_max, u_max).transpose(1, 2, 0).astype(f32))  # [L, d_u, b]
    q = [np.ascontiguousarray(q0[:, i], dtype=f32) for i in range(k)]
    v = [np.ascontiguousarray(v0[:, i], dtype=f32) for i in range(k)]
    f0 = int(np.searchsorted(kind, 2))  # feedback rows are kind[f0:]
    has_fb = bool(d_u) and f0 < b
    if has_fb:
        ref_t = np.ascontiguousarray(ref[f0:].transpose(1, 2, 0).astype(f32))  # [L, k, n_fb]
        kp_l = [[np.ascontiguousarray(Kp[f0:, m, j], dtype=f32) for j in range(k)] for m in range(d_u)]
        kd_l = [[np.ascontiguousarray(Kd[f0:, m, j], dtype=f32) for j in range(k)] for m in range(d_u)]
        noise_fb = ut[:, :, f0:].copy()
    cap = f32(4.0 * g["x_guard"])
    vcap = cap * omega
    with np.errstate(over="ignore", invalid="ignore"):
        for t in range(L):
            for i in range(k):
                xt[t, i] = q[i]
                xt[t, k + i] = v[i]
            if has_fb:  # u = -Kp (q - r) - Kd q̇ + noise, from the clean state, saturated
                e = [q[j][f0:] - ref_t[t, j] for j in range(k)]
                vf = [v[j][f0:] for j in range(k)]
                for m in range(d_u):
                    um = noise_fb[t, m].copy()
                    for j in range(k):
                        um -= kp_l[m][j] * e[j]
                        um -= kd_l[m][j] * vf[j]
                    np.clip(um, -u_max, u_max, out=ut[t, m, f0:])
            if t == L - 1:
                break
            q, v = field.advance(q, v, [ut[t, m] for m in range(d_u)])
            # a diverging row stays finite (it is dropped below) so no overflow spreads
            q = [np.clip(qi, -cap, cap) for qi in q]
            v = [np.clip(vi, -vcap, vcap) for vi in v]
    x = np.ascontiguousarray(xt.transpose(2, 0, 1))  # [b, L, 2k]
    z = x.copy()
    z[:, :, k:] /= omega[:, None, None]  # the scale-free state (q, q̇/ω)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(z).all(axis=(1, 2)) & (np.abs(z).max(axis=(1, 2)) <= g["x_guard"])
    return {
        "x": x,
        "z": z,
        "u": np.ascontiguousarray(ut.transpose(2, 0, 1)),
        "valid": valid,
        "dt": dt,
        "omega": omega,
        "K": K.astype(f32),
        "C": C.astype(f32),
        "c2": c2.astype(f32),
        "G": G.astype(f32),
        "support": support,
        "alpha": alpha,
        "ell": ell,
        "norm_rel": norm_rel,
        "mode": mode,
        "w_mode": w_mode.astype(f32),
        "zeta": np.where(lc[:, None], 0.0, zeta).astype(f32),
        "lc": lc,
        "kind": kind,
        "a0": a0.astype(f32),
        "kp": np.asarray(Kp, f32) if d_u else np.zeros((b, 0, k), f32),
        "kd": np.asarray(Kd, f32) if d_u else np.zeros((b, 0, k), f32),
    }


def tv_selection(z: np.ndarray, g: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """The keep mask and each trajectory's TV (of the scale-free state ``z [b, L, 2k]``)."""
    c = int(g["context"])
    tv = total_variation(z)
    delta = np.abs(total_variation(z[:, :c]) - total_variation(z[:, c:]))
    keep = (tv >= g["tv_min"]) & (tv <= g["tv_max"]) & (delta <= g["tv_delta"])
    return keep, tv


def measure(rng: np.random.Generator, g: dict[str, Any], x: np.ndarray, k: int) -> dict[str, np.ndarray]:
    """Step 8: noisy, quantized stored states from clean ones ``x [b, L, 2k]`` (canonical order).

    Noise std per channel = ``noise_rel`` × the channel's std over the trajectory; quantization
    step of a position = ``quant_rel`` × its range (rates are not quantized: real rigs estimate
    them). A level is zero where it is not applied, and then the stored state is the clean one.
    """
    b = x.shape[0]
    noise_rel = np.where(rng.random(b) < g["noise_p"], _log_or_uniform(rng, g["noise_std"], b), 0.0).astype(np.float32)
    quant_rel = np.where(rng.random(b) < g["quant_p"], _log_or_uniform(rng, g["quant_step"], b), 0.0).astype(np.float32)
    sigma = np.zeros((b, x.shape[2]), np.float32)
    step = np.zeros((b, x.shape[2]), np.float32)
    noisy = x.copy()
    nz = np.flatnonzero(noise_rel > 0)
    if nz.size:
        sigma[nz] = noise_rel[nz, None] * x[nz].std(axis=1)
        noisy[nz] += sigma[nz, None, :] * rng.standard_normal((nz.size, *x.shape[1:]), dtype=np.float32)
    qz = np.flatnonzero(quant_rel > 0)
    if qz.size:
        pos = x[qz, :, :k]
        step[qz, :k] = quant_rel[qz, None] * (pos.max(axis=1) - pos.min(axis=1))
        dq = np.where(step[qz, :k] > 0, step[qz, :k], 1.0)[:, None, :]
        rounded = np.round(noisy[qz, :, :k] / dq) * dq
        noisy[qz, :, :k] = np.where(step[qz, None, :k] > 0, rounded, noisy[qz, :, :k])
    return {"x_meas": noisy, "noise_rel": noise_rel, "quant_rel": quant_rel, "noise_std": sigma, "quant_step": step}


def _log_or_uniform(rng: np.random.Generator, r: tuple[float, float], b: int) -> np.ndarray:
    """Noise levels span decades: log-uniform when the range is positive, uniform from 0 otherwise."""
    return _log_uniform(rng, r, b) if r[0] > 0 else _uniform(rng, r, b)


def state_orders(rng: np.random.Generator, g: dict[str, Any], b: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Step 9: per row the order kind and ``order [b, 2k]`` (stored column j = canonical order[j])."""
    kinds = rng.choice(len(ORDER_KINDS), size=b, p=g["order_weights"])
    rand = np.argsort(rng.random((b, 2 * k)), axis=1)
    blocked = np.arange(2 * k)
    inter = np.array([0, 1]) if k == 1 else np.array([0, 2, 1, 3])
    order = np.where((kinds == 0)[:, None], blocked, np.where((kinds == 1)[:, None], inter, rand))
    return kinds, order


def simulate_batch(rng: np.random.Generator, g: dict[str, Any], b: int, L: int, d_max: int, du_max: int) -> dict:
    """Steps 1–9 for ``b`` candidates; returns the TV-selected rows, padded and stored-order, and counters."""
    ks = np.asarray(g["k"])[rng.choice(len(g["k"]), size=b, p=g["k_weights"])]
    dus = np.asarray(g["d_u"])[rng.choice(len(g["d_u"]), size=b, p=g["d_u_weights"])]
    out: list[dict[str, np.ndarray]] = []
    diverged = rejected = 0
    for k in (1, 2):
        for d_u in (0, 1, 2):
            nb = int(((ks == k) & (dus == d_u)).sum())
            if nb == 0:
                continue
            sim = simulate_group(rng, g, nb, k, d_u, L)
            keep, tv = tv_selection(np.where(sim["valid"][:, None, None], sim["z"], 0.0), g)
            keep &= sim["valid"]
            diverged += int((~sim["valid"]).sum())
            rejected += int((sim["valid"] & ~keep).sum())
            idx = np.flatnonzero(keep)
            meas = measure(rng, g, sim["x"][idx], k)  # only kept rows are measured and reordered
            okind, order = state_orders(rng, g, idx.size, k)
            out.append(_pad_rows(sim, meas, okind, order, tv, idx, k, d_u, L, d_max, du_max, g["n_support"]))
    pool = {key: np.concatenate([o[key] for o in out]) for key in out[0]} if out else {}
    return {"pool": pool, "diverged": diverged, "rejected_tv": rejected}


def permute_columns(a: np.ndarray, order: np.ndarray) -> np.ndarray:
    """``out[i, ..., j] = a[i, ..., order[i, j]]``: one slice per distinct order (at most (2k)!)."""
    out = np.empty_like(a)
    d = order.shape[1]
    codes = order.astype(np.int64) @ (d ** np.arange(d))
    for code in np.unique(codes):
        sel = np.flatnonzero(codes == code)
        out[sel] = a[sel][..., order[sel[0]]]
    return out


def _pad_rows(
    sim: dict, meas: dict, okind: np.ndarray, order: np.ndarray, tv: np.ndarray, idx: np.ndarray,
    k: int, d_u: int, L: int, d_max: int, du_max: int, n: int,
) -> dict[str, np.ndarray]:
    """The selected rows of one group in a common padded layout (so groups concatenate)."""
    m, dx = idx.size, 2 * k
    o = order
    x = np.zeros((m, L, d_max), np.float32)
    xc = np.zeros((m, L, d_max), np.float32)
    x[:, :, :dx] = meas["x_meas"]  # canonical order here; the chosen rows are reordered in _rows
    xc[:, :, :dx] = sim["x"][idx]
    u = np.zeros((m, L, du_max), np.float32)
    u[:, :, :d_u] = sim["u"][idx]

    def pad(a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        z = np.zeros((m, *shape), np.float32)
        z[(slice(None), *(slice(0, s) for s in a.shape[1:]))] = a[idx]
        return z

    ns = np.zeros((m, d_max), np.float32)
    qs = np.zeros((m, d_max), np.float32)
    ns[:, :dx] = meas["noise_std"]
    qs[:, :dx] = meas["quant_step"]
    op = np.tile(np.arange(d_max, dtype=np.int8), (m, 1))  # padded columns stay in place
    op[:, :dx] = o
    return {
        "x": x, "x_clean": xc, "u": u, "noise_std": ns, "quant_step": qs, "order": op,
        "order_kind": okind.astype(np.int8), "tv": tv[idx].astype(np.float32),
        "k": np.full(m, k, np.int8), "d_u": np.full(m, d_u, np.int8),
        "dt": sim["dt"][idx], "omega": sim["omega"][idx], "ell": sim["ell"][idx],
        "K": pad(sim["K"], (2, 2)), "C": pad(sim["C"], (2, 2)), "c2": pad(sim["c2"], (2,)),
        "G": pad(sim["G"], (2, 2)), "kp": pad(sim["kp"], (2, 2)), "kd": pad(sim["kd"], (2, 2)),
        "support": pad(sim["support"], (n, 6)), "alpha": pad(sim["alpha"], (2, n)),
        "norm_rel": pad(sim["norm_rel"], (2,)), "w_mode": pad(sim["w_mode"], (2,)), "zeta": pad(sim["zeta"], (2,)),
        "mode": pad(sim["mode"].astype(np.float32), (2,)).astype(np.int8),
        "lc": sim["lc"][idx], "kind": sim["kind"][idx].astype(np.int8), "a0": sim["a0"][idx],
        "noise_rel": meas["noise_rel"], "quant_rel": meas["quant_rel"],
    }


# ---------------------------------------------------------------------------------------- rows
_NUMERIC_FIELDS = (  # (JSON key, pool key, shape of the true part given k, d_u); "%d" for integers
    ("dt", "dt", "s"), ("omega", "omega", "s"), ("lengthscale", "ell", "s"),
    ("stiffness", "K", "kk"), ("damping", "C", "kk"), ("damping_q2", "c2", "k"), ("input_gain", "G", "ku"),
    ("norm_rel", "norm_rel", "k"), ("mode_omega", "w_mode", "k"), ("zeta", "zeta", "k"),
    ("x0_amplitude", "a0", "s"), ("feedback_kp", "kp", "uk"), ("feedback_kd", "kd", "uk"),
    ("noise_rel", "noise_rel", "s"), ("quant_rel", "quant_rel", "s"), ("tv", "tv", "s"), ("order", "order", "o"),
)


def _placeholder(kind: str, k: int, d_u: int, spec: str = "%.9g") -> tuple[str, int]:
    """The JSON text of one field with ``%`` placeholders, and how many values it takes."""
    if kind == "s":
        return spec, 1
    rows, cols = {"kk": (k, k), "ku": (k, d_u), "uk": (d_u, k)}.get(kind, (0, 0))
    if kind in ("k", "o"):
        n = k if kind == "k" else 2 * k
        return "[" + ",".join([spec] * n) + "]", n
    return "[" + ",".join("[" + ",".join([spec] * cols) + "]" for _ in range(rows)) + "]", rows * cols


def _values(pool: dict[str, np.ndarray], key: str, kind: str, r: np.ndarray, k: int, d_u: int) -> np.ndarray:
    a = pool[key][r]
    if kind == "s":
        cut = a[:, None]
    elif kind in ("k", "o"):
        cut = a[:, : k if kind == "k" else 2 * k]
    else:
        rows, cols = {"kk": (k, k), "ku": (k, d_u), "uk": (d_u, k)}[kind]
        cut = a[:, :rows, :cols]
    return cut.reshape(r.size, -1).astype(np.float64)


def row_params(pool: dict[str, np.ndarray], g: dict[str, Any], rows: np.ndarray) -> list[str]:
    """The ``params`` JSON of each chosen row: what the simulator needs and what was drawn.

    Matrices are nested lists of the row's true ``k`` and ``d_u``. Floats are written with 9
    significant digits, which round-trip float32 exactly: the simulator reads them back as the
    float32 values the generator used. One ``%`` template per ``(k, d_u, feedback)`` group formats a
    row in a single call (a JSON encoder per row would cost more than simulating it).
    """
    out: list[str] = [""] * rows.size
    ks, dus, fbs = pool["k"][rows], pool["d_u"][rows], pool["kind"][rows] == 2
    head = (
        f'{{"kind":"rkhs-mech","kernel":"rbf","integrator":"semi-implicit-euler","substeps":{int(g["substeps"])},'
        f'"sigma2":{float(g["sigma2"])!r},"n_support":{int(g["n_support"])},'
    )
    names = np.array([f'"{m}"' for m in MODE_KINDS], dtype=object)
    inputs = np.array(INPUT_NAMES, dtype=object)
    orders = np.array(ORDER_KINDS, dtype=object)
    for k in (1, 2):
        for d_u in (0, 1, 2):
            for fb in (False, True):
                sel = np.flatnonzero((ks == k) & (dus == d_u) & (fbs == fb))
                if not sel.size:
                    continue
                r = rows[sel]
                parts, cols = [], []
                for key, pkey, kind in _NUMERIC_FIELDS:
                    if key.startswith("feedback_") and not fb:
                        parts.append(f'"{key}":null')
                        continue
                    text, _ = _placeholder(kind, k, d_u, "%d" if kind == "o" else "%.9g")
                    parts.append(f'"{key}":{text}')
                    cols.append(_values(pool, pkey, kind, r, k, d_u))
                modes = "[" + ",".join(["%s"] * k) + "]"
                template = (
                    head + f'"k":{k},"d_x":{2 * k},"d_u":{d_u},"d_in":{2 * k + d_u},' + ",".join(parts)
                    + f',"modes":{modes},"input":"%s","order_kind":"%s","limit_cycle":%s}}'
                )
                nums = np.concatenate(cols, axis=1).tolist()
                strs = np.concatenate(
                    [
                        names[pool["mode"][r][:, :k]],
                        inputs[pool["kind"][r]][:, None],
                        orders[pool["order_kind"][r]][:, None],
                        np.where(pool["lc"][r], "true", "false").astype(object)[:, None],
                    ],
                    axis=1,
                ).tolist()
                for j, i in enumerate(sel.tolist()):
                    out[i] = template % (*nums[j], *strs[j])
    return out


@register_builder("rkhs-mech")
class RKHSMechBuilder:
    """Shards of exactly ``shard_size`` rows per split, one seed per shard (see the module docstring)."""

    def plan(self, cfg: dict[str, Any], ctx: BuildContext) -> list[ShardSpec]:
        validate_generator(cfg)
        return plan_generated(cfg)

    def build_shard(self, cfg: dict[str, Any], spec: ShardSpec, ctx: BuildContext) -> ShardData:
        g = validate_generator(cfg)
        L, d_max, du_max = cfg["schema"]["L"], cfg["schema"]["d_x"], cfg["schema"]["d_u"]
        n = int(spec.n or 0)
        rng = np.random.default_rng(spec.seed)
        n_bins = int(g["n_bins"])
        space = np.geomspace if g["tv_bins"] == "log" else np.linspace
        edges = space(g["tv_min"], g["tv_max"], n_bins + 1)
        want = int(math.ceil(g["oversample"] * n))
        chunks: list[dict[str, np.ndarray]] = []
        kept = attempts = diverged = rejected_tv = 0
        while kept < want and attempts < g["max_attempts_factor"] * max(n, 1):
            rate = kept / attempts if attempts else 1.0
            b = int(min(g["batch"], max(512, math.ceil(1.2 * (want - kept) / max(rate, 0.05)))))
            res = simulate_batch(rng, g, b, L, d_max, du_max)
            attempts += b
            diverged += res["diverged"]
            rejected_tv += res["rejected_tv"]
            if res["pool"]:
                kept += res["pool"]["tv"].size
                chunks.append(res["pool"])
        pool = {key: np.concatenate([c[key] for c in chunks]) for key in chunks[0]} if chunks else {}
        have = len(pool.get("tv", []))
        if have < n:
            raise DataError(
                f"datasets/{cfg['id']}/config.yaml: only {have} of {n} trajectories passed the selection after "
                f"{attempts} candidates ({diverged} diverged); widen generator.tv_min/tv_max/tv_delta or x_guard"
            )
        bins = np.clip(np.searchsorted(edges, pool["tv"], side="right") - 1, 0, n_bins - 1)
        chosen, _ = balance_bins(bins, n_bins, n)
        # the pool is grouped by (k, d_u) and input kind: shuffle, so any prefix of a shard is a fair sample
        chosen = chosen[rng.permutation(chosen.size)]
        if ctx.progress is not None:
            ctx.progress(n)
        return self._rows(g, pool, chosen, {
            "candidates": attempts,
            "diverged": diverged,
            "rejected_tv": rejected_tv,
            "rebalance_dropped": int(have - n),
        })

    @staticmethod
    def _rows(g: dict[str, Any], pool: dict[str, np.ndarray], chosen: np.ndarray, counts: dict[str, int]) -> ShardData:
        ks, dus = pool["k"][chosen], pool["d_u"][chosen]
        f_support: list[np.ndarray] = [np.empty(0, np.float32)] * chosen.size
        f_alpha: list[np.ndarray] = [np.empty(0, np.float32)] * chosen.size
        for k in (1, 2):  # one slice per (k, d_u) group, cut to the true sizes, then cheap row views
            for d_u in (0, 1, 2):
                sel = np.flatnonzero((ks == k) & (dus == d_u))
                if sel.size:
                    sup = pool["support"][chosen[sel]][:, :, : 2 * k + d_u].reshape(sel.size, -1)
                    alp = pool["alpha"][chosen[sel]][:, :k].reshape(sel.size, -1)
                    for j, i in enumerate(sel.tolist()):
                        f_support[i], f_alpha[i] = sup[j], alp[j]
        order = pool["order"][chosen]
        x, x_clean, noise_std, quant_step = (
            permute_columns(pool[key][chosen], order) for key in ("x", "x_clean", "noise_std", "quant_step")
        )
        return ShardData(
            x=x,
            u=pool["u"][chosen],
            dt=pool["dt"][chosen].astype(np.float32),
            params=row_params(pool, g, chosen),
            columns={
                "d_x": (2 * ks).astype(np.int8),
                "d_u": dus.astype(np.int8),
                "f_support": f_support,
                "f_alpha": f_alpha,
                "x_clean": x_clean.reshape(chosen.size, -1),
                "noise_std": noise_std,
                "quant_step": quant_step,
            },
            counts=counts,
        )


def input_effect(
    x_clean: np.ndarray, u: np.ndarray, params: Sequence[str], columns: dict[str, Any], c: int = 32, m: int = 32
) -> np.ndarray:
    """Per row: how much the inputs matter, ``MSE(x⁺, x⁻) / var(x)`` over an ``m``-step horizon.

    ``x⁺`` and ``x⁻`` are rolled out with the row's stored simulator from the clean state
    ``x[c−1]`` with the recorded inputs and with the same inputs flipped in sign; the squared gap
    is averaged over the horizon and the row's true dimensions and divided by the per-channel
    variance of the clean trajectory (so the figure is scale-free, like a window-standardized
    metric). 0 for a row without inputs. Works for any simulated corpus (``rkhs-control`` too).
    """
    from dynfm.systems import simulator_from_params

    n = x_clean.shape[0]
    out = np.zeros(n)
    for i in range(n):
        ex = {key: columns[key][i] for key in ("f_support", "f_alpha") if key in columns}
        step = simulator_from_params(params[i], **ex)
        d = int(columns["d_x"][i]) if "d_x" in columns else x_clean.shape[2]
        xi = x_clean[i].astype(np.float64)
        ui = u[i].astype(np.float64)
        if not np.any(ui):
            continue
        s = np.repeat(xi[c - 1 : c], 2, axis=0)
        sign = np.array([[1.0], [-1.0]])
        gap = 0.0
        for t in range(m):
            s = np.asarray(step(s, sign * ui[c - 1 + t][None, :]))
            gap += float(((s[0, :d] - s[1, :d]) ** 2 / np.maximum(xi[:, :d].var(axis=0), 1e-12)).mean())
        out[i] = gap / m
    return out
