"""Models on normalized pair features: masks, baselines (hand-computed), IDD / TCD shapes and coupling,
tiny overfit runs of IDD and siMLPe, and every learned model on every representation."""

import copy

import pytest
import torch
from torch import nn

from kinpred.errors import KinpredError
from kinpred.models import (MODEL_CONFIGS, IDDConfig, SiMLPeConfig, build_model, delayed_masks, observed_mask)
from kinpred.models.base import gather_frames, hold_last_observed, network_ablated
from kinpred.models.baselines import constant_velocity
from kinpred.representations import get_representation

O, F, A = 6, 6, 2
T = O + F
SLICES = (slice(0, 3), slice(3, 6), slice(6, 8))   # a root token of 3 features, then 3 and 2
D = 8
TINY = dict(blocks=1, channels=16, heads=2, ff=16, step_embedding=16, frame_embedding=16, feature_embedding=4,
            dropout=0.0, dct_coefficients=6)
# the former fast IDD: a linear condition skip instead of the mean path
SKIP = dict(tokens="joint", time_basis="dct", prediction="x0", condition_skip=True, mean_path_blocks=0)


pytestmark = pytest.mark.usefixtures("one_thread")  # tiny models: fastest on one thread


def plain(batch, frames=T, observed=O):
    return observed_mask(frames, observed, A).expand(batch, frames, A)


def smooth_windows(count, frames=T, dim=D, seed=0):
    g = torch.Generator().manual_seed(seed)
    t = torch.linspace(0, 1, frames).view(1, -1, 1, 1)
    freq = torch.rand(count, 1, A, dim, generator=g) * 2 + 0.5
    phase = torch.rand(count, 1, A, dim, generator=g) * 6.28
    return torch.sin(freq * t * 3.14 + phase)


def test_observed_and_delayed_masks_by_hand():
    assert observed_mask(4, 2, 2).tolist() == [[True, True], [True, True], [False, False], [False, False]]
    masks = delayed_masks(5, 2, 2, agents=2)
    # target CG (0): CG observed frames 0-1, CR frames 0-3; target CR (1): the other way round
    assert masks[0, :, 0].tolist() == [True, True, False, False, False]
    assert masks[0, :, 1].tolist() == [True, True, True, True, False]
    assert masks[1, :, 0].tolist() == [True, True, True, True, False]
    assert masks[1, :, 1].tolist() == [True, True, False, False, False]
    with pytest.raises(KinpredError):
        delayed_masks(5, 2, 4)
    with pytest.raises(KinpredError):
        observed_mask(5, 0)


def test_zero_and_constant_velocity_by_hand():
    # one feature per agent; CG moves 1, 3, 6 (last step +3), CR 0, 0, 2 (last step +2)
    window = torch.zeros(1, 5, 2, 1)
    window[0, :3, 0, 0] = torch.tensor([1.0, 3.0, 6.0])
    window[0, :3, 1, 0] = torch.tensor([0.0, 0.0, 2.0])
    mask = observed_mask(5, 3).expand(1, 5, 2)
    zero = build_model("zero_vel", None, 1, (slice(0, 1),), 3, 2).predict(window, mask, samples=2)
    assert zero.shape == (1, 2, 5, 2, 1)
    assert zero[0, 0, :, 0, 0].tolist() == [1, 3, 6, 6, 6]
    assert zero[0, 1, :, 1, 0].tolist() == [0, 0, 2, 2, 2]
    const = build_model("const_vel", None, 1, (slice(0, 1),), 3, 2).predict(window, mask)
    assert const[0, 0, :, 0, 0].tolist() == [1, 3, 6, 9, 12]
    assert const[0, 0, :, 1, 0].tolist() == [0, 0, 2, 4, 6]


def test_gather_frames_and_hold_last_observed_per_window_and_agent_against_loops():
    # 3 windows, 5 frames, 2 agents, 4 features; every (window, agent) its own frame index, and under a delayed
    # mask each agent its own last observed frame
    window = torch.randn(3, 5, 2, 4, generator=torch.Generator().manual_seed(0))
    index = torch.randint(0, 5, (3, 5, 2), generator=torch.Generator().manual_seed(1))
    picked = gather_frames(window, index)
    for b in range(3):
        for t in range(5):
            for a in range(2):
                assert torch.equal(picked[b, t, a], window[b, index[b, t, a], a])
    # (3, 5, 2): one agent or the other seen 2 frames longer, then both seen for 3 frames
    mask = torch.cat([delayed_masks(5, 2, 2), observed_mask(5, 3).expand(1, 5, 2)])
    held = hold_last_observed(window, mask)
    for b in range(3):
        for a in range(2):
            last = int(mask[b, :, a].nonzero().max())
            assert torch.equal(held[b, last:, a], window[b, last, a].expand(5 - last, 4))
            assert torch.equal(held[b, :last + 1, a], window[b, :last + 1, a])


def test_constant_velocity_with_a_fading_velocity_by_hand():
    # CG's last step +3 after frame 2: with γ = 0.5 the future adds 3·0.5, 3·(0.5 + 0.25), 3·(0.875)
    window = torch.zeros(1, 5, 2, 1)
    window[0, :3, 0, 0] = torch.tensor([1.0, 3.0, 6.0])
    mask = observed_mask(5, 3).expand(1, 5, 2)
    faded = constant_velocity(window, mask, decay=0.5)
    assert faded[0, 3:, 0, 0].tolist() == [7.5, 8.25]
    assert constant_velocity(window, mask, decay=1.0)[0, 3:, 0, 0].tolist() == [9.0, 12.0]
    with pytest.raises(KinpredError, match="decay"):
        constant_velocity(window, mask, decay=0.0)
    with pytest.raises(KinpredError, match="prior_velocity_decay"):
        IDDConfig.fast(prior_velocity_decay=0.9).validate(O, F)   # only with the Const-Vel prior


def test_baselines_follow_a_delayed_mask():
    window = torch.arange(5.0).view(1, 5, 1, 1).expand(1, 5, 2, 1).clone()   # both agents: 0, 1, 2, 3, 4
    mask = delayed_masks(5, 2, 2)[0:1]                                       # CR observed up to frame 3
    zero = build_model("zero_vel", None, 1, (slice(0, 1),), 2, 3).predict(window, mask)
    assert zero[0, 0, :, 0, 0].tolist() == [0, 1, 1, 1, 1]
    assert zero[0, 0, :, 1, 0].tolist() == [0, 1, 2, 3, 3]
    const = build_model("const_vel", None, 1, (slice(0, 1),), 2, 3).predict(window, mask)
    assert const[0, 0, :, 0, 0].tolist() == [0, 1, 2, 3, 4]
    with pytest.raises(KinpredError):
        build_model("zero_vel", None, 1, (slice(0, 1),), 2, 3).training_step(window, mask)


def test_build_model_rejects_unknown_names_and_wrong_configs():
    with pytest.raises(KinpredError):
        build_model("dstformer", None, D, SLICES, O, F)
    with pytest.raises(KinpredError):
        build_model("idd", SiMLPeConfig(), D, SLICES, O, F)
    with pytest.raises(KinpredError):
        build_model("idd", IDDConfig(tokens="pixel"), D, SLICES, O, F)
    assert set(MODEL_CONFIGS) == {"idd", "simlpe", "zero_vel", "const_vel"}


@pytest.mark.parametrize("tokens", ["scalar", "joint"])
@pytest.mark.parametrize("interaction", [True, False])
@pytest.mark.parametrize("time_basis,prediction", [("frames", "eps"), ("dct", "x0"), ("future", "x0")])
def test_idd_shapes_and_observed_entries(tokens, interaction, time_basis, prediction):
    torch.manual_seed(0)
    config = IDDConfig(tokens=tokens, interaction=interaction, time_basis=time_basis, prediction=prediction,
                       mean_path_blocks=2 if time_basis == "future" else 0, **TINY)
    model = build_model("idd", config, D, SLICES, O, F)
    window = torch.randn(3, T, A, D)
    mask = plain(3).clone()
    mask[1] = delayed_masks(T, O, 3)[0]            # masks may differ per batch element
    step = model.training_step(window, mask)
    assert step.estimate.shape == window.shape and torch.isfinite(step.losses["diffusion"])
    if time_basis == "frames":   # the sampler's clip range: the largest |x_0| seen in training
        torch.testing.assert_close(model.x0_bound, window.abs().amax(dim=0))
    step.losses["diffusion"].backward()
    assert torch.equal(step.estimate[mask], window[mask])
    model.eval()
    torch.nn.init.normal_(model.denoiser.output_projection.weight, std=0.1)   # (zero at first: x̂_0 = 0)
    for sampler in ("ddim", "ddpm"):
        prediction = model.predict(window, mask, samples=4, steps=3, sampler=sampler)
        assert prediction.shape == (3, 4, T, A, D) and torch.isfinite(prediction).all()
        assert torch.equal(prediction[:, 2][mask], window[mask])
        assert (prediction[:, 0] - prediction[:, 1]).abs()[~mask].max() > 0   # samples differ


def _trained_like(model):
    """Non-zero output projections (they start at zero: the model's prediction would not depend on them)."""
    for name, parameter in model.named_parameters():
        if name.endswith(("output_projection.weight", "fc_out.weight")):
            torch.nn.init.normal_(parameter, std=0.1)
    return model


def _cg_prediction(config, window, mask):
    torch.manual_seed(0)
    model = _trained_like(build_model("idd", config, D, SLICES, O, F).eval())
    return model.predict(window, mask, steps=5, generator=torch.Generator().manual_seed(1))[:, :, :, 0]


@pytest.mark.parametrize("time_basis", ["frames", "dct", "future"])
def test_tcd_ignores_the_partner_and_idd_does_not(time_basis):
    window = torch.randn(2, T, A, D, generator=torch.Generator().manual_seed(2))
    changed = window.clone()
    changed[:, :O, 1] += 1.0                      # a different care receiver
    mask = plain(2)
    extra = dict(mean_path_blocks=2) if time_basis == "future" else dict(SKIP, time_basis=time_basis)
    tcd = IDDConfig.fast(interaction=False, **TINY, **extra)
    torch.testing.assert_close(_cg_prediction(tcd, window, mask), _cg_prediction(tcd, changed, mask))
    idd = IDDConfig.fast(interaction=True, **TINY, **extra)
    assert (_cg_prediction(idd, window, mask) - _cg_prediction(idd, changed, mask)).abs().max() > 1e-4


def test_a_wide_tcd_has_the_hidden_width_of_idd_and_still_ignores_the_partner():
    """mean_path_width = A gives TCD's mean path IDD's hidden features (A·D), counted by hand: fc_in
    (D + 1) → A·D, each block a T × T temporal FC and a LayerNorm over A·D, fc_out A·D → D."""
    blocks, width = 2, A
    tcd = IDDConfig.fast(interaction=False, mean_path_blocks=blocks, mean_path_width=width, **TINY)
    mean_path = build_model("idd", tcd, D, SLICES, O, F).mean_path
    hidden = width * D
    by_hand = ((D + 1) * hidden + hidden) + blocks * (T * T + T + 2 * hidden) + (hidden * D + D)
    assert sum(p.numel() for p in mean_path.parameters()) == by_hand
    idd = build_model("idd", IDDConfig.fast(mean_path_blocks=blocks, **TINY), D, SLICES, O, F).mean_path
    assert idd.fc_in.out_features == mean_path.fc_in.out_features == A * D
    window = torch.randn(2, T, A, D, generator=torch.Generator().manual_seed(2))
    changed = window.clone()
    changed[:, :O, 1] += 1.0
    torch.testing.assert_close(_cg_prediction(tcd, window, plain(2)), _cg_prediction(tcd, changed, plain(2)))


def test_a_fractional_width_narrows_the_mean_path():
    """mean_path_width = 0.3 over A·D = 16 features: round(4.8) = 5 hidden features, counted by hand as above
    (fc_in A·(D + 1) → 5, each block a T × T temporal FC and a LayerNorm over 5, fc_out 5 → A·D); it predicts
    every agent's window."""
    blocks, hidden = 2, 5
    config = IDDConfig.fast(mean_path_blocks=blocks, mean_path_width=0.3, **TINY)
    mean_path = build_model("idd", config, D, SLICES, O, F).mean_path
    by_hand = (A * (D + 1) * hidden + hidden) + blocks * (T * T + T + 2 * hidden) + (hidden * A * D + A * D)
    assert sum(p.numel() for p in mean_path.parameters()) == by_hand
    assert mean_path(torch.randn(3, T, A, D), plain(3)).shape == (3, T, A, D)


def test_a_gated_mean_path_tells_an_observed_frame_from_a_held_copy():
    """With mean_path_gated, fc_in sees x·m and x·(1 − m) in separate channels: weights that read only the held
    channel ignore a change of an observed entry and follow a change of a held one (the ungated input, x and m,
    cannot separate them: both changes reach the same channel)."""
    from kinpred.models.mean_path import MeanPath

    path = MeanPath(D, T, A, blocks=0, gated=True)
    with torch.no_grad():
        path.fc_in.weight.zero_()
        for agent in range(A):                       # hidden feature k of agent a = its held channel k
            first = agent * (2 * D + 1) + D
            path.fc_in.weight[agent * D:(agent + 1) * D, first:first + D] = torch.eye(D)
        path.fc_out.weight.copy_(torch.eye(A * D))
    held = torch.randn(1, T, A, D, generator=torch.Generator().manual_seed(5))
    mask = plain(1)
    base = path(held, mask)
    observed, unobserved = held.clone(), held.clone()
    observed[0, O - 1, 0] += 1.0
    unobserved[0, O, 0] += 1.0
    torch.testing.assert_close(path(observed, mask), base)
    assert (path(unobserved, mask) - base).abs().max() > 0.1


def test_mean_path_width_or_groups_out_of_range_is_refused():
    with pytest.raises(KinpredError, match="mean_path_width"):
        build_model("idd", IDDConfig.fast(mean_path_blocks=2, mean_path_width=0, **TINY), D, SLICES, O, F)
    with pytest.raises(KinpredError, match="leaves no hidden feature of 16"):   # round(0.02 · 16) = 0
        build_model("idd", IDDConfig.fast(mean_path_blocks=2, mean_path_width=0.02, **TINY), D, SLICES, O, F)
    with pytest.raises(KinpredError, match="mean_path_groups"):
        build_model("idd", IDDConfig.fast(mean_path_blocks=2, mean_path_groups=0, **TINY), D, SLICES, O, F)
    with pytest.raises(KinpredError, match=r"temporal groups must be in \[1, 16\]"):   # A·D = 16 hidden features
        build_model("idd", IDDConfig.fast(mean_path_blocks=2, mean_path_groups=17, **TINY), D, SLICES, O, F)
    with pytest.raises(KinpredError, match="mean_path_group_every must be >= 1"):
        build_model("idd", IDDConfig.fast(mean_path_blocks=2, mean_path_groups=4, mean_path_group_every=0, **TINY),
                    D, SLICES, O, F)
    for key in ({"mean_path_group_every": 2}, {"mean_path_common_fc": True}):
        with pytest.raises(KinpredError, match="need mean_path_groups > 1"):
            build_model("idd", IDDConfig.fast(mean_path_blocks=2, **key, **TINY), D, SLICES, O, F)


def test_grouped_temporal_fcs_map_each_group_of_features_by_its_own_matrix():
    """An MLP block with G groups: the features of group g (consecutive groups of nearly equal size, here 3, 3
    and 2 of 8) are mapped over time by their own (T, T) matrix, computed by hand per feature; one group is
    siMLPe's block, whose FC keeps nn.Linear's parameter names (runs saved before the groups still load)."""
    from kinpred.models.simlpe import MLPBlock

    features, frames = 8, 5
    block = MLPBlock(features, frames, groups=3)
    g = torch.Generator().manual_seed(3)
    with torch.no_grad():
        block.temporal_fc.weight.copy_(torch.randn(3, frames, frames, generator=g))
        block.temporal_fc.bias.copy_(torch.randn(3, frames, generator=g))
    x = torch.randn(2, features, frames, generator=g, requires_grad=True)
    group_of = [0, 0, 0, 1, 1, 1, 2, 2]   # ⌊s·3 / 8⌋
    weight, bias = block.temporal_fc.weight, block.temporal_fc.bias
    by_hand = torch.stack([torch.stack([weight[group_of[s]] @ x[b, s] + bias[group_of[s]] for s in range(features)])
                           for b in range(2)])
    torch.testing.assert_close(block.temporal_fc(x), by_hand)
    torch.testing.assert_close(block(x), x + block.norm(by_hand))
    # the padded batched product (group 2 has a zero slot) passes the same gradients back as the per-feature map
    probe = torch.randn(2, features, frames, generator=g)
    expected = torch.autograd.grad((by_hand * probe).sum(), (x, weight, bias))
    for got, want in zip(torch.autograd.grad((block.temporal_fc(x) * probe).sum(), (x, weight, bias)), expected):
        torch.testing.assert_close(got, want)
    assert set(dict(MLPBlock(features, frames).named_parameters())) == {
        "temporal_fc.weight", "temporal_fc.bias", "norm.scale", "norm.shift"}
    grouped = build_model("idd", IDDConfig.fast(mean_path_blocks=2, mean_path_groups=4, **TINY), D, SLICES, O, F)
    shared = build_model("idd", IDDConfig.fast(mean_path_blocks=2, **TINY), D, SLICES, O, F)
    grouped_count, shared_count = (sum(p.numel() for p in model.mean_path.parameters()) for model in (grouped, shared))
    assert grouped_count - shared_count == 2 * 3 * (T * T + T)   # two blocks, three more (T, T) FCs each


def test_a_common_fc_adds_one_matrix_to_every_groups_own_and_learns_from_every_feature():
    """With common=True group g's features are mapped by (W + W_g) @ x + b_g, computed by hand per feature; the
    common W's gradient is the sum of the groups' own gradients."""
    from kinpred.models.simlpe import MLPBlock

    features, frames = 7, 4
    block = MLPBlock(features, frames, groups=2, common=True)
    g = torch.Generator().manual_seed(5)
    fc = block.temporal_fc
    with torch.no_grad():
        for parameter in (fc.weight, fc.bias, fc.common):
            parameter.copy_(torch.randn(parameter.shape, generator=g))
    x = torch.randn(3, features, frames, generator=g)
    group_of = [0, 0, 0, 0, 1, 1, 1]   # ⌊s·2 / 7⌋
    by_hand = torch.stack([torch.stack([(fc.common + fc.weight[group_of[s]]) @ x[b, s] + fc.bias[group_of[s]]
                                        for s in range(features)]) for b in range(3)])
    torch.testing.assert_close(fc(x), by_hand)
    probe = torch.randn(3, features, frames, generator=g)
    own, common = torch.autograd.grad((fc(x) * probe).sum(), (fc.weight, fc.common))
    torch.testing.assert_close(common, own.sum(dim=0))


def test_only_every_kth_mean_path_block_is_grouped_the_first_included():
    """Three blocks, four groups, every second block grouped: blocks 0 and 2 hold (4, T, T) FCs, block 1 siMLPe's
    (T, T) nn.Linear; with the common FC each grouped block has one more (T, T) matrix."""
    from kinpred.models.simlpe import GroupedTemporalFC, MLPBlock

    def fcs(**keys):
        model = build_model("idd", IDDConfig.fast(mean_path_blocks=3, mean_path_groups=4, **keys, **TINY),
                            D, SLICES, O, F)
        return [block.temporal_fc for block in model.mean_path.blocks]

    every_second = fcs(mean_path_group_every=2)
    assert [type(fc) for fc in every_second] == [GroupedTemporalFC, nn.Linear, GroupedTemporalFC]
    assert every_second[0].weight.shape == (4, T, T) and every_second[0].common is None
    with_common = fcs(mean_path_group_every=2, mean_path_common_fc=True)
    assert [tuple(fc.common.shape) for fc in with_common[::2]] == [(T, T), (T, T)]
    assert all(type(fc) is GroupedTemporalFC for fc in fcs())
    with pytest.raises(KinpredError, match="a common temporal FC needs groups > 1"):
        MLPBlock(4, T, groups=1, common=True)


def test_spatial_layer_norm_normalizes_each_frame_over_the_features_as_written_by_hand():
    """siMLPe's LN of x (B, S, T): per batch element and frame, (x − mean) / √(population variance + eps) over the S
    features, then scale and shift per feature; computed by hand in numpy (float64)."""
    import numpy as np

    from kinpred.models.simlpe import SpatialLayerNorm

    g = torch.Generator().manual_seed(4)
    norm = SpatialLayerNorm(6)
    with torch.no_grad():
        norm.scale.copy_(torch.rand(1, 6, 1, generator=g) + 0.5)
        norm.shift.copy_(torch.randn(1, 6, 1, generator=g))
    x = torch.randn(3, 6, 5, generator=g) * 4.0 + 2.0
    values = x.double().numpy()
    mean = values.mean(axis=1, keepdims=True)
    variance = ((values - mean) ** 2).mean(axis=1, keepdims=True)
    by_hand = (values - mean) / np.sqrt(variance + 1e-5) * norm.scale.detach().double().numpy() \
        + norm.shift.detach().double().numpy()
    np.testing.assert_allclose(norm(x).detach().double().numpy(), by_hand, rtol=1e-5, atol=1e-5)


def _train(model, window, mask, loss_names, steps, lr, reported=None):
    """Adam on the sum of ``loss_names``; returns the sum of ``reported`` (default: the same) before and after."""
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)

    def total(names):
        losses = model.training_step(window, mask).losses
        return sum(losses[name] for name in names)

    torch.manual_seed(123)
    initial = total(reported or loss_names).item()
    for _ in range(steps):
        loss = total(loss_names)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    torch.manual_seed(123)
    return initial, total(reported or loss_names).item()


@pytest.mark.parametrize("time_basis", ["dct", "frames"])
def test_idd_overfits_a_handful_of_smooth_windows(time_basis):
    torch.manual_seed(0)
    windows, mask = smooth_windows(4), plain(4)
    config = IDDConfig(**{**SKIP, "time_basis": time_basis}, blocks=1, channels=32, heads=4, ff=32,
                       step_embedding=32, frame_embedding=32, feature_embedding=8, dropout=0.0, dct_coefficients=8)
    model = build_model("idd", config, D, SLICES, O, F)
    initial, final = _train(model, windows, mask, ["diffusion", "condition_skip"], steps=200, lr=3e-3,
                            reported=["diffusion"])
    assert final < 0.1 * initial
    model.eval()
    prediction = model.predict(windows, mask, steps=10, generator=torch.Generator().manual_seed(0))[:, 0]
    error = ((prediction - windows)[:, O:] ** 2).mean()
    zero_vel = ((windows[:, O - 1:O] - windows[:, O:]) ** 2).mean()
    assert error < 0.1 * zero_vel


def constant_velocity_windows(count, seed=0):
    g = torch.Generator().manual_seed(seed)
    start, velocity = torch.randn(count, 1, A, D, generator=g), torch.randn(count, 1, A, D, generator=g)
    return start + velocity * torch.arange(T).view(1, T, 1, 1) / T


@pytest.mark.parametrize("time_basis", ["dct", "frames"])
def test_condition_skip_alone_learns_constant_velocity(time_basis):
    # The future of a constant-velocity window is linear in its observed frames: fitted by its own loss only
    # (the network's output projection stays zero), the skip must extrapolate like the Const-Vel baseline.
    torch.manual_seed(0)
    windows, mask = constant_velocity_windows(64), plain(64)
    config = IDDConfig(**{**SKIP, "time_basis": time_basis}, **{**TINY, "dct_coefficients": T})
    model = build_model("idd", config, D, SLICES, O, F)
    initial, final = _train(model, windows, mask, ["condition_skip"], steps=300, lr=3e-2)
    assert final < 1e-3 * initial
    assert torch.count_nonzero(model.denoiser.output_projection.weight) == 0
    # new windows, halved to stay inside the range seen in training (the sampler clips x̂_0 to it)
    test, test_mask = 0.5 * constant_velocity_windows(8, seed=1), plain(8)
    prediction = model.eval().predict(test, test_mask, steps=3)[:, 0]
    const_vel = build_model("const_vel", None, D, SLICES, O, F).predict(test, test_mask)[:, 0]
    torch.testing.assert_close(const_vel, test)          # the reference is exact on these windows
    assert ((prediction - test)[:, O:] ** 2).mean() < 1e-2 * ((test[:, O - 1:O] - test[:, O:]) ** 2).mean()


def test_mean_path_idd_overfits_and_its_mean_alone_learns_constant_velocity():
    torch.manual_seed(0)
    windows, mask = constant_velocity_windows(64), plain(64)
    config = IDDConfig.fast(mean_path_blocks=2, **TINY)
    model = build_model("idd", config, D, SLICES, O, F)
    initial, final = _train(model, windows, mask, ["mean_path", "mean_velocity", "diffusion"], steps=300,
                            lr=1e-2, reported=["mean_path"])
    assert final < 0.2 * initial
    test, test_mask = constant_velocity_windows(8, seed=1), plain(8)          # new windows
    zero_vel = ((test[:, O - 1:O] - test[:, O:]) ** 2).mean()
    prediction = model.eval().predict(test, test_mask, steps=3)[:, 0]
    assert ((prediction - test)[:, O:] ** 2).mean() < 0.5 * zero_vel
    for parameter in model.denoiser.output_projection.parameters():   # the mean alone
        torch.nn.init.zeros_(parameter)
    mean = model.predict(test, test_mask, steps=3)[:, 0]
    assert ((mean - test)[:, O:] ** 2).mean() < 0.2 * zero_vel


def test_mean_path_follows_a_delayed_mask():
    # the partner observed 3 frames longer: the mean path reads those frames (its input holds them)
    torch.manual_seed(0)
    config = IDDConfig.fast(mean_path_blocks=2, **TINY)
    model = _trained_like(build_model("idd", config, D, SLICES, O, F)).eval()
    window = torch.randn(1, T, A, D)
    mask = delayed_masks(T, O, 3)[:1]                  # agent 0 predicted, agent 1 observed 3 frames longer
    changed = window.clone()
    changed[:, O + 1, 1] += 1.0                         # an observed frame of the partner, after O
    predict = lambda w: model.predict(w, mask, steps=2, generator=torch.Generator().manual_seed(0))  # noqa: E731
    assert (predict(window)[:, 0, O:, 0] - predict(changed)[:, 0, O:, 0]).abs().max() > 1e-4


def test_counted_agents_are_the_delayed_target_or_every_agent():
    from kinpred.models.masks import counted_agents

    masks = torch.cat([delayed_masks(T, O, 3), observed_mask(T, O, A)[None]])
    assert counted_agents(masks).tolist() == [[True, False], [False, True], [True, True]]


@pytest.mark.parametrize("extra", [dict(mean_path_blocks=2), dict(SKIP), dict(mean_path_blocks=0, time_basis="frames")])
def test_idd_losses_ignore_the_partners_frames_after_its_delay(extra):
    """Under delayed coupling the prediction takes agent a from mask a's window only, so the partner's frames
    after its delay are in no loss (the mean path, the diffusion); under the plain mask they are."""
    torch.manual_seed(0)
    model = build_model("idd", IDDConfig.fast(**{**TINY, **extra}), D, SLICES, O, F)
    window = smooth_windows(4)
    changed = window.clone()
    changed[:, O + 3:, 1] += 1.0                        # agent 1 after O + 3 frames
    delayed = delayed_masks(T, O, 3)[:1].expand(4, T, A)  # agent 0 predicted, agent 1 observed 3 frames longer

    def losses(w, mask):
        torch.manual_seed(1)                            # the same diffusion step and noise, and running RMS
        step = copy.deepcopy(model).training_step(w, mask)
        return {name: float(value.detach()) for name, value in step.losses.items()}

    assert losses(window, delayed) == losses(changed, delayed)
    plain_losses, changed_losses = losses(window, plain(4)), losses(changed, plain(4))
    assert all(plain_losses[name] != changed_losses[name] for name in plain_losses)


@pytest.mark.parametrize("name,config,left", [
    ("idd", IDDConfig.fast(mean_path_blocks=2, **TINY), "zero_vel"),
    ("idd", IDDConfig.fast(mean_path_blocks=2, mean_prior="const_vel", **TINY), "const_vel"),
    ("idd", IDDConfig(**TINY), "zero_vel"),
    ("simlpe", SiMLPeConfig(blocks=2), "zero_vel")])
def test_ablated_network_leaves_the_fixed_prior_or_the_held_last_pose(name, config, left):
    torch.manual_seed(0)
    window, mask = torch.randn(3, T, A, D), plain(3)
    model = _trained_like(build_model(name, config, D, SLICES, O, F)).eval()
    baseline = build_model(left, None, D, SLICES, O, F).predict(window, mask, samples=2)
    assert (model.predict(window, mask, samples=2, steps=2) - baseline).abs().max() > 1e-3
    with network_ablated(model):
        torch.testing.assert_close(model.predict(window, mask, samples=2, steps=2), baseline)
    assert not model.ablate_network


def test_ablated_network_keeps_the_condition_skip():
    # with the output projection zeroed by hand the x0-prediction is the skip at every step: the ablation
    # must give the same prediction, whatever the network's weights
    torch.manual_seed(0)
    window, mask = torch.randn(3, T, A, D), plain(3)
    model = build_model("idd", IDDConfig(**SKIP, **TINY), D, SLICES, O, F).eval()
    torch.nn.init.normal_(model.denoiser.condition_skip_weight, std=0.1)
    skip_only = model.predict(window, mask, steps=3)
    _trained_like(model)
    with network_ablated(model):
        torch.testing.assert_close(model.predict(window, mask, steps=3), skip_only)


def test_condition_skip_needs_x0_prediction():
    with pytest.raises(KinpredError, match="condition_skip"):
        build_model("idd", IDDConfig(condition_skip=True, prediction="eps"), D, SLICES, O, F)
    assert "condition_skip" not in build_model("idd", IDDConfig(**TINY), D, SLICES, O, F).training_step(
        torch.randn(2, T, A, D), plain(2)).losses


def test_simlpe_starts_as_zero_velocity_and_overfits():
    torch.manual_seed(0)
    windows, mask = smooth_windows(4), plain(4)
    model = build_model("simlpe", SiMLPeConfig(blocks=4), D, SLICES, O, F)
    # zero-initialized output: the residual to the last observed frame is all there is
    zero_vel = build_model("zero_vel", None, D, SLICES, O, F).predict(windows, mask)
    torch.testing.assert_close(model.predict(windows, mask), zero_vel)
    initial, final = _train(model, windows, mask, ["prediction", "velocity"], steps=300, lr=3e-3)
    assert final < 0.1 * initial
    error = ((model.predict(windows, mask)[:, 0] - windows)[:, O:] ** 2).mean()
    assert error < 0.05 * ((zero_vel[:, 0] - windows)[:, O:] ** 2).mean()


def test_simlpe_supports_only_the_plain_mask():
    model = build_model("simlpe", SiMLPeConfig(blocks=2), D, SLICES, O, F)
    window = torch.randn(1, T, A, D)
    with pytest.raises(KinpredError):
        model.training_step(window, delayed_masks(T, O, 2)[:1])
    with pytest.raises(KinpredError):
        build_model("simlpe", SiMLPeConfig(), D, SLICES, observed=4, future=6)


@pytest.mark.parametrize("representation", ["position", "rotmat", "rot6d"])
def test_every_learned_model_runs_on_every_representation(representation):
    rep = get_representation(representation)
    window = torch.randn(2, T, A, rep.dim)
    mask = plain(2)
    configs = {"idd": IDDConfig.fast(**TINY), "simlpe": SiMLPeConfig(blocks=2)}
    for name, config in configs.items():
        model = build_model(name, config, rep.dim, rep.token_slices, O, F)
        step = model.training_step(window, mask)
        sum(step.losses.values()).backward()
        assert step.estimate.shape == window.shape
        assert model.eval().predict(window, mask, steps=2).shape == (2, 1, T, A, rep.dim)


def test_eps_prediction_estimate_is_not_amplified_at_high_t(monkeypatch):
    # at t = 49 of the cosine schedule x̂_0 = (x_t - √(1-ᾱ) ε̂) / √ᾱ multiplies ε̂'s error by ~1000; the estimate
    # handed to joint-space losses is x_0 - √(1-ᾱ)(ε̂ - ε), whose error is at most |ε̂ - ε|
    torch.manual_seed(0)
    model = _trained_like(build_model("idd", IDDConfig(**TINY), D, SLICES, O, F))
    window, mask = torch.randn(4, T, A, D), plain(4)
    monkeypatch.setattr(torch, "randint", lambda low, high, size, **kw: torch.full(size, high - 1))
    error = (model.training_step(window, mask).estimate - window)[:, O:].abs()
    assert 1e-3 < error.max() < 10.0


def test_a_partner_seen_longer_adds_nothing_to_the_residual_the_diffusion_models():
    """Under delayed coupling the partner's extra observed frames are copied, not predicted, and its frames
    after them are in no loss (the prediction takes each agent from its own target windows): the residual's
    running RMS must count only the target's unobserved entries. The mean path's output on the partner is
    arbitrary there (here: random weights) and must not leak in."""
    torch.manual_seed(0)
    window = torch.randn(4, T, A, D)
    mask = delayed_masks(T, O, 3)[:1].expand(4, T, A)   # agent 0 predicted, agent 1 seen 3 frames longer
    config = IDDConfig.fast(mean_path_blocks=2, mean_prior="const_vel", prior_velocity_decay=0.85,
                            **{**TINY, "dct_coefficients": 4})
    model = build_model("idd", config, D, SLICES, O, F).train()
    torch.nn.init.normal_(model.mean_path.fc_out.weight, std=0.5)
    with torch.no_grad():
        base = model._prepare(window, mask)[2]
    error = (window - base)[:, O:] ** 2                                  # (4, F, A, D)
    unobserved = (~mask[:, O:])[..., None].to(error.dtype)
    unobserved[:, :, 1] = 0.0                                            # the partner: no loss counts it
    count = unobserved.sum(0)
    expected = torch.where(count > 0, (0.99 + 0.01 * (error * unobserved).sum(0) / count.clamp_min(1)).sqrt(), 1.0)
    model.training_step(window, mask)
    torch.testing.assert_close(model.residual_rms, expected)
    assert torch.all(model.residual_rms[:, 1] == 1.0) and torch.all(model.residual_rms[:, 0] != 1.0)


def test_the_mean_paths_prior_runs_from_the_frames_every_agent_is_observed():
    """Under delayed coupling the Const-Vel prior of every agent extrapolates from the last frame all agents
    are observed (the partner's extra frames reach the mean path as input, not as a moved reference). The
    partner moves +1 per frame, then +3 from frame O + 1: its prior (the network ablated) keeps +1 from O − 1."""
    delay = 3
    window = torch.zeros(1, T, A, D)
    step = torch.ones(T)
    step[O + 1:] = 3.0
    window[0, :, 1, :] = torch.cumsum(step, 0)[:, None] - 1.0          # partner: frame t at t (t ≤ O), then + 3
    mask = delayed_masks(T, O, delay)[:1]                              # agent 0 predicted, agent 1 seen longer
    config = IDDConfig.fast(mean_path_blocks=2, mean_prior="const_vel", **{**TINY, "dct_coefficients": 4})
    model = build_model("idd", config, D, SLICES, O, F).eval()
    with network_ablated(model):
        prior = model.predict(window, mask, samples=1, steps=2)[0, 0, :, 1, 0]
    expected = window[0, :, 1, 0].clone()
    expected[O + delay:] = torch.arange(O + delay, T, dtype=expected.dtype)  # +1 per frame on from frame O − 1
    torch.testing.assert_close(prior, expected)
