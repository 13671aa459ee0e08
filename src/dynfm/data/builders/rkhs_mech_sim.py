"""The vectorized generation of ``rkhs-mech`` candidates: steps 1–9 of `dynfm.data.builders.rkhs_mech`.

`simulate_batch` draws a batch of candidates from a seeded generator, simulates them with
`dynfm.systems.mech.MechField` (one simulation per ``(k, d_u)`` group), applies the divergence
guard and the TV selection, measures and reorders the kept rows and returns them in one padded
layout. The draw order is fixed, so a seed always gives the same rows.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dynfm.data.builders.rkhs import total_variation
from dynfm.data.builders.rkhs_mech_config import INPUT_KINDS, INPUT_NONE, MODE_KINDS, ORDER_KINDS
from dynfm.systems.mech import MechField, rkhs_norms
from dynfm.systems.noise import pink_noise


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

