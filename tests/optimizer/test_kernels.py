"""The kernels as functions of the squared distance: their derivative weights and the fourth
spectral moments the mode search's data-free bounds rest on, against finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import approx_fprime

from app.optimizer import Optimizer
from app.optimizer._kernels import FOURTH_MOMENT, KERNELS, gradient_weights, kernel_of


@pytest.mark.parametrize("name", KERNELS)
def test_gradient_weights_give_the_kernels_gradient(name: str) -> None:
    rng = np.random.default_rng(0)
    a2 = 1.7
    for _ in range(5):
        y, z = rng.normal(size=3), rng.normal(size=3)

        def k(x: np.ndarray, y: np.ndarray = y) -> float:
            return float(kernel_of(name, np.array(np.sum((x - y) ** 2)), a2))

        sq = np.array([np.sum((z - y) ** 2)])
        G = gradient_weights(name, sq, kernel_of(name, sq, a2), a2)
        np.testing.assert_allclose(G[0] * (y - z), approx_fprime(z, k, 1e-7), rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("name", KERNELS)
def test_the_fourth_moment_is_the_fourth_derivative_at_zero(name: str) -> None:
    # Along a unit direction, Var g'' = k''''(0) and Var g' = -k''(0) for k(τ) = k(τ²) / a².
    a2 = 1.0
    h = 2e-3
    tau = h * np.arange(-3, 4)
    k = kernel_of(name, tau**2, a2)
    fourth = (k[1] - 4 * k[2] + 6 * k[3] - 4 * k[4] + k[5]) / h**4
    assert fourth == pytest.approx(FOURTH_MOMENT[name], rel=2e-2)
    second = (k[2] - 2 * k[3] + k[4]) / h**2
    assert -second == pytest.approx({"gaussian": 1.0, "matern52": 5.0 / 3.0}[name], rel=1e-3)


def test_the_paper_presets_keep_the_gaussian_kernel_and_the_defaults_use_the_matern() -> None:
    from app.optimizer import PRESETS

    for name in ("paper-1d", "pd", "grasp"):
        assert PRESETS[name].kernel == "gaussian"
    assert PRESETS["default"].kernel == "matern52"
    with pytest.raises(ValueError, match="'kernel' must be one of"):
        Optimizer([(0.0, 1.0)], settings={"kernel": "laplace"})


@pytest.mark.parametrize("name", KERNELS)
def test_an_optimizer_with_either_kernel_climbs_to_the_bump(name: str) -> None:
    opt = Optimizer([(0.0, 1.0)] * 2, seed=0, settings={"kernel": name})
    centre = np.array([0.3, 0.7])
    for _ in range(25):
        x = opt.ask()
        opt.tell(x, float(np.exp(-np.sum((x - centre) ** 2) / 0.05)))
    best = max(opt._r)
    assert best > 0.9
    assert opt._model().gp.kernel == name
