"""The batched DMP: formulation, closed loop, gradients, bad input, reference cross-check."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.integrate import solve_ivp

from primitives_synthetic import DT, lifted_motion

from lerobot_mila.primitives import DMP, DMPConfig, fit_dmp

F64 = torch.float64


def random_dmp(seed: int = 0, skill_shape=(), config: DMPConfig = DMPConfig(), scale: float = 300.0) -> DMP:
    gen = torch.Generator().manual_seed(seed)
    weights = torch.randn(*skill_shape, 3, config.n_basis, generator=gen, dtype=F64) * scale
    return DMP.from_weights(weights, config)


def paper_ode_rollout(weights: np.ndarray, config: DMPConfig, xi0, g, tau, times) -> np.ndarray:
    """The paper's equations in REAL time, integrated independently with a tight DOP853:
    tau s' = -alpha s,  tau^2 xi'' = Kp (g - xi) - tau Kv xi' + s (g - xi0) f_W(s)."""
    h = config.n_basis
    centres = np.exp(-config.alpha * np.linspace(0, 1, h))
    widths = np.empty(h)
    widths[:-1] = -np.log(config.basis_overlap) / np.diff(centres) ** 2
    widths[-1] = widths[-2]
    dim = len(xi0)

    def rhs(_, state):
        xi, vel, s = state[:dim], state[dim:2 * dim], state[-1]
        phi = np.exp(-widths * (s - centres) ** 2)
        forcing = weights @ (phi / phi.sum())
        acc = (config.kp * (g - xi) - tau * config.kv * vel + s * (g - xi0) * forcing) / tau**2
        return np.concatenate([vel, acc, [-config.alpha * s / tau]])

    state0 = np.concatenate([xi0, np.zeros(dim), [1.0]])
    sol = solve_ivp(rhs, (0.0, float(times[-1])), state0, t_eval=times, method="DOP853", rtol=1e-11, atol=1e-13)
    return sol.y[:dim].T


def test_free_response_is_the_exact_critically_damped_solution():
    basis = DMP(DMPConfig()).basis
    z = torch.arange(basis.n_knots, dtype=F64) * basis.dz
    omega = math.sqrt(basis.config.kp)
    exact = (1 + omega * z) * torch.exp(-omega * z)
    assert torch.allclose(basis.free, exact, atol=1e-12)
    # The unforced system is at its goal by z = 1, as DMPConfig promises.
    assert float(exact[basis.config.grid_per_unit]) < 1e-7


def test_rollout_solves_the_papers_equations_in_real_time():
    dmp = random_dmp(1)
    xi0 = np.array([0.30, 0.00, 0.40])
    g = np.array([0.55, 0.12, 0.05])
    tau = 1.7
    times = np.linspace(0.0, 1.6 * tau, 60)
    reference = paper_ode_rollout(dmp.weights.numpy(), dmp.config, xi0, g, tau, times)
    ours = dmp.rollout(torch.tensor(xi0), torch.tensor(g), torch.tensor(tau, dtype=F64), torch.tensor(times)).numpy()
    amplitude = np.abs(reference - xi0).max()
    # Second-order tabulation at 200 knots per unit z: ~1e-6 of the amplitude.
    assert np.abs(ours - reference).max() < 1e-5 * amplitude


def test_batched_rollout_matches_per_element_rollouts():
    dmp = random_dmp(2, skill_shape=(3,))
    gen = torch.Generator().manual_seed(0)
    xi0 = torch.rand(4, 3, 3, generator=gen, dtype=F64)
    g = torch.rand(4, 3, 3, generator=gen, dtype=F64)
    tau = 1 + torch.rand(4, 3, generator=gen, dtype=F64)
    t = torch.linspace(0, 2.5, 26, dtype=F64)
    batched = dmp.rollout(xi0, g, tau, t)
    assert batched.shape == (4, 3, 26, 3)
    for b in range(4):
        for c in range(3):
            single = DMP.from_weights(dmp.weights[c]).rollout(xi0[b, c], g[b, c], tau[b, c], t)
            assert torch.allclose(batched[b, c], single, atol=1e-12)
    # Per-element skill selection gives the same as the stacked evaluation.
    skill = torch.tensor([2, 0, 1, 2])
    rows = torch.arange(4)
    picked = dmp.rollout(xi0[rows, skill], g[rows, skill], tau[rows, skill], t, skill=skill)
    assert torch.allclose(picked, batched[torch.arange(4), skill], atol=1e-12)


def test_doubling_the_duration_replays_the_same_path_slower():
    dmp = random_dmp(3)
    xi0, g = torch.tensor([0.1, 0.2, 0.3], dtype=F64), torch.tensor([0.4, -0.1, 0.3], dtype=F64)
    tau = torch.tensor(1.3, dtype=F64)
    t = torch.linspace(0, 1.3, 131, dtype=F64)
    fast, v_fast = dmp.rollout(xi0, g, tau, t, return_velocity=True)
    slow, v_slow = dmp.rollout(xi0, g, 2 * tau, 2 * t, return_velocity=True)
    assert torch.allclose(fast, slow, atol=1e-12)
    assert torch.allclose(v_slow, v_fast / 2, atol=1e-10)
    # Where g == xi0 in a dimension (here z) the forcing term vanishes and the DMP stays put.
    assert torch.allclose(fast[:, 2], torch.full_like(fast[:, 2], 0.3), atol=1e-15)


def test_closed_loop_without_disturbance_follows_the_open_loop_rollout():
    dmp = random_dmp(4)
    xi0, g = torch.tensor([0.3, 0.0, 0.4], dtype=F64), torch.tensor([0.6, 0.1, 0.05], dtype=F64)
    tau, dt = torch.tensor(2.0, dtype=F64), 0.1
    pos, vel, z = xi0.clone(), torch.zeros(3, dtype=F64), torch.tensor(0.0, dtype=F64)
    closed = [pos]
    for _ in range(30):
        pos, vel, z = dmp.step(pos, vel, z, xi0, g, tau, dt)
        closed.append(pos)
    open_loop = dmp.rollout(xi0, g, tau, torch.arange(31, dtype=F64) * dt)
    assert torch.allclose(torch.stack(closed), open_loop, atol=1e-9)


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (0.0, -0.6, 0.8)])
def test_pushed_midway_it_reconverges_to_the_goal(direction):
    demo = lifted_motion([0.30, 0.00, 0.40], [0.55, 0.10, 0.05], 21)
    dmp, _ = fit_dmp(demo, DT)
    xi0, g = torch.tensor([0.25, 0.05, 0.35], dtype=F64), torch.tensor([0.60, -0.05, 0.10], dtype=F64)
    tau, dt = torch.tensor(2.0, dtype=F64), 0.1
    push = 0.10 * torch.tensor(direction, dtype=F64)
    pos, vel, z = xi0.clone(), torch.zeros(3, dtype=F64), torch.tensor(0.0, dtype=F64)
    errors = []
    for k in range(40):
        if k == 10:  # half-way, the measured state is displaced by 10 cm and moving away
            pos = pos + push
            vel = vel + push / 0.3
        pos, vel, z = dmp.step(pos, vel, z, xi0, g, tau, dt)
        errors.append(float(torch.linalg.norm(pos - g)))
    assert errors[10] > 0.05  # the push really displaced the primitive
    assert errors[19] < 1e-3  # back at the goal by t = tau
    assert errors[-1] < 1e-4  # and staying there (t = 2 tau)


def test_gradcheck_start_goal_duration_float64():
    dmp = random_dmp(6, skill_shape=(2,))
    gen = torch.Generator().manual_seed(1)
    xi0 = torch.rand(2, 2, 3, generator=gen, dtype=F64, requires_grad=True)
    g = torch.rand(2, 2, 3, generator=gen, dtype=F64, requires_grad=True)
    tau = (1 + torch.rand(2, 2, generator=gen, dtype=F64)).requires_grad_()
    # Arbitrary times, none on the tabulation grid, some past the duration.
    t = torch.tensor([0.013, 0.37, 0.81, 1.234, 1.9, 2.6], dtype=F64)

    def f(xi0, g, tau):
        pos, vel = dmp.rollout(xi0, g, tau, t, return_velocity=True)
        return pos, vel

    assert torch.autograd.gradcheck(f, (xi0, g, tau), eps=1e-6, atol=1e-6)


def test_duration_gradient_flows_through_the_phase():
    dmp = random_dmp(7)
    xi0, g = torch.tensor([0.0, 0.0, 0.0], dtype=F64), torch.tensor([0.3, 0.2, 0.1], dtype=F64)
    t = torch.arange(15, dtype=F64) * 0.1
    # The gradient w.r.t. tau is smooth in tau: d/dtau of x(t; tau) = -t / tau^2 * v(t; tau) * tau.
    tau = torch.tensor(1.234, dtype=F64, requires_grad=True)
    pos, vel = dmp.rollout(xi0, g, tau, t, return_velocity=True)
    (grad,) = torch.autograd.grad(pos.sum(), tau)
    expected = (-(t / tau)[:, None] * vel).sum()
    assert torch.allclose(grad, expected.detach(), rtol=1e-6)


def test_output_at_arbitrary_times_and_outside_the_motion():
    dmp = random_dmp(8)
    xi0, g = torch.tensor([0.1, 0.2, 0.3], dtype=F64), torch.tensor([0.5, 0.0, 0.1], dtype=F64)
    tau = torch.tensor(1.5, dtype=F64)
    out = dmp.rollout(xi0, g, tau, torch.tensor([-1.0, 0.0, 10.0], dtype=F64))
    assert torch.allclose(out[0], xi0) and torch.allclose(out[1], xi0)
    # Past the table (z > 3) the goal, up to the forcing left at s(3) = 1e-6 (|W| ~ 300 here).
    assert torch.allclose(out[2], g, atol=1e-5)


def test_bad_inputs_raise_value_errors_that_say_what_is_wrong():
    dmp = random_dmp(9, skill_shape=(3,))
    xi0, g = torch.zeros(2, 3, 3), torch.ones(2, 3, 3)
    t = torch.linspace(0, 1, 5)
    with pytest.raises(ValueError, match="durations.*> 0"):
        dmp.rollout(xi0, g, torch.tensor([[1.0, 0.0, 1.0], [1.0, 1.0, 1.0]]), t)
    with pytest.raises(ValueError, match="durations.*> 0"):
        dmp.rollout(xi0, g, -torch.ones(2, 3), t)
    with pytest.raises(ValueError, match="tau.*non-finite"):
        dmp.rollout(xi0, g, torch.full((2, 3), float("nan")), t)
    with pytest.raises(ValueError, match="xi0.*dimension 3"):
        dmp.rollout(torch.zeros(2, 3, 2), g, torch.ones(2, 3), t)
    with pytest.raises(ValueError, match="do not broadcast"):
        dmp.rollout(torch.zeros(2, 4, 3), torch.ones(2, 4, 3), torch.ones(2, 4), t)
    with pytest.raises(ValueError, match="non-finite"):
        dmp.rollout(xi0, g * float("inf"), torch.ones(2, 3), t)
    with pytest.raises(ValueError, match="skill must hold integer indices"):
        dmp.rollout(xi0[:, 0], g[:, 0], torch.ones(2), t, skill=torch.tensor([0, 3]))
    with pytest.raises(ValueError, match="dt must be > 0"):
        dmp.step(xi0[:, 0], torch.zeros(2, 3), torch.zeros(2), xi0[:, 0], g[:, 0], torch.ones(2), 0.0,
                 skill=torch.tensor([0, 1]))
    with pytest.raises(ValueError, match="n_basis"):
        DMPConfig(n_basis=1)
    with pytest.raises(ValueError, match="stiffness"):
        DMPConfig(stiffness=-1.0)


def test_a_state_dict_with_another_config_is_refused():
    saved = random_dmp(10).state_dict()
    other = DMP(DMPConfig(stiffness=225.0))
    with pytest.raises(ValueError, match="different DMPConfig"):
        other.load_state_dict(saved)


def test_cross_check_with_movement_primitives_where_the_formulations_coincide():
    """movement_primitives solves tau^2 y'' = a (b (g - y) - tau y') + s W phi(s)/sum(phi): the
    paper's system with Kp = a b, Kv = a, when g - xi0 = 1 in every dimension. With the same
    basis (centres equally spaced in time, widths from an overlap of 0.8, s(1) = 0.01) and
    the same weights, both must give the same trajectory.

    Tolerance: the reference's Euler scheme is first order in its int_dt, our solution is
    within 1e-6 of the exact ODE (test above), so the gap must be O(int_dt) and shrink tenfold
    when int_dt does; it is asserted at both int_dt = 1e-3 and 1e-4.
    """
    mp_dmp = pytest.importorskip("movement_primitives.dmp", reason="movement_primitives (test extra) missing")
    config = DMPConfig(n_basis=10, stiffness=25.0 * 6.25, damping=25.0, basis_overlap=0.8)
    weights = np.random.default_rng(0).normal(0.0, 100.0, (3, 10))
    ours = DMP.from_weights(torch.tensor(weights), config)
    tau = 1.3
    xi0 = np.array([0.2, -0.5, 0.0])
    g = xi0 + 1.0
    gaps = []
    for int_dt in (1e-3, 1e-4):
        ref = mp_dmp.DMP(n_dims=3, execution_time=tau, dt=0.01, n_weights_per_dim=10, int_dt=int_dt)
        assert np.allclose(ref.forcing_term.centers, ours.basis.centres.numpy())
        assert np.allclose(ref.forcing_term.widths, ours.basis.widths.numpy())
        ref.forcing_term.weights_[:] = weights
        ref.configure(start_y=xi0, goal_y=g)
        times, expected = ref.open_loop(step_function="euler")
        got = ours.rollout(torch.tensor(xi0), torch.tensor(g), torch.tensor(tau, dtype=F64), torch.tensor(times))
        got = got.numpy()
        gaps.append(np.abs(got - expected).max())
    assert gaps[0] < 5e-3 and gaps[1] < 5e-4
    assert gaps[1] < 0.15 * gaps[0]  # first-order convergence of the reference toward ours


def test_one_closed_loop_step_of_any_length_is_exact():
    dmp = random_dmp(11)
    xi0, g = torch.tensor([0.3, 0.0, 0.4], dtype=F64), torch.tensor([0.6, 0.1, 0.05], dtype=F64)
    tau = torch.tensor(1.6, dtype=F64)
    for dt in (0.01, 0.7, 1.6, 3.0):
        pos, vel, z = dmp.step(xi0, torch.zeros(3, dtype=F64), torch.tensor(0.0, dtype=F64), xi0, g, tau, dt)
        ref_pos, ref_vel = dmp.rollout(xi0, g, tau, torch.tensor([dt], dtype=F64), return_velocity=True)
        # Up to the rollout's own interpolation between knots (largest in the first interval).
        assert torch.allclose(pos, ref_pos[0], atol=1e-6) and torch.allclose(vel, ref_vel[0], atol=1e-3)
        assert float(z) == pytest.approx(dt / 1.6)


def test_forcing_term_is_the_normalised_gaussian_basis_times_w():
    dmp = random_dmp(12)
    basis = dmp.basis
    s = torch.linspace(0.0, 1.0, 11, dtype=F64)
    phi = torch.exp(-basis.widths * (s[:, None] - basis.centres) ** 2)
    expected = (phi / phi.sum(-1, keepdim=True)) @ dmp.weights.T
    assert torch.allclose(basis.forcing(s, dmp.weights), expected, atol=1e-9)
    assert torch.allclose(basis.normalised_basis(s).sum(-1), torch.ones(11, dtype=F64))
    # Centres sit at equal steps of normalised time, s = exp(-alpha z_h), from s = 1 to s(1) = 0.01.
    z_h = -torch.log(basis.centres) / basis.config.alpha
    assert torch.allclose(z_h, torch.linspace(0, 1, basis.config.n_basis, dtype=F64), atol=1e-12)
