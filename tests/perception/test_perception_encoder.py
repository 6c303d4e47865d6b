"""The ResNet-34 pyramid encoder and its local-weights loading path."""

import pytest
import torch
import torchvision

from intphys.perception.encoder import EncoderWeightsError, PyramidEncoder


@pytest.mark.parametrize("n_layers,channels", [(4, 512), (3, 256), (1, 64)])
def test_pyramid_shapes(n_layers, channels):
    enc = PyramidEncoder("resnet34", n_layers=n_layers)
    f = enc(torch.rand(2, 3, 32, 48))
    assert enc.out_channels == channels and f.shape == (2, channels, 16, 24)
    with pytest.raises(ValueError, match=r"\(N, 3, H, W\)"):
        enc(torch.rand(2, 4, 32, 32))


def fake_imagenet_file(tmp_path, seed=0):
    """A torchvision ResNet-34 state_dict with recognisable random values (no download)."""
    torch.manual_seed(seed)
    net = torchvision.models.resnet34(weights=None)
    for p in net.parameters():
        p.data.normal_()
    path = tmp_path / "resnet34-fake.pth"
    torch.save(net.state_dict(), path)
    return path, net.state_dict()


def test_weights_load_from_local_file(tmp_path):
    path, state = fake_imagenet_file(tmp_path)
    enc = PyramidEncoder("resnet34", weights=str(path))
    torch.testing.assert_close(enc.stem[0].weight, state["conv1.weight"])
    torch.testing.assert_close(enc.stages[2][0].conv1.weight, state["layer3.0.conv1.weight"])
    # {"state_dict": ...} wrappers are accepted too.
    torch.save({"state_dict": state}, tmp_path / "wrapped.pth")
    enc2 = PyramidEncoder("resnet34", weights=str(tmp_path / "wrapped.pth"))
    torch.testing.assert_close(enc2.stem[0].weight, state["conv1.weight"])


def test_weights_errors(tmp_path):
    with pytest.raises(EncoderWeightsError, match="not found"):
        PyramidEncoder(weights=str(tmp_path / "missing.pth"))
    _, state = fake_imagenet_file(tmp_path)
    bad = dict(state)
    bad["conv1.weight"] = torch.zeros(64, 3, 3, 3)
    torch.save(bad, tmp_path / "wrong_shape.pth")
    with pytest.raises(EncoderWeightsError, match=r"shape mismatch.*conv1.weight"):
        PyramidEncoder(weights=str(tmp_path / "wrong_shape.pth"))
    r18 = torchvision.models.resnet18(weights=None).state_dict()
    torch.save(r18, tmp_path / "resnet18.pth")
    with pytest.raises(EncoderWeightsError):   # ResNet-18 weights do not fit a ResNet-34
        PyramidEncoder("resnet34", weights=str(tmp_path / "resnet18.pth"))
    partial = {k: v for k, v in state.items() if not k.startswith("layer2")}
    torch.save(partial, tmp_path / "partial.pth")
    with pytest.raises(EncoderWeightsError, match="lack"):
        PyramidEncoder(weights=str(tmp_path / "partial.pth"))
    (tmp_path / "junk.pth").write_text("not a checkpoint")
    with pytest.raises(EncoderWeightsError, match="cannot read"):
        PyramidEncoder(weights=str(tmp_path / "junk.pth"))


def test_weights_path_through_the_config(make_cfg, tmp_path):
    from intphys.perception.stage import build_parts

    path, state = fake_imagenet_file(tmp_path)
    enc, field, renderer = build_parts(make_cfg([f"perception.encoder.weights={path}"]))
    torch.testing.assert_close(enc.stem[0].weight, state["conv1.weight"])
    with pytest.raises(EncoderWeightsError, match="not found"):
        build_parts(make_cfg([f"paths.encoder_weights={tmp_path / 'nope.pth'}"]))
    default, _, _ = build_parts(make_cfg())          # default: random init, nothing downloaded
    assert not torch.equal(default.stem[0].weight, state["conv1.weight"])
