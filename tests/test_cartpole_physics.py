"""Physics of the simulated cart-pole: the equations, the integrator, the linearization, the noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynfm.systems import cartpole
from dynfm.systems.noise import pink_noise

GYM = cartpole.CartPoleParams()  # Gymnasium defaults, frictionless


def gym_accelerations(state: np.ndarray, force: float) -> tuple[float, float]:
    """Gymnasium ``CartPoleEnv.step``'s expressions, written out independently, scalar by scalar."""
    gravity, masscart, masspole, length = 9.8, 1.0, 0.1, 0.5
    total_mass = masspole + masscart
    polemass_length = masspole * length
    _, _, theta, theta_dot = (float(v) for v in state)
    costheta, sintheta = math.cos(theta), math.sin(theta)
    temp = (force + polemass_length * theta_dot**2 * sintheta) / total_mass
    thetaacc = (gravity * sintheta - costheta * temp) / (
        length * (4.0 / 3.0 - masspole * costheta**2 / total_mass)
    )
    xacc = temp - polemass_length * thetaacc * costheta / total_mass
    return xacc, thetaacc


def test_accelerations_equal_gymnasium_formulas_at_random_states() -> None:
    rng = np.random.default_rng(0)
    x = np.column_stack([rng.uniform(-3, 3, 200), rng.uniform(-5, 5, 200), rng.uniform(-7, 7, 200),
                         rng.uniform(-10, 10, 200)])
    f = rng.uniform(-10, 10, 200)
    d = cartpole.derivatives(x, f, GYM)
    want = np.array([gym_accelerations(x[i], f[i]) for i in range(len(x))])
    np.testing.assert_allclose(d[:, 0], x[:, 1], rtol=0, atol=0)
    np.testing.assert_allclose(d[:, 2], x[:, 3], rtol=0, atol=0)
    np.testing.assert_allclose(d[:, 1], want[:, 0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(d[:, 3], want[:, 1], rtol=1e-12, atol=1e-12)


def test_friction_terms_damp_and_vanish_at_rest() -> None:
    """Viscous friction only acts on motion: same accelerations at zero velocity, less energy otherwise."""
    p = cartpole.CartPoleParams(b_cart=0.5, b_pole=0.01)
    rng = np.random.default_rng(1)
    x = np.column_stack([rng.uniform(-1, 1, 50), np.zeros(50), rng.uniform(-3, 3, 50), np.zeros(50)])
    np.testing.assert_allclose(cartpole.derivatives(x, np.zeros(50), p), cartpole.derivatives(x, np.zeros(50), GYM))
    x0 = np.array([[0.0, 1.0, 0.3, 2.0]])
    traj = cartpole.simulate(x0, np.zeros((1, 200)), p, 0.02, 4)
    e = cartpole.energy(traj[0], p)
    assert e[-1] < e[0] - 0.05  # clearly dissipated
    assert np.all(np.diff(e) <= 1e-12)  # dE/dt = -b_c x_dot^2 - b_p theta_dot^2 <= 0 at every step


def _energy_drift(substeps: int, integrator: str = "rk4") -> float:
    rng = np.random.default_rng(2)
    x0 = np.column_stack([rng.uniform(-1, 1, 64), rng.uniform(-1, 1, 64), rng.uniform(-np.pi, np.pi, 64),
                          rng.uniform(-2, 2, 64)])
    n = 250  # 5 s: the pole swings through upright and hanging repeatedly
    if integrator == "rk4":
        traj = cartpole.simulate(x0, np.zeros((64, n)), GYM, 0.02, substeps)
    else:  # Gymnasium's own explicit Euler, for contrast
        traj = np.empty((64, n, 4))
        x = x0.copy()
        for k in range(n):
            traj[:, k] = x
            x = x + 0.02 * cartpole.derivatives(x, np.zeros(64), GYM)
    e = cartpole.energy(traj, GYM)
    scale = GYM.m_pole * GYM.g * GYM.l  # the potential energy swing is 2x this
    return float(np.max(np.abs(e - e[:, :1])) / scale)


def test_frictionless_energy_conserved_by_the_pinned_integrator() -> None:
    # RK4 with 4 substeps of 5 ms keeps the energy to about 1e-8 of m_p g l over 5 s. The bound,
    # 1e-7, is tight enough that 2 substeps (about 2e-7) already fail it, and Gymnasium's explicit
    # Euler at 20 ms misses it by seven orders of magnitude.
    drift = _energy_drift(substeps=4)
    assert drift < 1e-7, drift
    assert _energy_drift(substeps=2) > 1e-7
    assert _energy_drift(substeps=1, integrator="euler") > 1e-2


def test_linearization_at_upright_has_exactly_one_unstable_pole() -> None:
    control = pytest.importorskip("control")
    eps = 1e-6
    f0 = cartpole.derivatives(np.zeros((1, 4)), np.zeros(1), GYM)[0]
    A = np.zeros((4, 4))
    for j in range(4):
        dx = np.zeros((1, 4))
        dx[0, j] = eps
        A[:, j] = (cartpole.derivatives(dx, np.zeros(1), GYM)[0] - cartpole.derivatives(-dx, np.zeros(1), GYM)[0]) / (
            2 * eps
        )
    B = ((cartpole.derivatives(np.zeros((1, 4)), np.array([eps]), GYM)[0] - f0) / eps).reshape(4, 1)
    sys = control.ss(A, B, np.eye(4), np.zeros((4, 1)))
    poles = np.asarray(sys.poles())
    unstable = poles[poles.real > 1e-6]
    assert len(unstable) == 1
    total = GYM.m_cart + GYM.m_pole
    lam = math.sqrt(GYM.g / (GYM.l * (4.0 / 3.0 - GYM.m_pole / total)))
    assert unstable[0].real == pytest.approx(lam, rel=1e-6)
    assert abs(unstable[0].imag) < 1e-9
    assert np.linalg.matrix_rank(control.ctrb(A, B)) == 4  # the force can stabilize it (an LQR exists)
    # The sampled system of the dataset: exactly one eigenvalue outside the unit circle, exp(lam dt).
    step = cartpole.make_stepper({"kind": "cartpole", "dt": 0.02, "substeps": 4})
    Ad = np.zeros((4, 4))
    for j in range(4):
        dx = np.zeros((1, 4))
        dx[0, j] = eps
        Ad[:, j] = (step(dx, np.zeros((1, 1)))[0] - step(-dx, np.zeros((1, 1)))[0]) / (2 * eps)
    z = np.linalg.eigvals(Ad)
    outside = z[np.abs(z) > 1 + 1e-6]
    assert len(outside) == 1
    assert outside[0].real == pytest.approx(math.exp(lam * 0.02), rel=1e-6)


def _slope(sig: np.ndarray) -> float:
    """Log-log least-squares slope of the periodogram averaged over rows (DC and Nyquist excluded)."""
    n = sig.shape[1]
    psd = (np.abs(np.fft.rfft(sig, axis=1)) ** 2).mean(axis=0)
    f = np.fft.rfftfreq(n)
    k = slice(1, len(f) - 1)
    return float(np.polyfit(np.log(f[k]), np.log(psd[k]), 1)[0])


def test_pink_noise_spectral_slope_is_minus_one() -> None:
    # 2000 rows of 1024 samples: the averaged periodogram has a relative error of about
    # 1/sqrt(2000) = 2 % per bin, so the fitted slope over 511 bins has a standard error near 0.002;
    # 0.03 is 15 standard errors, yet white (0) or brown (-2) noise are 1 away.
    sig = pink_noise(np.random.default_rng(3), 2000, 1024)
    assert _slope(sig) == pytest.approx(-1.0, abs=0.03)
    np.testing.assert_allclose(sig.std(axis=1), 1.0, rtol=1e-9)
    np.testing.assert_allclose(sig.mean(axis=1), 0.0, atol=1e-9)


def test_dataset_force_is_pink_before_clipping() -> None:
    """The builder's force over its 64-step windows (no clipping) has the same -1 slope."""
    from dynfm.data.builders.cartpole_sim import parse_generator, simulate_windows

    gen = parse_generator({"generator": {"action": {"kind": "pink", "std": 2.0, "clip": 1e9}}})
    d = simulate_windows(gen, 4000, 64, seed=5)
    # 4000 rows, 31 bins: standard error about 0.01; tolerance 0.06.
    assert _slope(d.u[:, :, 0].astype(np.float64)) == pytest.approx(-1.0, abs=0.06)
    np.testing.assert_allclose(d.u[:, :, 0].std(axis=1), 2.0, rtol=1e-5)
