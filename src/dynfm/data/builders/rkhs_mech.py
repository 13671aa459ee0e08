"""Builder ``rkhs-mech``: RKHS fields with the structure of mechanical systems, driven by inputs.

Why a third RKHS corpus: ``rkhs-pretrain`` and ``rkhs-control`` hold first-order fields
``x' = f(x, u)`` that slow into attractors and in which an input acts only through a smooth kernel
term, so a model pretrained on them can ignore its inputs at no cost. Every evaluation system is
second order (a position's rate is a state), oscillates or falls away from an unstable
equilibrium, responds to its input directly, is sampled at 0.01–0.05 s, is measured with noise and
quantization, and is often recorded under feedback. This corpus has all of that, and keeps the
paper's recipe for the unknown part: RBF-kernel RKHS functions with rescaled norms, one trajectory
per sampled field, total-variation (TV) selection and TV-bin balancing, and the stored function so
the oracle is exact. The dynamics are in `dynfm.systems.mech`;
the generator section is checked in `rkhs_mech_config`, the candidates are drawn and simulated in
`rkhs_mech_sim`, and this module turns them into shards (TV-bin balancing, ``params`` JSON).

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

from dynfm.data.builders import BuildContext, ShardData, ShardSpec, register_builder
from dynfm.data.builders.cartpole_sim import plan_generated
from dynfm.data.builders.rkhs import balance_bins
from dynfm.data.builders.rkhs_mech_config import INPUT_NAMES, MODE_KINDS, ORDER_KINDS, validate_generator
from dynfm.data.builders.rkhs_mech_sim import permute_columns, simulate_batch
from dynfm.data.trajectory import DataError
from dynfm.systems import simulator_from_params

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
