import torch

from imlectl.config import UNetConfig
from imlectl.models.imle import IMLEGenerator, select_nearest_latents

CONFIG = UNetConfig(base_dim=8, dim_mults=(1, 2, 4), latent_dim=3, cond_dim=16, groups=4)


def _model() -> IMLEGenerator:
    torch.manual_seed(0)
    return IMLEGenerator(CONFIG, horizon=16, transition_dim=6, condition_dim=8).eval()


def test_shapes_and_one_pass_batch() -> None:
    model = _model()
    cond = torch.randn(2, 8)
    out = model.generate(cond, num_samples=5, generator=torch.Generator().manual_seed(1))
    assert out.shape == (2, 5, 16, 6)
    assert model(torch.randn(3, 3, 16), torch.randn(3, 8)).shape == (3, 16, 6)


def test_condition_changes_the_output_through_film() -> None:
    model = _model()
    for module in model.modules():  # FiLM starts as the identity; perturb it so conditioning matters
        if isinstance(module, torch.nn.Linear):
            torch.nn.init.normal_(module.weight, std=0.5)
    z = torch.randn(1, 3, 16)
    assert not torch.allclose(model(z, torch.zeros(1, 8)), model(z, torch.ones(1, 8)))


def test_same_generator_seed_same_candidates() -> None:
    model = _model()
    cond = torch.randn(1, 8)
    a = model.generate(cond, 4, torch.Generator().manual_seed(3))
    b = model.generate(cond, 4, torch.Generator().manual_seed(3))
    assert torch.equal(a, b)


def test_selection_finds_the_latent_that_made_the_target() -> None:
    model = _model()
    cond = torch.randn(4, 8)
    seed = 7
    draws = model.sample_latents(4 * 6, torch.Generator().manual_seed(seed)).view(4, 6, 3, 16)
    chosen = torch.tensor([0, 5, 2, 3])
    targets = model(draws[torch.arange(4), chosen], cond).detach()
    latents, dist = select_nearest_latents(model, cond, targets, draws)
    assert torch.allclose(latents, draws[torch.arange(4), chosen])
    assert torch.allclose(dist, torch.zeros(4), atol=1e-8)
