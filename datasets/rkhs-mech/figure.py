"""The card's figure: sample trajectories of ``rkhs-mech`` with their inputs.

Rows are generated with the dataset's own config and builder (one small shard), so the picture
shows the distribution the corpus is drawn from. Each panel is one trajectory: its positions
(solid) and rates (dashed) in canonical order, each scaled by the trajectory's largest value so
channels of different units share an axis, the stored noisy/quantized values as dots where the
row is measured with noise, and its inputs below. Panels are picked to show every kind of
behaviour: stable, unstable and free modes, a limit cycle, and each input kind.

Regenerate: ``.venv/bin/python datasets/rkhs-mech/figure.py`` (writes ``trajectories.png`` here).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def pick(params: list[dict], n: int = 8) -> list[int]:
    """One row per behaviour, in a fixed order; then fill up with the first remaining rows."""
    wants = [
        lambda p: p["k"] == 1 and p["modes"] == ["stable"] and p["input"] == "step",
        lambda p: p["k"] == 2 and "unstable" in p["modes"] and p["input"] == "feedback",
        lambda p: p["limit_cycle"] and p["input"] == "none",
        lambda p: p["k"] == 2 and "free" in p["modes"] and p["input"] == "pink",
        lambda p: p["k"] == 2 and p["d_u"] == 2 and p["input"] == "feedback",
        lambda p: p["k"] == 1 and p["modes"] == ["unstable"] and p["input"] == "pink",
        lambda p: p["k"] == 2 and p["noise_rel"] > 0.01 and p["quant_rel"] > 0,
        lambda p: p["k"] == 2 and p["modes"] == ["stable", "stable"] and p["input"] == "step",
    ]
    chosen: list[int] = []
    for want in wants[:n]:
        hit = next((i for i, p in enumerate(params) if i not in chosen and want(p)), None)
        if hit is not None:
            chosen.append(hit)
    chosen += [i for i in range(len(params)) if i not in chosen][: n - len(chosen)]
    return chosen


def main(out: Path = HERE / "trajectories.png") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dynfm.data.builders import BuildContext, ShardSpec
    from dynfm.data.builders.rkhs_mech import RKHSMechBuilder
    from dynfm.data.registry import resolve

    cfg = resolve("rkhs-mech").resolved_config()
    data = RKHSMechBuilder().build_shard(cfg, ShardSpec("train", 0, seed=7, n=600), BuildContext(cache_dir=HERE))
    params = [json.loads(p) for p in data.params]
    rows = pick(params)
    L = data.x.shape[1]
    clean = data.columns["x_clean"].reshape(len(data), L, -1)
    cols = (len(rows) + 1) // 2
    fig2 = plt.figure(figsize=(3.3 * cols, 7.0), constrained_layout=True)
    grid = fig2.add_gridspec(4, cols, height_ratios=[3, 1, 3, 1])
    for j, i in enumerate(rows):
        p = params[i]
        k, order = p["k"], p["order"]
        r0 = 2 * (j // cols)
        ax = fig2.add_subplot(grid[r0, j % cols])
        axu = fig2.add_subplot(grid[r0 + 1, j % cols], sharex=ax)
        t = np.arange(L) * p["dt"]
        canon = np.empty((L, 2 * k))
        meas = np.empty((L, 2 * k))
        canon[:, order] = clean[i, :, : 2 * k]
        meas[:, order] = data.x[i, :, : 2 * k]
        scale = np.abs(canon).max(axis=0) + 1e-12
        for c in range(2 * k):
            style = "-" if c < k else "--"
            name = f"q{c % k + 1}" + ("" if c < k else "'")
            ax.plot(t, canon[:, c] / scale[c], style, color=f"C{c % k}", lw=1.4, label=name)
            if p["noise_rel"] > 0 or p["quant_rel"] > 0:
                ax.plot(t, meas[:, c] / scale[c], ".", color=f"C{c % k}", ms=2.0)
        ax.axvline(t[cfg["generator"]["context"]], color="0.8", lw=0.8)
        ax.set_ylim(-1.15, 1.15)
        title = f"{'/'.join(p['modes'])}{' + limit cycle' if p['limit_cycle'] else ''}"
        ax.set_title(f"{title}\ninput: {p['input']}, dt = {p['dt'] * 1000:.0f} ms, ω = {p['omega']:.1f}", fontsize=8)
        ax.tick_params(labelsize=7, labelbottom=False)
        if j % cols == 0:
            ax.set_ylabel("state / max |state|", fontsize=7)
        ax.legend(fontsize=6, loc="upper right", ncol=2, frameon=False)
        d_u = p["d_u"]
        for m in range(d_u):
            axu.step(t, data.u[i, :, m], where="post", color=f"C{3 + m}", lw=1.0, label=f"u{m + 1}")
        if not d_u:
            axu.text(0.5, 0.5, "no input", ha="center", va="center", transform=axu.transAxes, fontsize=7)
        axu.set_ylim(-1.1, 1.1)
        axu.tick_params(labelsize=7)
        axu.set_xlabel("t (s)", fontsize=7)
        if j % cols == 0:
            axu.set_ylabel("u", fontsize=7)
    fig2.suptitle(
        "rkhs-mech@v1: sample trajectories (lines: clean states, dots: stored noisy/quantized values where "
        "measured; grey line: end of the 32-step context)",
        fontsize=9,
    )
    fig2.savefig(out, dpi=110)
    plt.close(fig2)
    return out


if __name__ == "__main__":
    print(main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "trajectories.png"))
