"""Cameras and renderer agree: ground-truth particles projected into each view land
on pixels whose mask is their class (for particles the depth map says are visible)."""

import numpy as np
import pytest
import torch

from intphys.generate.episodes import generate_dataset
from intphys.shared.cameras import intrinsics, look_at
from intphys.shared.cameras import project as project_batched
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import read_episode


def project(points: np.ndarray, K: np.ndarray, E: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One view, numpy in and out: uv (N, 2), z (N,) via the batched torch projection."""
    def t(a) -> torch.Tensor:
        return torch.as_tensor(np.asarray(a), dtype=torch.float64)

    uv, z = project_batched(t(points)[None], t(K)[None, None], t(E)[None, None])
    return uv[0, 0].numpy(), z[0, 0].numpy()


def test_look_at_puts_the_target_on_the_optical_axis():
    E = look_at(np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.0, 0.5]))
    uv, z = project(np.array([[0.0, 0.0, 0.5]]), intrinsics(60, 64, 64), E)
    np.testing.assert_allclose(uv, [[32, 32]], atol=1e-9)
    assert z[0] == pytest.approx(np.linalg.norm([1.0, 2.0, 2.5]))
    np.testing.assert_allclose(E[:3, :3] @ E[:3, :3].T, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("scenario", ["fluid_pour", "fluid_cube_shake", "granular_push"])
def test_projected_particles_hit_their_class(make_cfg, scenario):
    cfg = make_cfg([f"scenario={scenario}", "generate.engine=analytic", "scale.resolution=64"])
    generate_dataset(cfg)
    ep = read_episode(DatasetIndex.from_config(cfg).episode_paths("train")[0])
    size = ep.attrs["sim"]["particle_size_m"]
    hits = visible = 0
    for t in (0, ep.n_frames - 1):
        for v in range(ep.intrinsics.shape[0]):
            uv, z = project(ep.positions[t], ep.intrinsics[v], ep.extrinsics[v])
            px = np.floor(uv).astype(int)
            inside = (px >= 0).all(1) & (px < 64).all(1) & (z > 0)
            u, w = px[inside, 0], px[inside, 1]
            d = ep.depth[t, v, w, u]
            vis = (d > 0) & (np.abs(d - z[inside]) < 1.0 * size)
            hits += int((ep.masks[t, v, w, u][vis] == ep.class_id[inside][vis]).sum())
            visible += int(vis.sum())
    assert visible > 50
    assert hits / visible > 0.9
