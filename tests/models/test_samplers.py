"""Sampler maths on problems with known answers: closed-form marginals, perfect predictors, stand-in models."""

import math

import pytest
import torch

from imlectl.models.samplers import PAPER_TAU_SCHEDULE, DDIMSampler, DDPMSampler, FlowEulerSampler, StepOutput


def _gen(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def _abar(sampler: DDPMSampler | DDIMSampler, t: int) -> float:
    """abar_t as an explicit product of (1 - beta_s), s <= t (1 for t = -1)."""
    return math.prod(1.0 - float(b) for b in sampler.betas[: t + 1])


@pytest.mark.parametrize("schedule", ["cosine", "linear"])
def test_ddpm_forward_process_has_the_closed_form_marginal(schedule: str) -> None:
    sampler = DDPMSampler(64, schedule)
    x0 = torch.rand(1, 2, 3, generator=_gen(0)) * 2 - 1
    count = 40_000
    x = x0.expand(count, -1, -1)
    gen = _gen(1)
    for t in range(40):  # the chain q(x_t | x_{t-1}) = N(sqrt(1 - beta_t) x_{t-1}, beta_t I), step by step
        beta = float(sampler.betas[t])
        x = math.sqrt(1 - beta) * x + math.sqrt(beta) * torch.randn(x.shape, generator=gen, dtype=torch.float64)
        if t in (4, 39):
            abar = _abar(sampler, t)
            direct = sampler.add_noise(x0.double().expand(count, -1, -1), torch.randn(x.shape, generator=gen), t)
            for draws in (x, direct):  # the chain and add_noise both follow N(sqrt(abar) x0, (1 - abar) I)
                assert torch.allclose(draws.mean(0), math.sqrt(abar) * x0.double(), atol=0.02)
                assert torch.allclose(draws.var(0), torch.full_like(draws.var(0), 1 - abar), atol=0.03)
    assert float(sampler.alphas_cumprod[-1]) < 1e-3  # x_T is (almost) pure noise


def test_ddim_with_eta_zero_is_deterministic() -> None:
    def run(sampler: DDIMSampler, generator: torch.Generator) -> torch.Tensor:
        x = torch.randn(3, 8, 6, generator=_gen(5))
        for t in sampler.timesteps:
            out = torch.tanh(x) * 0.5 + 0.01 * float(t)  # any fixed function of (x, t)
            x = sampler.step(out, t, x, generator=generator).prev_sample
        return x

    deterministic = DDIMSampler(32, eta=0.0)
    deterministic.set_timesteps(8)
    assert torch.equal(run(deterministic, _gen(1)), run(deterministic, _gen(2)))
    noisy = DDIMSampler(32, eta=1.0)
    noisy.set_timesteps(8)
    assert not torch.equal(run(noisy, _gen(1)), run(noisy, _gen(2)))


@pytest.mark.parametrize("prediction", ["sample", "epsilon"])
def test_ddim_with_a_perfect_predictor_stays_on_the_path_and_lands_on_x0(prediction: str) -> None:
    sampler = DDIMSampler(64, prediction_type=prediction)
    sampler.set_timesteps(10)
    # float64: recovering x0 from epsilon divides by sqrt(abar_{T-1}), about 8e-4 for the cosine schedule
    x0 = torch.rand(2, 16, 6, generator=_gen(0), dtype=torch.float64) * 2 - 1
    eps = torch.randn(x0.shape, generator=_gen(1), dtype=torch.float64)
    timesteps = sampler.timesteps.tolist()
    tol = 1e-9
    x = sampler.add_noise(x0, eps, timesteps[0])
    for t, prev in zip(timesteps, [*timesteps[1:], None], strict=True):
        out = x0 if prediction == "sample" else eps
        step = sampler.step(out, t, x)
        assert torch.allclose(step.pred_x0, x0, atol=tol)
        x = step.prev_sample
        expected = x0 if prev is None else sampler.add_noise(x0, eps, prev)  # same noise, less of it
        assert torch.allclose(x, expected, atol=tol)
    assert torch.allclose(x, x0, atol=tol)


def test_ddpm_step_matches_the_posterior_for_a_stand_in_model() -> None:
    """diffusers' stand-in model `x * t / (t + 1)` as the x0 prediction; Ho et al. 2020 eq. 6-7 by hand."""
    sampler = DDPMSampler(16, prediction_type="sample", clip_sample=False)
    sampler.set_timesteps()
    x = torch.randn(2, 8, 6, generator=_gen(0))
    t = 9
    out = x * t / (t + 1)
    step = sampler.step(out, t, x, generator=_gen(3))
    beta, abar, abar_prev = float(sampler.betas[t]), _abar(sampler, t), _abar(sampler, t - 1)
    mean = math.sqrt(abar_prev) * beta / (1 - abar) * out + math.sqrt(1 - beta) * (1 - abar_prev) / (1 - abar) * x
    std = math.sqrt(beta * (1 - abar_prev) / (1 - abar))
    assert isinstance(step, StepOutput) and torch.equal(step.pred_x0, out)
    assert torch.allclose(step.prev_sample, mean + std * torch.randn(x.shape, generator=_gen(3)), atol=1e-6)
    last = sampler.step(x * 0 / 1, 0, x)  # the last step adds no noise: the posterior mean at abar_prev = 1
    assert torch.allclose(last.prev_sample, torch.zeros_like(x), atol=1e-6)


def test_ddim_step_matches_eq_12_for_a_stand_in_epsilon_model() -> None:
    sampler = DDIMSampler(16, prediction_type="epsilon", clip_sample=False, eta=0.0)
    sampler.set_timesteps(4)  # trailing spacing: 15, 11, 7, 3
    assert sampler.timesteps.tolist() == [15, 11, 7, 3]
    x = torch.randn(2, 8, 6, generator=_gen(0))
    t, prev = 11, 7
    eps = x * t / (t + 1)
    abar, abar_prev = _abar(sampler, t), _abar(sampler, prev)
    x0 = (x - math.sqrt(1 - abar) * eps) / math.sqrt(abar)
    step = sampler.step(eps, t, x)
    assert torch.allclose(step.pred_x0, x0, atol=1e-5)
    assert torch.allclose(step.prev_sample, math.sqrt(abar_prev) * x0 + math.sqrt(1 - abar_prev) * eps, atol=1e-5)


def test_cfm_interpolant_and_target_velocity_on_a_known_pair() -> None:
    data, noise = torch.tensor([[1.0, 2.0]]), torch.tensor([[3.0, -1.0]])
    straight = FlowEulerSampler()
    assert torch.allclose(straight.add_noise(data, noise, 0.25), torch.tensor([[2.5, -0.25]]))
    assert torch.allclose(straight.target_velocity(data, noise), torch.tensor([[-2.0, 3.0]]))
    assert torch.equal(straight.add_noise(data, noise, 0.0), noise) and torch.equal(
        straight.add_noise(data, noise, 1.0), data
    )
    widened = FlowEulerSampler(sigma_min=0.1)  # x_tau = (1 - 0.9 tau) noise + tau data, u = data - 0.9 noise
    assert torch.allclose(widened.add_noise(data, noise, 0.25), torch.tensor([[2.575, -0.275]]))
    assert torch.allclose(widened.target_velocity(data, noise), torch.tensor([[-1.7, 2.9]]))
    h = 1e-3  # the target is the path's derivative in tau
    slope = (
        widened.add_noise(data.double(), noise.double(), 0.6 + h)
        - widened.add_noise(data.double(), noise.double(), 0.6)
    ) / h
    assert torch.allclose(slope, widened.target_velocity(data, noise).double(), atol=1e-6)


def test_euler_over_the_paper_schedule_follows_the_true_velocity_to_the_data() -> None:
    sampler = FlowEulerSampler()
    sampler.set_timesteps()
    assert sampler.taus.tolist() == list(PAPER_TAU_SCHEDULE) and len(sampler.timesteps) == 9
    data = torch.rand(2, 8, 6, generator=_gen(0)) * 2 - 1
    x = noise = torch.randn(data.shape, generator=_gen(1))
    for i, tau in enumerate(sampler.timesteps):
        assert torch.allclose(x, sampler.add_noise(data, noise, float(tau)), atol=1e-5)
        step = sampler.step(sampler.target_velocity(data, noise), i, x)
        assert torch.allclose(step.pred_x0, data, atol=1e-5)
        x = step.prev_sample
    assert torch.allclose(x, data, atol=1e-5)


def test_misuse_gets_an_actionable_message() -> None:
    ddpm = DDPMSampler(16)
    x = torch.zeros(1, 4, 2)
    with pytest.raises(RuntimeError, match="call set_timesteps"):
        ddpm.step(x, 3, x)
    ddpm.set_timesteps(4)
    with pytest.raises(ValueError, match="timestep 2 is not one of sampler.timesteps"):
        ddpm.step(x, 2, x)
    flow = FlowEulerSampler()
    with pytest.raises(ValueError, match="has 9 steps, not 5"):
        flow.set_timesteps(5)
    flow.set_timesteps()
    with pytest.raises(ValueError, match="pass the step index"):
        flow.step(x, flow.timesteps[1], x)
    with pytest.raises(ValueError, match="rise strictly"):
        FlowEulerSampler([0.0, 0.5, 0.4, 1.0])
    even = FlowEulerSampler(schedule=None)
    even.set_timesteps(4)
    assert even.taus.tolist() == [0.0, 0.25, 0.5, 0.75, 1.0]
