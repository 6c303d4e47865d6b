"""Camera geometry: rays and projections agree with the episode renderer's convention."""

import numpy as np
import open3d as o3d
import torch
from omegaconf import OmegaConf

from intphys.shared.cameras import camera_centres, camera_rig, inside_image, pixel_grid, pixel_rays, project, ray_box

CAMS = OmegaConf.create({"target_m": [0.0, 0.0, 0.2], "radius_m": 1.0, "elevations_deg": [20, 45, 75],
                         "azimuths_deg": [0, 120, 240], "fov_deg": 50})


def rig(res=16):
    K, E = camera_rig(CAMS, 3, res)
    return torch.tensor(K, dtype=torch.float32), torch.tensor(E, dtype=torch.float32)


def test_pixel_rays_match_open3d_raycaster():
    K, E = rig()
    uv = pixel_grid(16, 16)                                       # (H*W, 2)
    o, d = pixel_rays(K, E, uv.expand(3, -1, -1))                 # (V, H*W, 3)
    assert o.shape == d.shape == (3, 256, 3)
    for v in range(3):
        ref = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
            o3d.core.Tensor(K[v].double().numpy()), o3d.core.Tensor(E[v].double().numpy()), 16, 16).numpy()
        ref = ref.reshape(-1, 6)
        ref_d = ref[:, 3:] / np.linalg.norm(ref[:, 3:], axis=-1, keepdims=True)
        np.testing.assert_allclose(o[v].numpy(), ref[:, :3], atol=1e-5)
        np.testing.assert_allclose(d[v].numpy(), ref_d, atol=1e-5)


def test_projection_inverts_rays_and_flags_points_behind():
    K, E = rig()
    uv = torch.rand(3, 50, 2) * 16
    o, d = pixel_rays(K, E, uv)
    x = o + 0.7 * d                                                # (V, R, 3), each seen by its own view
    for v in range(3):
        uv_back, z = project(x[v][None], K[None], E[None])         # (1, V, R, 2), (1, V, R)
        assert uv_back.shape == (1, 3, 50, 2) and z.shape == (1, 3, 50)
        torch.testing.assert_close(uv_back[0, v], uv[v], atol=1e-3, rtol=0)
        assert inside_image(uv_back, z, 16, 16)[0, v].all()
    behind = camera_centres(E)[0] - 0.5 * (torch.tensor([0.0, 0.0, 0.2]) - camera_centres(E)[0])
    uvb, zb = project(behind.view(1, 1, 3), K[None], E[None])
    assert zb[0, 0, 0] < 0 and not inside_image(uvb, zb, 16, 16)[0, 0, 0]
    assert torch.isfinite(uvb).all()


def test_ray_box_hits_misses_and_starts_inside():
    lo, hi = torch.tensor([-1.0, -1.0, -1.0]), torch.tensor([1.0, 1.0, 1.0])
    o = torch.tensor([[-3.0, 0, 0], [-3.0, 5, 0], [0.0, 0, 0], [0.0, 0, 3]])
    d = torch.tensor([[1.0, 0, 0], [1.0, 0, 0], [0.0, 0, 1], [0.0, 0, 1]])
    near, far, hit = ray_box(o, d, lo, hi)
    assert hit.tolist() == [True, False, True, False]
    torch.testing.assert_close(near, torch.tensor([2.0, 0.0, 0.0, 0.0]))
    torch.testing.assert_close(far, torch.tensor([4.0, 0.0, 1.0, 0.0]))
