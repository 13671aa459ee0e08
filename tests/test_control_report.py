"""The report: table rows, a Spearman ρ that is measured (not assumed), and the two figures."""

from __future__ import annotations

from pathlib import Path

from dynfm.control.report import build_report, markdown, spearman


def rec(model: str, mse: float | None, cost: float, rate: float, controller: str = "mpc") -> dict:
    x = [[0.0, 0.0, 0.1, 0.0], [0.0, 0.0, 0.05, 0.0], [0.0, 0.0, 0.0, 0.0]]
    return {
        "model": model, "kind": "reference", "controller": controller, "protocol": "p", "status": "ok",
        "fraction": 0.0, "repeat": 0, "n_episodes": 4, "failed_episodes": int(4 - 4 * rate), "success_rate": rate,
        "mean_cost": cost, "median_cost": cost, "violation_steps": 0, "errored_episodes": 0,
        "latency_p50_ms": 1.0, "latency_p99_ms": 2.0, "host": "cpu",
        "open_loop": None if mse is None else {"mse": mse, "leaderboard": None},
        "example": {"dt": 0.02, "x": x, "u": [1.0, 0.5]},
    }


def test_spearman_is_measured_over_mpc_rows_only() -> None:
    rows = [rec("a", 1e-13, 0.1, 1.0), rec("b", 2.0, 0.5, 0.0), rec("c", 16.0, 0.9, 0.0),
            rec("lqr", None, 0.01, 1.0, "lqr")]
    rho, _, n = spearman(rows)
    assert n == 3 and rho == 1.0
    rows.append(rec("d", 0.5, 2.0, 0.0))
    assert spearman(rows)[0] < 1.0
    assert spearman(rows[:2])[0] is None


def test_how_long_a_failing_controller_holds_on_is_correlated_too() -> None:
    rows = [rec("a", 0.1, 0.7, 0.0), rec("b", 1.0, 0.6, 0.0), rec("c", 10.0, 0.5, 0.0)]
    for r, steps in zip(rows, (200, 80, 15), strict=True):
        r["episodes"] = [{"steps": steps}, {"steps": steps + 2}]
    # a worse model falls sooner, near the limits, and is charged that state's cost: cost can rank it better
    assert spearman(rows)[0] == -1.0
    assert spearman(rows, "steps")[0] == -1.0  # how long it held on ranks it worse
    md = markdown(rows)
    assert "median steps kept over 3 MPC rows: ρ = -1.000" in md and "| 201 |" in md


def test_markdown_orders_by_success_then_cost_and_states_the_correlation(tmp_path: Path) -> None:
    rows = [rec("b", 2.0, 0.5, 0.0), rec("lqr", None, 0.01, 1.0, "lqr"), rec("a", 1e-13, 0.1, 1.0),
            rec("c", 16.0, 0.9, 0.0)]
    md = markdown(rows)
    body = [line for line in md.splitlines() if line.startswith("| ") and "controller" not in line]
    assert [line.split("|")[1].strip() for line in body] == ["LQR", "MPC(a)", "MPC(b)", "MPC(c)"]
    assert "ρ = 1.000" in md
    out = build_report(rows, tmp_path)
    assert {Path(f).name for f in out["files"]} == {"control.md", "cost_vs_mse.png", "trajectories.png"}
    assert (tmp_path / "cost_vs_mse.png").stat().st_size > 1000


def test_a_swingup_report_names_its_task_and_leaves_an_undefined_rho_unmeasured(tmp_path: Path) -> None:
    rows = [rec("a", 0.1, 40.0, 0.0), rec("b", 1.0, 90.0, 0.0), rec("c", 10.0, 130.0, 0.0)]
    for r in rows:
        r["task"] = "swingup"
        r["episodes"] = [{"steps": 400}, {"steps": 400}]  # no early termination: every episode runs out
    md = markdown(rows)
    assert "swing-up from hanging on the nominal cart-pole" in md and "balance" not in md
    assert spearman(rows)[0] == 1.0
    assert spearman(rows, "steps")[0] is None  # constant: no ρ, and no warning turned into a number
    assert "median steps kept: not measured" in md
    assert build_report(rows, tmp_path)["files"]
