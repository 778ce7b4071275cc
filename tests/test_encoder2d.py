"""The plain-torch 2D teacher: 224x224 in, 512x112x112 features and 10-class logits out; a local checkpoint file
starts it (and a missing one is an error, never a download); the adaptors' shapes."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from models.encoder2d import DomainAdaptor, Encoder2D, SemanticAdaptor


def test_shapes_and_a_training_step() -> None:
    torch.manual_seed(0)
    net = Encoder2D(width=16)  # a small width for the test; the pipeline uses 64 (ResNet-18 sized)
    rgb = torch.rand(2, 3, 224, 224)
    feats, logits = net(rgb)
    assert feats.shape == (2, 512, 112, 112) and logits.shape == (2, 10, 112, 112)
    target = torch.randint(0, 10, (2, 112, 112))
    loss = torch.nn.functional.cross_entropy(logits, target)
    loss.backward()
    assert all(p.grad is not None for p in net.parameters())
    z = DomainAdaptor(512, 16)(feats)
    assert z.shape == (2, 16, 112, 112)
    assert SemanticAdaptor(16)(torch.rand(2, 16, 223, 223)).shape == (2, 16, 112, 112)


def test_backbone_from_a_local_checkpoint(tmp_path: Path) -> None:
    torch.manual_seed(1)
    src = Encoder2D(width=16)
    state = {k: v for k, v in src.state_dict().items() if not k.startswith("seg.")}  # a backbone without the head
    torch.save({"state_dict": state}, tmp_path / "backbone.pt")
    dst = Encoder2D(width=16)
    missing = dst.load_backbone(tmp_path / "backbone.pt")
    assert missing == ["seg.bias", "seg.weight"]
    assert torch.equal(dst.stem[0].weight, src.stem[0].weight)
    with pytest.raises(FileNotFoundError, match="never downloaded"):
        dst.load_backbone(tmp_path / "nope.pt")
