"""Lift geometry: frustum pixels and their ego-frame positions, through a real augmentation."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from dualcross.geometry import apply, camera_rotation, invert, project, transform_matrix
from dualcross.model.lift import frustum_to_ego, make_frustum

NATIVE_K = np.array([[1266.0, 0.0, 816.0], [0.0, 1266.0, 491.0], [0.0, 0.0, 1.0]])


def augmentation(scale: float, crop: tuple[float, float], flip_width: int | None,
                 angle_deg: float, final_dim: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """post_rot (3, 3) and post_tran (3,) of resize -> crop -> flip -> rotate about the centre,
    in the pixel-centre convention: aug_uvd = post_rot @ native_uvd + post_tran."""
    rot, tran = np.eye(2), np.zeros(2)

    def then(a: np.ndarray, b: np.ndarray) -> None:
        nonlocal rot, tran
        rot, tran = a @ rot, a @ tran + b

    then(scale * np.eye(2), np.full(2, 0.5 * scale - 0.5))       # resize, pixel centres
    then(np.eye(2), -np.asarray(crop, dtype=float))              # crop at (x0, y0)
    if flip_width is not None:
        then(np.diag([-1.0, 1.0]), np.array([flip_width - 1.0, 0.0]))
    height, width = final_dim
    centre = np.array([(width - 1) / 2, (height - 1) / 2])
    a = np.deg2rad(angle_deg)
    r = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    then(r, centre - r @ centre)
    post_rot, post_tran = np.eye(3), np.zeros(3)
    post_rot[:2, :2], post_tran[:2] = rot, tran
    return post_rot, post_tran


def rig(yaw_deg: float, translation: tuple[float, float, float]) -> np.ndarray:
    return transform_matrix(translation, camera_rotation(np.deg2rad(yaw_deg)))


def as_batch(*arrays: np.ndarray, dtype=torch.float64) -> list[torch.Tensor]:
    """Each array gets a (B=1, N=1) prefix."""
    return [torch.tensor(a, dtype=dtype)[None, None] for a in arrays]


def test_make_frustum_cell_centres_and_planes():
    frustum = make_frustum((16, 24), 8, (4.0, 7.0, 1.0))
    assert frustum.shape == (3, 2, 3, 3) and frustum.dtype == torch.float32
    # Cell (r, c) covers pixels [8c, 8c + 8): its centre is 8c + 3.5 in the pixel-centre convention.
    assert torch.equal(frustum[0, 0, :, 0], torch.tensor([3.5, 11.5, 19.5]))
    assert torch.equal(frustum[0, :, 0, 1], torch.tensor([3.5, 11.5]))
    assert torch.equal(frustum[:, 0, 0, 2], torch.tensor([4.0, 5.0, 6.0]))
    assert torch.equal(frustum[2, 1, 2], torch.tensor([19.5, 11.5, 6.0]))
    with pytest.raises(ValueError):
        make_frustum((17, 24), 8, (4.0, 7.0, 1.0))


@pytest.mark.parametrize("flip", [False, True])
def test_known_ego_point_through_augmentation_round_trips(flip: bool):
    final_dim = (128, 352)
    ego_T_cam = rig(-55.0, (1.2, -0.5, 1.5))
    post_rot, post_tran = augmentation(0.22, (3.0, 48.0), 352 if flip else None, 5.4, final_dim)
    # Points in front of a right-front camera (yaw -55 deg), 5 to 40 m away.
    ego_points = np.array([[10.0, -12.0, 0.3], [3.0, -6.0, 1.0], [25.0, -30.0, -0.5]])
    uvd = project(NATIVE_K, apply(invert(ego_T_cam), ego_points))                    # (P, 3)
    aug_uvd = uvd @ post_rot.T + post_tran
    assert (aug_uvd[:, 2] > 0).all()
    frustum = torch.tensor(aug_uvd).view(-1, 1, 1, 3)                              # (P, 1, 1, 3)
    intrinsics, cam, rot, tran = as_batch(NATIVE_K, ego_T_cam, post_rot, post_tran)
    ego = frustum_to_ego(frustum, intrinsics, cam, rot, tran)
    assert ego.shape == (1, 1, 3, 1, 1, 3)
    np.testing.assert_allclose(ego.view(-1, 3).numpy(), ego_points, atol=1e-9)


def test_frustum_points_project_back_onto_their_pixels():
    final_dim, stride, dbound = (128, 352), 8, (4.0, 45.0, 1.0)
    ego_T_cam = rig(110.0, (0.5, 0.9, 1.6))
    post_rot, post_tran = augmentation(0.25, (20.0, 60.0), 352, -3.0, final_dim)
    frustum = make_frustum(final_dim, stride, dbound)                              # (41, 16, 44, 3)
    tensors = as_batch(NATIVE_K, ego_T_cam, post_rot, post_tran, dtype=torch.float32)
    ego = frustum_to_ego(frustum, *tensors)
    assert ego.shape == (1, 1, 41, 16, 44, 3) and ego.dtype == torch.float32
    uvd = project(NATIVE_K, apply(invert(ego_T_cam), ego.view(-1, 3).double().numpy()))
    aug_uvd = uvd @ post_rot.T + post_tran
    np.testing.assert_allclose(aug_uvd, frustum.view(-1, 3).double().numpy(), atol=2e-3)


def test_point_straight_ahead_of_front_camera():
    # Front camera 1.5 m ahead of the ego origin, 1.5 m up, looking along ego +x.
    ego_T_cam = rig(0.0, (1.5, 0.0, 1.5))
    k = np.array([[1000.0, 0.0, 800.0], [0.0, 1000.0, 450.0], [0.0, 0.0, 1.0]])
    # 10 m straight ahead -> the principal point; 1 m left and 1 m down of it -> 100 px left, 100 px down.
    ego_points = np.array([[11.5, 0.0, 1.5], [11.5, 1.0, 0.5]])
    np.testing.assert_allclose(project(k, apply(invert(ego_T_cam), ego_points)),
                               [[800.0, 450.0, 10.0], [700.0, 550.0, 10.0]], atol=1e-9)
    frustum = torch.tensor([[800.0, 450.0, 10.0], [700.0, 550.0, 10.0]]).view(2, 1, 1, 3)
    intrinsics, cam, rot, tran = as_batch(k, ego_T_cam, np.eye(3), np.zeros(3))
    ego = frustum_to_ego(frustum, intrinsics, cam, rot, tran)
    np.testing.assert_allclose(ego.view(-1, 3).numpy(), ego_points, atol=1e-9)
    # After a resize by 0.22 the same rays sit at (u + 0.5) * 0.22 - 0.5.
    rot, tran = as_batch(*augmentation(0.22, (0.0, 0.0), None, 0.0, (198, 352)))
    resized = torch.tensor([[175.61, 98.61, 10.0], [153.61, 120.61, 10.0]], dtype=torch.float64)
    resized = resized.view(2, 1, 1, 3)
    ego = frustum_to_ego(resized, intrinsics, cam, rot, tran)
    np.testing.assert_allclose(ego.view(-1, 3).numpy(), ego_points, atol=1e-9)


def test_batch_and_cameras_are_independent():
    frustum = make_frustum((16, 24), 8, (4.0, 6.0, 1.0)).double()
    cams = [rig(0.0, (1.5, 0.0, 1.5)), rig(180.0, (-1.0, 0.0, 1.5))]
    ks = [NATIVE_K, NATIVE_K * np.array([[0.5], [0.5], [1.0]])]
    intrinsics = torch.tensor(np.stack(ks))[None].repeat(2, 1, 1, 1)             # (2, 2, 3, 3)
    ego_T_cam = torch.tensor(np.stack(cams))[None].repeat(2, 1, 1, 1)            # (2, 2, 4, 4)
    post_rot = torch.eye(3, dtype=torch.float64).expand(2, 2, 3, 3).clone()
    post_tran = torch.zeros(2, 2, 3, dtype=torch.float64)
    post_tran[1, 0, 0] = 7.0   # only sample 1, camera 0 is shifted
    ego = frustum_to_ego(frustum, intrinsics, ego_T_cam, post_rot, post_tran)
    assert ego.shape == (2, 2, 2, 2, 3, 3)
    assert torch.allclose(ego[0, 1], ego[1, 1]) and not torch.allclose(ego[0, 0], ego[1, 0])
    assert (ego[0, 0, ..., 0] > 1.5).all() and (ego[0, 1, ..., 0] < -1.0).all()   # front vs back
    single = frustum_to_ego(frustum, intrinsics[1:, :1], ego_T_cam[1:, :1], post_rot[1:, :1],
                            post_tran[1:, :1])
    assert torch.allclose(single[0, 0], ego[1, 0])
