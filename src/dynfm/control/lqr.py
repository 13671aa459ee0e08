"""The classical answer: a discrete-time LQR on the linearized simulator, designed with python-control.

Why linearize the *sampled* plant (the RK4 step over one ``dt``) by central differences rather than
the continuous equations: the controller acts at the sample time with a zero-order hold, and the
map it sees is exactly that step, so ``A = ∂step/∂x`` and ``B = ∂step/∂u`` at the upright
equilibrium are what a discrete LQR (``control.dlqr``) needs, with the task's own Q and R. The force
is clipped to the dataset's range, which the linear design does not know about; near upright it
rarely saturates.

python-control is the optional extra ``dynfm[control]`` (pinned in constraints.txt); a missing
install is an error that says so, not an ImportError deep in a run.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dynfm.control.tasks import Task


def linearize(task: Task, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """``(A [4,4], B [4,1])`` of the task's one-sample-time step at the upright equilibrium."""
    x0 = np.zeros(4)
    a = np.empty((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = eps
        a[:, j] = (task.step(x0 + e, 0.0) - task.step(x0 - e, 0.0)) / (2 * eps)
    b = ((task.step(x0, eps) - task.step(x0, -eps)) / (2 * eps)).reshape(4, 1)
    return a, b


def _control() -> Any:
    try:
        import control  # local: python-control is an optional extra ([control]), needed by LQR only
    except ImportError as exc:  # pragma: no cover - the extra is part of [dev]
        raise RuntimeError(
            "the LQR reference needs python-control: pip install -c constraints.txt -e '.[control]'"
        ) from exc
    return control


def design(task: Task) -> np.ndarray:
    """The LQR gain ``K [1, 4]`` (``u = -K x``) from python-control's ``dlqr`` with the task's Q, R."""
    a, b = linearize(task)
    k, _, _ = _control().dlqr(a, b, np.diag(task.q), np.array([[task.r]]))
    return np.asarray(k, dtype=np.float64).reshape(1, 4)


class LQRController:
    """``u = clip(-K x_t)``: state feedback on the current state only (it needs no history)."""

    kind = "lqr"

    def __init__(self, task: Task) -> None:
        self.task = task
        self.gain = design(task)
        self.model_name = "lqr"

    def reset(self, x0: np.ndarray, seed: int) -> None:
        """Stateless between steps."""

    def act(self, x_hist: np.ndarray, u_prev: np.ndarray) -> float:
        u = float(-(self.gain @ np.asarray(x_hist[-1], dtype=np.float64))[0])
        return float(np.clip(u, -self.task.force_max, self.task.force_max))

    def settings(self) -> dict[str, Any]:
        return {"gain": [round(float(v), 6) for v in self.gain[0]], "design": "control.dlqr on the RK4 step"}
