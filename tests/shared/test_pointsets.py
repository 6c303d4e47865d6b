"""Chamfer, EMD and spacing loss against naive reference code (double loops, brute force)."""

from __future__ import annotations

import itertools
import math

import pytest
import torch

from intphys.shared.pointsets import chamfer_distance, emd, spacing_loss


def naive_chamfer(x, y):
    def one_way(a, b):
        total = 0.0
        for p in a:
            total += min(math.dist(p, q) for q in b)
        return total / len(a)

    x, y = x.tolist(), y.tolist()
    return 0.5 * (one_way(x, y) + one_way(y, x))


def naive_spacing(x, d_min):
    pts = x.tolist()
    total = 0.0
    for i, p in enumerate(pts):
        for j, q in enumerate(pts):
            if i != j:
                total += max(0.0, d_min - math.dist(p, q))
    return total / len(pts) if pts else 0.0


def brute_emd(x, y):
    best = math.inf
    for perm in itertools.permutations(range(len(y))):
        best = min(best, sum(math.dist(x[i].tolist(), y[j].tolist()) for i, j in enumerate(perm)) / len(x))
    return best


@pytest.mark.parametrize("n,k", [(1, 1), (1, 7), (9, 1), (13, 8), (40, 55)])
def test_chamfer_matches_double_loop(n, k):
    g = torch.Generator().manual_seed(n * 100 + k)
    x, y = torch.rand(n, 3, generator=g), torch.rand(k, 3, generator=g)
    assert chamfer_distance(x, y).item() == pytest.approx(naive_chamfer(x, y), rel=1e-5, abs=1e-7)


def test_chamfer_symmetric_zero_on_identity_and_permutation():
    x = torch.rand(20, 3)
    y = torch.rand(15, 3)
    assert chamfer_distance(x, y).item() == pytest.approx(chamfer_distance(y, x).item())
    assert chamfer_distance(x, x[torch.randperm(20)]).item() == pytest.approx(0.0, abs=1e-7)


def test_chamfer_empty_clouds():
    e = torch.zeros(0, 3)
    assert chamfer_distance(e, e).item() == 0.0
    with pytest.raises(ValueError, match="empty"):
        chamfer_distance(e, torch.rand(3, 3))
    with pytest.raises(ValueError, match="empty"):
        chamfer_distance(torch.rand(3, 3), e)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        chamfer_distance(torch.rand(3, 2), torch.rand(3, 2))


def test_chamfer_gradient_finite_with_coincident_points():
    x = torch.zeros(4, 3, requires_grad=True)
    y = torch.zeros(3, 3)
    chamfer_distance(x, y).backward()
    assert torch.isfinite(x.grad).all()
    x2 = torch.rand(6, 3, requires_grad=True)
    chamfer_distance(x2, torch.rand(5, 3)).backward()
    assert torch.isfinite(x2.grad).all() and x2.grad.abs().sum() > 0


@pytest.mark.parametrize("n", [1, 2, 5, 6])
def test_emd_matches_brute_force(n):
    g = torch.Generator().manual_seed(n)
    x, y = torch.rand(n, 3, generator=g), torch.rand(n, 3, generator=g)
    assert emd(x, y).item() == pytest.approx(brute_emd(x, y), rel=1e-5)


def test_emd_properties():
    x = torch.rand(30, 3)
    assert emd(x, x[torch.randperm(30)]).item() == pytest.approx(0.0, abs=1e-6)
    y = torch.rand(30, 3)
    assert emd(x, y).item() == pytest.approx(emd(y, x).item(), rel=1e-5)
    assert emd(x, y).item() >= chamfer_distance(x, y).item() - 1e-6   # matching is constrained
    assert emd(torch.zeros(0, 3), torch.zeros(0, 3)).item() == 0.0
    with pytest.raises(ValueError, match="empty"):
        emd(torch.zeros(0, 3), y)
    # Unequal sizes: a partial matching of min(N, K) pairs.
    assert emd(x[:1], x).item() == pytest.approx(0.0, abs=1e-6)
    xg = torch.rand(5, 3, requires_grad=True)
    emd(xg, torch.rand(5, 3)).backward()
    assert torch.isfinite(xg.grad).all()


@pytest.mark.parametrize("n", [0, 1, 2, 10, 60])
def test_spacing_matches_double_loop(n):
    g = torch.Generator().manual_seed(n)
    x = torch.rand(n, 3, generator=g) * 0.3
    assert spacing_loss(x, 0.1).item() == pytest.approx(naive_spacing(x, 0.1), rel=1e-5, abs=1e-7)


def test_spacing_coincident_points_and_gradient():
    x = torch.zeros(3, 3)
    # Every ordered pair is at distance 0: 3 points x 2 partners x d_min / 3 points.
    assert spacing_loss(x, 0.08).item() == pytest.approx(2 * 0.08)
    far = torch.tensor([[0.0, 0, 0], [1.0, 0, 0]])
    assert spacing_loss(far, 0.08).item() == 0.0
    xg = (torch.rand(8, 3) * 0.05).requires_grad_()
    spacing_loss(xg, 0.08).backward()
    assert torch.isfinite(xg.grad).all() and xg.grad.abs().sum() > 0


