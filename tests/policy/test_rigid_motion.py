"""Rigid-motion samples (trajectory_representation="rigid"): known answers, round trips, the policy path."""

import numpy as np
import pytest
import torch

from lerobot_particle import geometry as g
from lerobot_particle.policy import rigid_motion as rm


def _rigid_track(rng, T=30, N=25):
    cloud = rng.normal(scale=0.04, size=(N, 3)) + [0.2, -0.1, 0.05]
    angles = np.linspace(0, 2.2, T)
    axis = np.array([0.3, 1.0, 0.1])
    R = np.stack([g.axis_angle_matrix(axis, a) for a in angles])
    d = np.linspace(0, 1, T)[:, None] * [-0.15, 0.05, 0.1]
    c = cloud.mean(axis=0)
    return np.einsum("tij,nj->tni", R, cloud - c) + c + d[:, None], R, d


def test_kabsch_and_6d_recover_known_rotations():
    rng = np.random.default_rng(0)
    track, R, _ = _rigid_track(rng)
    t = torch.as_tensor(track)
    est = rm.kabsch_rotations(t[:1].expand_as(t), t)
    torch.testing.assert_close(est, torch.as_tensor(R), atol=1e-9, rtol=0)
    six = torch.cat([est[..., :, 0], est[..., :, 1]], dim=-1)
    torch.testing.assert_close(rm.rotation_from_6d(six), est, atol=1e-9, rtol=0)
    # Gram-Schmidt turns any two non-parallel columns into a proper rotation
    Q = rm.rotation_from_6d(torch.as_tensor(rng.normal(size=(50, 6))))
    torch.testing.assert_close(Q @ Q.transpose(-1, -2), torch.eye(3, dtype=Q.dtype).expand(50, 3, 3), atol=1e-9, rtol=0)
    assert torch.allclose(torch.linalg.det(Q), torch.ones(50, dtype=Q.dtype))


def test_motion_round_trip_rebuilds_a_rigid_track_from_its_first_cloud():
    rng = np.random.default_rng(1)
    track, _, d = _rigid_track(rng)
    scale = torch.tensor([0.5, 0.4, 0.3], dtype=torch.float64)
    motion = rm.motion_from_track(torch.as_tensor(track)[None], scale)
    assert motion.shape == (1, rm.RIGID_CHANNELS, 1, 30)
    np.testing.assert_allclose(motion[0, :3, 0].T.numpy() * scale.numpy(), d, atol=1e-12)
    rebuilt = rm.track_from_motion(motion, scale, torch.as_tensor(track[:1]))[0].numpy()
    np.testing.assert_allclose(rebuilt, track, atol=1e-9)
    # any sample, even noise, gives a rigid track that starts exactly on the observed cloud
    noisy = rm.track_from_motion(torch.randn(2, 9, 1, 30, dtype=torch.float64), scale, torch.as_tensor(track[:1]).repeat(2, 1, 1))
    np.testing.assert_allclose(noisy[:, 0].numpy(), np.repeat(track[:1], 2, 0), atol=1e-12)
    for k in (0, 1):
        P = g.poses_from_track(noisy[k].numpy(), "first")
        np.testing.assert_allclose(g.apply_poses(noisy[k, 0].numpy(), P), noisy[k].numpy(), atol=1e-9)


def test_a_rigid_policy_trains_and_plans_rigid_candidates(tiny_meta):
    from policy_helpers import make_tiny_policy
    from test_policy import _batch

    from lerobot_particle.policy import ParticlePolicyError

    policy = make_tiny_policy(tiny_meta, trajectory_representation="rigid", num_candidates=3)
    policy.train()
    loss, _ = policy.forward(_batch(tiny_meta, (0, 1, 2)))
    loss.backward()
    assert torch.isfinite(loss)
    policy.eval()
    batch = _batch(tiny_meta, (3,))
    moving, target = batch["observation.particles.bottle"], batch["observation.particles.cup"]
    tracks = policy.generate_tracks(moving, target, batch["task"], 3, generator=torch.Generator().manual_seed(0))
    assert tracks.shape == (1, 3, 100, 25, 3)
    torch.testing.assert_close(tracks[0, :, 0], moving.expand(3, 25, 3).to(tracks), atol=1e-5, rtol=0)
    # rigid: pairwise distances inside the cloud never change
    dist = torch.cdist(tracks[0], tracks[0])
    torch.testing.assert_close(dist, dist[:, :1].expand_as(dist), atol=1e-4, rtol=0)
    plan = policy.plan(moving + 0.3, target + 0.3, batch["task"], generator=torch.Generator().manual_seed(0))[0]
    assert np.isfinite(plan.actions).all()
    with pytest.raises(ParticlePolicyError, match="unet1d"):
        make_tiny_policy(tiny_meta, trajectory_representation="rigid", backbone="unet2d")


def test_the_rigid_translation_scale_sets_the_sample_units_and_refuses_what_it_cannot_hold(tiny_meta):
    from policy_helpers import make_tiny_policy
    from test_policy import _batch

    from lerobot_particle.policy import ParticleDiffusionConfig, ParticlePolicyError

    batch = _batch(tiny_meta, (0, 1, 2))
    track = batch["action"].double()
    centroid = track.mean(dim=2)
    displacement = (centroid - centroid[:, :1]).abs().amax(dim=(0, 1))  # metres per axis, the batch's largest
    policy = make_tiny_policy(tiny_meta, trajectory_representation="rigid", augment=False)
    policy._check_rigid_reach(track)  # the data fits
    sample = rm.motion_from_track(track, policy._translation_scale(track))
    scale = torch.as_tensor(policy.config.rigid_translation_scale_m, dtype=torch.float64)
    torch.testing.assert_close(sample[:, :3].abs().amax(dim=(0, 2, 3)), displacement / scale)
    # a scale under the data's displacement would have sampling clamp it: refused, with the value to pass
    small = tuple(float(v) for v in (displacement / 2).clamp(min=1e-3))
    tight = make_tiny_policy(tiny_meta, trajectory_representation="rigid", augment=False, rigid_translation_scale_m=small)
    with pytest.raises(ParticlePolicyError, match=r"--policy.rigid_translation_scale_m='\["):
        tight.train()
        tight.forward(batch)
    for bad in ((0.5, 0.5), (0.5, -0.1, 0.2), (0.5, float("nan"), 0.2)):
        with pytest.raises(ParticlePolicyError, match="rigid_translation_scale_m"):
            ParticleDiffusionConfig(device="cpu", rigid_translation_scale_m=bad)


def test_each_training_track_is_checked_for_reach_once(tiny_meta, monkeypatch):
    """The reach check runs on the tracks a batch's ``index`` has not shown before; a new track
    beyond the clip range is still refused."""
    from policy_helpers import make_tiny_policy
    from test_policy import _batch

    from lerobot_particle.policy import ParticlePolicyError

    policy = make_tiny_policy(tiny_meta, trajectory_representation="rigid", augment=False)
    checked = []
    reference_displacements = rm.reference_displacements
    monkeypatch.setattr(rm, "reference_displacements", lambda track, *a: checked.append(len(track))
                        or reference_displacements(track, *a))
    track = _batch(tiny_meta, (0, 1, 2))["action"].double()
    policy._check_rigid_reach(track, torch.tensor([0, 1, 2]))
    policy._check_rigid_reach(track, torch.tensor([2, 1, 0]))  # all seen: not checked again
    policy._check_rigid_reach(track[:2], torch.tensor([1, 7]))  # one new track
    assert checked == [3, 1]
    far = track.clone()
    far[:, 1:] += 10.0  # metres: no scale holds it
    with pytest.raises(ParticlePolicyError, match="rigid_translation_scale_m"):
        policy._check_rigid_reach(far[:1], torch.tensor([8]))
    with pytest.raises(ParticlePolicyError, match="rigid_translation_scale_m"):  # a refused track is not remembered
        policy._check_rigid_reach(far[:1], torch.tensor([8]))


def _rotation_to(direction):
    """A rotation taking +z to the unit vector ``direction``."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, direction)
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3)
    return g.axis_angle_matrix(v, float(np.arccos(np.clip(z @ direction, -1, 1))))


@pytest.mark.parametrize("tilt_deg", [0.0, 40.0, 125.0])
def test_the_axis_reference_is_on_a_half_seen_cylinder_s_axis_in_any_orientation(tilt_deg):
    from lerobot_particle.geometry.synthetic import cylinder_surface_points

    rng = np.random.default_rng(2)
    r, h = 0.035, 0.20
    local = cylinder_surface_points(25, rng, radius_m=r, height_m=h, front_only=True)  # the half facing -y
    axis = np.array([np.sin(np.radians(tilt_deg)), 0.0, np.cos(np.radians(tilt_deg))])
    Rw = _rotation_to(axis)
    base = np.array([0.3, -0.2, 0.1])
    cloud = local @ Rw.T + base
    p = rm.reference_points(torch.as_tensor(cloud)[None], "axis")[0].numpy()
    off = p - base
    across = off - (off @ axis) * axis
    # on the axis (to the millimetre: 25 points' principal direction is not exactly the axis) ...
    assert np.linalg.norm(across) < 2e-3
    np.testing.assert_allclose(off @ axis, local[:, 2].mean(), atol=2e-3)  # ... level with the centroid
    centroid = rm.reference_points(torch.as_tensor(cloud)[None], "centroid")[0].numpy()
    c_off = centroid - base
    assert np.linalg.norm(c_off - (c_off @ axis) * axis) > 0.5 * 2 * r / np.pi  # the centroid is not (2r/pi)


def test_a_flat_cloud_keeps_its_centroid_as_the_axis_reference():
    rng = np.random.default_rng(3)
    flat = np.c_[rng.uniform(-0.05, 0.05, 25), np.zeros(25), rng.uniform(0, 0.2, 25)]  # a wall, no curvature
    flat[:, 1] += rng.normal(scale=1e-4, size=25)
    cloud = torch.as_tensor(flat)[None]
    torch.testing.assert_close(rm.reference_points(cloud, "axis"), cloud.mean(dim=1))
    with pytest.raises(Exception, match="expected one of"):
        rm.reference_points(cloud, "tip")


def test_motion_round_trip_about_the_axis_reference():
    from lerobot_particle.geometry.synthetic import cylinder_surface_points

    rng = np.random.default_rng(4)
    cloud = cylinder_surface_points(25, rng, radius_m=0.035, height_m=0.2, base=(0.1, 0.2, 0.0), front_only=True)
    T = 30
    R = np.stack([g.axis_angle_matrix([0.2, 1.0, 0.0], a) for a in np.linspace(0, 2.2, T)])
    axis_point = rm.reference_points(torch.as_tensor(cloud)[None], "axis")[0].numpy()
    assert np.linalg.norm(axis_point[:2] - [0.1, 0.2]) < 2e-3
    d = np.linspace(0, 1, T)[:, None] * [-0.15, 0.05, 0.1]
    track = np.einsum("tij,nj->tni", R, cloud - axis_point) + axis_point + d[:, None]
    scale = torch.tensor([0.5, 0.5, 0.2], dtype=torch.float64)
    motion = rm.motion_from_track(torch.as_tensor(track)[None], scale, "axis")
    # the sample holds the displacement of the point on the axis, not of the visible centroid
    np.testing.assert_allclose(motion[0, :3, 0].T.numpy() * scale.numpy(), d, atol=1e-9)
    rebuilt = rm.track_from_motion(motion, scale, torch.as_tensor(track[:1]), "axis")[0].numpy()
    np.testing.assert_allclose(rebuilt, track, atol=1e-9)
    # about the centroid the same track needs another displacement, and rebuilds the same
    by_centroid = rm.motion_from_track(torch.as_tensor(track)[None], scale, "centroid")
    assert not np.allclose(by_centroid[0, :3].numpy(), motion[0, :3].numpy(), atol=1e-3)
    np.testing.assert_allclose(rm.track_from_motion(by_centroid, scale, torch.as_tensor(track[:1]))[0].numpy(), track,
                               atol=1e-9)


@pytest.mark.parametrize("reference", ["axis", "axis_middle"])
def test_a_policy_with_an_axis_reference_trains_and_plans_rigid_candidates(tiny_meta, reference):
    from policy_helpers import make_tiny_policy
    from test_policy import _batch

    from lerobot_particle.policy import ParticleDiffusionConfig, ParticlePolicyError

    policy = make_tiny_policy(tiny_meta, trajectory_representation="rigid", rigid_reference=reference, num_candidates=3)
    assert policy.config.rigid_reference_point == reference
    policy.train()
    loss, _ = policy.forward(_batch(tiny_meta, (0, 1, 2)))
    assert torch.isfinite(loss)
    policy.eval()
    batch = _batch(tiny_meta, (3,))
    moving, target = batch["observation.particles.bottle"], batch["observation.particles.cup"]
    tracks = policy.generate_tracks(moving, target, batch["task"], 3, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(tracks[0, :, 0], moving.expand(3, 25, 3).to(tracks), atol=1e-5, rtol=0)
    dist = torch.cdist(tracks[0], tracks[0])
    torch.testing.assert_close(dist, dist[:, :1].expand_as(dist), atol=1e-4, rtol=0)
    assert ParticleDiffusionConfig(device="cpu").rigid_reference_point == "centroid"  # unset: every older checkpoint's
    with pytest.raises(ParticlePolicyError, match="rigid_reference"):
        ParticleDiffusionConfig(device="cpu", rigid_reference="tip")


@pytest.mark.parametrize("tilt_deg", [0.0, 125.0])
def test_the_axis_middle_is_halfway_along_a_cylinder_whatever_part_of_it_the_points_crowd(tilt_deg):
    from lerobot_particle.geometry.synthetic import cylinder_surface_points

    rng = np.random.default_rng(5)
    r, h = 0.035, 0.20
    local = cylinder_surface_points(80, rng, radius_m=r, height_m=h, front_only=True)
    # keep both ends and crowd the lower part: the centroid sinks, the middle of the extent does not
    order = np.argsort(local[:, 2])
    keep = np.r_[order[:2], order[-2:], [i for i in order[2:-2] if local[i, 2] < 0.6 * h][:30]]
    local = local[keep]
    axis = np.array([np.sin(np.radians(tilt_deg)), 0.0, np.cos(np.radians(tilt_deg))])
    base = np.array([0.3, -0.2, 0.1])
    cloud = torch.as_tensor(local @ _rotation_to(axis).T + base)[None]
    middle = rm.reference_points(cloud, "axis_middle")[0].numpy() - base
    level = rm.reference_points(cloud, "axis")[0].numpy() - base
    # on the axis (to 1 cm: a lopsided half shell's principal direction leans a little, and the
    # middle sits 5 cm from the centroid along it) ...
    assert np.linalg.norm(middle - (middle @ axis) * axis) < 1e-2
    np.testing.assert_allclose(middle @ axis, 0.5 * (local[:, 2].min() + local[:, 2].max()), atol=3e-3)  # ... halfway
    assert level @ axis < middle @ axis - 0.03  # the centroid's level follows the crowd
    # the same point of the same body, read from the cloud turned and moved: a body-fixed reference
    R, t = g.axis_angle_matrix([1.0, 0.3, 0.2], 0.7), np.array([0.05, 0.1, -0.02])
    moved = rm.reference_points(cloud @ torch.as_tensor(R.T) + torch.as_tensor(t), "axis_middle")[0].numpy()
    np.testing.assert_allclose(moved, R @ (middle + base) + t, atol=1e-9)
    with pytest.raises(Exception, match="along"):
        rm.symmetry_axis_points(cloud, along="top")


def test_motion_round_trip_about_the_axis_middle():
    from lerobot_particle.geometry.synthetic import cylinder_surface_points

    rng = np.random.default_rng(6)
    cloud = cylinder_surface_points(25, rng, radius_m=0.035, height_m=0.2, base=(0.1, 0.2, 0.0), front_only=True)
    T = 20
    R = np.stack([g.axis_angle_matrix([0.0, 1.0, 0.1], a) for a in np.linspace(0, 2.3, T)])
    p0 = rm.reference_points(torch.as_tensor(cloud)[None], "axis_middle")[0].numpy()
    d = np.linspace(0, 1, T)[:, None] * [0.12, -0.04, 0.08]
    track = np.einsum("tij,nj->tni", R, cloud - p0) + p0 + d[:, None]
    scale = torch.tensor([0.5, 0.5, 0.2], dtype=torch.float64)
    motion = rm.motion_from_track(torch.as_tensor(track)[None], scale, "axis_middle")
    np.testing.assert_allclose(motion[0, :3, 0].T.numpy() * scale.numpy(), d, atol=1e-9)
    rebuilt = rm.track_from_motion(motion, scale, torch.as_tensor(track[:1]), "axis_middle")[0].numpy()
    np.testing.assert_allclose(rebuilt, track, atol=1e-9)
