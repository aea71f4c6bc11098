"""Particle-trajectory diffusion policy (thesis chapter 4).

A conditional diffusion model generates the moving object's particle trajectory
X ∈ R^{3×N×T} (the UNet's "image": channels x, y, z; one axis particles, one axis time)
given the scene's first-frame clouds and the action label (eq. 4.2 - 4.7); the planner picks
one of M candidates by Mahalanobis distance (eq. 4.8 - 4.10), corrects its final
orientation and turns it into rigid poses (4.3.2), and ``select_action`` hands the env one
pose displacement per step.

Frames and units: the model works in the cup frame (origin at the mean of the target cloud
at t = 0, world axes, z up, metres) normalised to [-1, 1] per axis with bounds stored in the
policy's buffers (saved in ``model.safetensors``). LeRobot's processors do not normalise
particles or actions (see ``processor_particle.py``): in ``lerobot-eval`` the action feature
is replaced by the env's (7,) pose, so an action normaliser would apply the wrong stats.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812
from diffusers.models.unets.unet_2d_condition import UNet2DConditionModel
from diffusers.schedulers.scheduling_ddim import DDIMScheduler
from diffusers.schedulers.scheduling_ddpm import DDPMScheduler
from diffusers.schedulers.scheduling_dpmsolver_multistep import DPMSolverMultistepScheduler
from torch import Tensor, nn

from lerobot.policies.pretrained import PreTrainedPolicy

from .. import geometry as g
from ..geometry import FeatureStats
from ..planning import plan_from_candidates
from . import augmentation as aug
from .configuration_particle import ParticleDiffusionConfig
from .errors import ParticlePolicyError

ACTION = "action"
TASK = "task"
OBS_STATE = "observation.state"


# ---------------------------------------------------------------------------------------
# Small helpers
# ---------------------------------------------------------------------------------------


def track_to_image(track: Tensor) -> Tensor:
    """(B, T, N, 3) track → (B, 3, N, T) trajectory tensor X of the thesis."""
    return track.permute(0, 3, 2, 1)


def image_to_track(image: Tensor) -> Tensor:
    """(B, 3, N, T) → (B, T, N, 3)."""
    return image.permute(0, 3, 2, 1)


def rotation_to_quaternion_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternions [w, x, y, z] (..., 4) of rotation matrices (..., 3, 3), w >= 0."""
    R = np.asarray(R, dtype=np.float64)
    m = R.reshape(-1, 3, 3)
    q = np.empty((len(m), 4))
    for i, r in enumerate(m):
        tr = np.trace(r)
        if tr > 0:
            s = 2.0 * math.sqrt(tr + 1.0)
            q[i] = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
        else:
            k = int(np.argmax(np.diag(r)))
            if k == 0:
                s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
                q[i] = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
            elif k == 1:
                s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
                q[i] = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
            else:
                s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
                q[i] = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1.0
    return q.reshape(*R.shape[:-2], 4)


def world_displacements(poses_cup: np.ndarray, cup_centre_world: np.ndarray) -> np.ndarray:
    """D_t = P_t · P_0⁻¹ (T, 4, 4) moved from the cup frame to the world frame (the cup frame is
    the world frame translated by the cup centre c): D_world = Tr(c) D_t Tr(-c)."""
    D = poses_cup @ np.linalg.inv(poses_cup[0])
    c = np.asarray(cup_centre_world, dtype=np.float64)
    D[:, :3, 3] += c - D[:, :3, :3] @ c
    return D


def displacement_actions(D_world: np.ndarray) -> np.ndarray:
    """``relative_pose_wxyz`` actions (T, 7) [x, y, z, qw, qx, qy, qz] from world-frame
    displacements (T, 4, 4) (metres; unit quaternion)."""
    return np.concatenate([D_world[:, :3, 3], rotation_to_quaternion_wxyz(D_world[:, :3, :3])], axis=1).astype(np.float32)


def _translated(T: np.ndarray, offset: np.ndarray) -> np.ndarray:
    out = np.array(T, dtype=np.float64)
    out[:3, 3] += offset
    return out


def relative_pose_actions(poses_cup: np.ndarray, cup_centre_world: np.ndarray) -> np.ndarray:
    """``relative_pose_wxyz`` actions (T, 7) from plan poses P_t (T, 4, 4) in the cup frame:
    the world-frame displacements D_t = P_t · P_0⁻¹ (:func:`world_displacements`) as
    [x, y, z, qw, qx, qy, qz] per step (metres, unit quaternion)."""
    return displacement_actions(world_displacements(poses_cup, cup_centre_world))


def _as_numpy(x) -> np.ndarray:
    if isinstance(x, Tensor):
        return x.detach().cpu().to(torch.float64).numpy()
    return np.asarray(x, dtype=np.float64)


# ---------------------------------------------------------------------------------------
# The policy
# ---------------------------------------------------------------------------------------


class ParticleDiffusionPolicy(PreTrainedPolicy):
    """Conditional diffusion over particle trajectories + planning (thesis chapter 4)."""

    config_class = ParticleDiffusionConfig
    name = "particle"

    def __init__(self, config: ParticleDiffusionConfig, dataset_stats: dict | None = None, dataset_meta=None, **kwargs):
        """
        Args:
            config: the policy configuration.
            dataset_stats: LeRobot dataset statistics; the ``min`` / ``max`` of ``action`` and
                the target cloud give the [-1, 1] normalisation bounds. Not needed when the
                weights (and buffers) are loaded afterwards (``from_pretrained``).
            dataset_meta: LeRobot dataset metadata; its ``root`` must hold
                ``meta/particle.json`` (per-action feature statistics μ_a, Σ_a of eq. 4.8).
        """
        if not isinstance(config, ParticleDiffusionConfig):
            raise ParticlePolicyError(
                f"config: expected a ParticleDiffusionConfig (policy type 'particle'), got {type(config).__name__} "
                f"(type {getattr(config, 'type', '?')!r}); is this checkpoint of another policy?")
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.model = ParticleDiffusionModel(config)

        L = len(config.action_labels)
        # Normalisation bounds (metres, cup frame) and per-action feature statistics, saved
        # with the weights. feature_count == 0 marks an action without statistics.
        self.register_buffer("bounds_low", -torch.ones(3))
        self.register_buffer("bounds_high", torch.ones(3))
        self.register_buffer("feature_mean", torch.zeros(L, 3, dtype=torch.float64))
        self.register_buffer("feature_cov", torch.eye(3, dtype=torch.float64).repeat(L, 1, 1))
        self.register_buffer("feature_count", torch.zeros(L, dtype=torch.long))
        if dataset_stats is not None:
            self.set_normalization_bounds_from_stats(dataset_stats)
        if dataset_meta is not None:
            self.set_feature_stats_from_dataset(dataset_meta)
        self.reset()

    # --- statistics -----------------------------------------------------------------------
    def set_normalization_bounds_from_stats(self, dataset_stats: dict) -> None:
        """[-1, 1] bounds covering the dataset *and* its augmentation (4.3.1): horizontally
        the radius about the cup reached by any vertical rotation, times the largest scale;
        vertically the range scaled about the cup; widened by ``normalization_margin``."""
        cfg = self.config
        lows, highs = [], []
        for key in (ACTION, cfg.moving_key, cfg.target_key):
            st = dataset_stats.get(key)
            if st is None or "min" not in st or "max" not in st:
                continue
            # per-coordinate: LeRobot keeps (T, N, 3) / (N, 3) / (3,) statistics depending on the feature
            lows.append(_as_numpy(st["min"]).reshape(-1, 3).min(axis=0))
            highs.append(_as_numpy(st["max"]).reshape(-1, 3).max(axis=0))
        if not lows:
            raise ParticlePolicyError(
                f"dataset_stats: no min/max for {ACTION!r} or {cfg.moving_key!r}; is this a prepared particle dataset?")
        lo, hi = np.min(lows, axis=0), np.max(highs, axis=0)
        s_max = max(cfg.trajectory_scale_range) if cfg.augment else 1.0
        s_min = min(cfg.trajectory_scale_range) if cfg.augment else 1.0
        radius = math.hypot(max(abs(lo[0]), abs(hi[0])), max(abs(lo[1]), abs(hi[1]))) * s_max
        z_lo, z_hi = min(lo[2] * s_max, lo[2] * s_min), max(hi[2] * s_max, hi[2] * s_min)
        low = np.array([-radius, -radius, z_lo])
        high = np.array([radius, radius, z_hi])
        span = np.maximum(high - low, 1e-3)
        low, high = low - cfg.normalization_margin * span, high + cfg.normalization_margin * span
        self.bounds_low.copy_(torch.as_tensor(low, dtype=self.bounds_low.dtype))
        self.bounds_high.copy_(torch.as_tensor(high, dtype=self.bounds_high.dtype))

    def set_feature_stats_from_dataset(self, dataset_meta) -> None:
        """Read μ_a, Σ_a (eq. 4.8) from ``<dataset root>/meta/particle.json``."""
        from ..data import ParticleDataError, load_particle_meta

        root = getattr(dataset_meta, "root", dataset_meta)
        try:
            meta = load_particle_meta(Path(root))
        except ParticleDataError as exc:
            raise ParticlePolicyError(f"dataset {root}: {exc}") from None
        if meta.N != self.config.n_particles or meta.T != self.config.horizon:
            raise ParticlePolicyError(
                f"dataset {root}: N={meta.N}, T={meta.T} but the policy has n_particles={self.config.n_particles}, "
                f"horizon={self.config.horizon}; pass --policy.n_particles / --policy.horizon")
        self.set_feature_stats(meta.feature_stats)

    def set_feature_stats(self, stats: dict[str, FeatureStats]) -> None:
        for i, label in enumerate(self.config.action_labels):
            s = stats.get(label)
            if s is None:
                continue
            self.feature_mean[i] = torch.as_tensor(s.mean, dtype=torch.float64)
            self.feature_cov[i] = torch.as_tensor(s.cov, dtype=torch.float64)
            self.feature_count[i] = int(s.count)

    def feature_stats(self, label: str) -> FeatureStats:
        """μ_a, Σ_a of an action label (from the checkpoint's buffers)."""
        i = self.label_index(label)
        if int(self.feature_count[i]) == 0:
            raise ParticlePolicyError(
                f"no feature statistics for action {label!r} in this policy (trained without it, or built without "
                f"dataset_meta); selection and rotation correction need them")
        return FeatureStats(mean=self.feature_mean[i].cpu().numpy(), cov=self.feature_cov[i].cpu().numpy(),
                            count=int(self.feature_count[i]))

    @property
    def bounds(self) -> g.NormalizationBounds:
        return g.NormalizationBounds(low=self.bounds_low.cpu().double().numpy(), high=self.bounds_high.cpu().double().numpy())

    def normalize(self, x: Tensor) -> Tensor:
        """Metres → [-1, 1] per axis (thesis 4.3.1)."""
        lo, hi = self.bounds_low.to(x), self.bounds_high.to(x)
        return 2.0 * (x - lo) / (hi - lo) - 1.0

    def denormalize(self, x: Tensor) -> Tensor:
        lo, hi = self.bounds_low.to(x), self.bounds_high.to(x)
        return (x + 1.0) * 0.5 * (hi - lo) + lo

    # --- labels -----------------------------------------------------------------------------
    def label_index(self, label: str) -> int:
        """Index of an action label in ``config.action_labels``.

        An exact label, or a task sentence containing exactly one label word ("pour the
        grains into the cup" → pour). Anything else is an error.
        """
        labels = self.config.action_labels
        text = str(label).strip().lower()
        if text in labels:
            return labels.index(text)
        words = set(text.replace(",", " ").replace(".", " ").split())
        hits = [a for a in labels if a in words]
        if len(hits) == 1:
            return labels.index(hits[0])
        raise ParticlePolicyError(f"task {label!r}: unknown action label; expected one of {labels}")

    def one_hot(self, tasks, batch_size: int, device) -> Tensor:
        """e_a (B, L) from the batch's ``task`` strings (eq. 4.2)."""
        if tasks is None:
            raise ParticlePolicyError(f"batch has no {TASK!r}; it must carry the action label, one of {self.config.action_labels}")
        if isinstance(tasks, str):
            tasks = [tasks] * batch_size
        tasks = list(tasks)
        if len(tasks) != batch_size:
            raise ParticlePolicyError(f"{TASK!r}: {len(tasks)} labels for a batch of {batch_size}")
        idx = torch.tensor([self.label_index(t) for t in tasks], device=device)
        return F.one_hot(idx, len(self.config.action_labels)).float()

    # --- LeRobot API ------------------------------------------------------------------------
    def get_optim_params(self):
        return self.model.parameters()

    def reset(self):
        """Forget the plan; the next ``select_action`` plans again. Call on ``env.reset()``."""
        self._plan_actions: np.ndarray | None = None  # (B, T, 7)
        self._plan_step = 0
        self.last_plans: list | None = None

    def _check_cloud(self, x, key: str) -> Tensor:
        if not isinstance(x, Tensor):
            x = torch.as_tensor(np.asarray(x))
        if x.ndim == 2:
            x = x[None]
        if x.ndim != 3 or x.shape[-1] != 3:
            raise ParticlePolicyError(f"{key}: expected (B, N, 3) points (metres), got shape {tuple(x.shape)}")
        if x.shape[1] < 3:
            raise ParticlePolicyError(f"{key}: {x.shape[1]} points; at least 3 are needed (shape {tuple(x.shape)})")
        if not torch.isfinite(x).all():
            raise ParticlePolicyError(f"{key}: non-finite values (NaN or inf)")
        return x

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """Training loss of eq. 4.5 on a batch of prepared samples, with the augmentation of 4.3.1.

        ``batch["action"]`` (B, T, N, 3) is the trajectory (cup frame, metres);
        ``batch[moving_key]`` / ``batch[target_key]`` (B, N, 3) the clouds at frame 0;
        ``batch["task"]`` the B action labels.
        """
        cfg = self.config
        for key in (ACTION, cfg.moving_key, cfg.target_key):
            if key not in batch:
                raise ParticlePolicyError(f"batch: missing {key!r} (have {sorted(batch)}); train on a prepared particle dataset")
        traj = batch[ACTION]
        N, T = cfg.n_particles, cfg.horizon
        if traj.ndim != 4 or tuple(traj.shape[1:]) != (T, N, 3):
            raise ParticlePolicyError(
                f"batch['action']: expected (B, T={T}, N={N}, 3) (each sample's stored track), got {tuple(traj.shape)}")
        moving, target = batch[cfg.moving_key], batch[cfg.target_key]
        if moving.ndim == 4:  # (B, 1, N, 3) if an observation time axis was kept
            moving, target = moving[:, 0], target[:, 0]
        B = traj.shape[0]
        labels = self.one_hot(batch.get(TASK), B, traj.device)
        traj, moving, target = traj.float(), moving.float(), target.float()

        if self.training and cfg.augment:
            centre = target.mean(dim=1)  # the cup centre: rotate about the vertical through it
            A, b = aug.random_trajectory_similarity(centre, cfg.trajectory_angle_range, cfg.trajectory_scale_range)
            traj = aug.apply_similarity(traj, A, b)
            moving = aug.apply_similarity(moving, A, b)
            target = aug.apply_similarity(target, A, b)
            moving = aug.augment_observation(moving, cfg.observation_volume_range, cfg.observation_noise_fraction)
            target = aug.augment_observation(target, cfg.observation_volume_range, cfg.observation_noise_fraction)
        if cfg.random_point_order:
            perm = torch.argsort(torch.rand(B, N, device=traj.device), dim=1)
            traj = torch.gather(traj, 2, perm[:, None, :, None].expand(B, T, N, 3))
            moving = torch.gather(moving, 1, perm[:, :, None].expand(B, N, 3))
            perm_t = torch.argsort(torch.rand(B, N, device=traj.device), dim=1)
            target = torch.gather(target, 1, perm_t[:, :, None].expand(B, N, 3))

        x0 = track_to_image(self.normalize(traj))
        loss = self.model.compute_loss(x0, self.normalize(moving), self.normalize(target), labels)
        return loss, {"loss": float(loss.detach())}

    # --- generation -------------------------------------------------------------------------
    @torch.no_grad()
    def generate_tracks(self, moving_cup, target_cup, tasks, num_candidates: int | None = None,
                        generator: torch.Generator | None = None) -> Tensor:
        """M candidate trajectories (B, M, T, N, 3), metres, cup frame, for prepared inputs:
        clouds (B, N, 3) already resampled to N, grid-ordered and in the cup frame."""
        cfg = self.config
        M = int(num_candidates or cfg.num_candidates)
        device = self.bounds_low.device
        moving = self._check_cloud(moving_cup, cfg.moving_key).to(device).float()
        target = self._check_cloud(target_cup, cfg.target_key).to(device).float()
        if moving.shape[1] != cfg.n_particles or target.shape[1] != cfg.n_particles:
            raise ParticlePolicyError(f"generate_tracks: clouds must have N={cfg.n_particles} points, got "
                                      f"{moving.shape[1]} and {target.shape[1]}")
        B = moving.shape[0]
        labels = self.one_hot(tasks, B, device)
        rep = lambda x: x.repeat_interleave(M, dim=0)  # noqa: E731  (B*M, ...), candidates of a scene together
        image = self.model.sample(rep(self.normalize(moving)), rep(self.normalize(target)), rep(labels), generator=generator)
        tracks = self.denormalize(image_to_track(image))
        return tracks.reshape(B, M, cfg.horizon, cfg.n_particles, 3)

    def prepare_observation(self, moving_world, target_world, rng=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Env clouds (B, n ≥ 3, 3) world frame → model inputs (B, N, 3) cup frame + cup centres (B, 3).

        Thesis 4.3.1 / 4.3.2, as ``data/prepare.py`` prepares training samples: resample to N
        (evenly spaced indices, or synthetic points when fewer), grid order at t = 0
        (``data.prepare.order_cloud``; skipped with ``random_point_order``), then subtract
        the mean of the resampled target cloud (the cup centre).
        """
        from ..data.prepare import order_cloud

        cfg = self.config
        moving = _as_numpy(self._check_cloud(moving_world, cfg.moving_key))
        target = _as_numpy(self._check_cloud(target_world, cfg.target_key))
        if moving.shape[0] != target.shape[0]:
            raise ParticlePolicyError(f"batch sizes differ: {cfg.moving_key} {moving.shape}, {cfg.target_key} {target.shape}")
        rng = np.random.default_rng(0) if rng is None else rng
        out_m, out_t, centres = [], [], []
        for m, t in zip(moving, target):
            m_n = g.resample_points(m[None], cfg.n_particles, rng)[0]
            t_n = g.resample_points(t[None], cfg.n_particles, rng)[0]
            if not cfg.random_point_order:
                m_n = m_n[order_cloud(m_n)]
                t_n = t_n[order_cloud(t_n)]
            centre = t_n.mean(axis=0)
            out_m.append(m_n - centre)
            out_t.append(t_n - centre)
            centres.append(centre)
        return np.stack(out_m), np.stack(out_t), np.stack(centres)

    @torch.no_grad()
    def plan(self, moving_world, target_world, tasks, num_candidates: int | None = None,
             generator: torch.Generator | None = None, robot_state=None) -> list[dict]:
        """Plan for B scenes, chaining the labels of ``config.plan_chains`` (e.g. a pour that
        starts on the table is planned as pick, then pour from the pick's predicted end).

        Each stage is :meth:`plan_once`; the next stage is conditioned on the moving cloud
        carried rigidly by the previous stage's final displacement. ``actions`` (K, 7) are the
        displacements since the first frame over all stages; ``stages`` holds each stage.
        ``robot_state`` (B, 14) (``observation.state``: tool xyz, quaternion wxyz, 7 joint
        angles) enables the feasibility filter when ``config.feasibility_arm`` is set.
        """
        moving = _as_numpy(self._check_cloud(moving_world, self.config.moving_key))
        target = _as_numpy(self._check_cloud(target_world, self.config.target_key))
        if isinstance(tasks, str):
            tasks = [tasks] * len(moving)
        arm_states = self._arm_states(robot_state, len(moving))
        out = []
        for b in range(len(moving)):
            label = self.config.action_labels[self.label_index(tasks[b])]
            chain = dict(self.config.plan_chains).get(label, (label,))
            cloud, D_acc, parts, stages = moving[b], np.eye(4), [], []
            arm_state = arm_states[b]
            for k, stage_label in enumerate(chain):
                res = self.plan_once(cloud[None], target[b][None], [stage_label], num_candidates, generator,
                                     arm_states=[arm_state])[0]
                P = res["poses_world"]
                D = P @ np.linalg.inv(P[0]) @ D_acc  # displacement since the first stage's first frame
                parts.append(D if k == 0 else D[1:])
                step = P[-1] @ np.linalg.inv(P[0])
                cloud = cloud @ step[:3, :3].T + step[:3, 3]
                D_acc = D[-1]
                if arm_state is not None:  # the next stage starts where this one's IK ended
                    arm_state = (res["feasibility"]["q_end"], step @ arm_state[1])
                stages.append({"label": stage_label, **res})
            D_all = np.concatenate(parts)
            actions = np.concatenate([D_all[:, :3, 3], rotation_to_quaternion_wxyz(D_all[:, :3, :3])], axis=1)
            out.append({**stages[-1], "stages": stages, "actions": actions.astype(np.float32),
                        "poses_world": D_all @ stages[0]["poses_world"][0]})
        return out

    def _arm_states(self, robot_state, batch_size: int) -> list:
        """Per scene (q (7,) rad, T_base_tool (4, 4)) from ``observation.state``, or None when
        the feasibility filter is off."""
        if not self.config.feasibility_arm:
            return [None] * batch_size
        if robot_state is None:
            raise ParticlePolicyError(
                f"feasibility_arm={self.config.feasibility_arm!r} needs the robot state (observation.state: tool "
                f"xyz, quaternion wxyz, 7 joint angles); the batch has none. Set --policy.feasibility_arm=null "
                f"to plan without the feasibility filter")
        state = _as_numpy(robot_state).astype(np.float64)
        state = state.reshape(-1, state.shape[-1])
        if state.shape != (batch_size, 14):
            raise ParticlePolicyError(f"observation.state: expected ({batch_size}, 14) (tool xyz, quaternion wxyz, "
                                      f"7 joint angles), got {state.shape}")
        from scipy.spatial.transform import Rotation

        out = []
        for s in state:
            T = np.eye(4)
            T[:3, :3] = Rotation.from_quat(s[3:7], scalar_first=True).as_matrix()
            T[:3, 3] = s[:3]
            out.append((s[7:14].copy(), T))
        return out

    def _execution_poses(self, p, moving_cup: np.ndarray) -> np.ndarray:
        """The poses (K, 4, 4), cup frame, that execute plan ``p``: anchored to the observed
        moving cloud, then retimed (see the config's execution fields)."""
        cfg = self.config
        poses = p.poses
        if cfg.start_anchor_fraction > 0:
            # poses follow the generated cloud; start them on the observed one instead
            poses = g.anchor_start(poses, moving_cup.mean(axis=0) - p.track[0].mean(axis=0), cfg.start_anchor_fraction)
        if cfg.max_rotation_step_deg > 0 and cfg.max_translation_step_m > 0:
            poses = g.retime_poses(poses, math.radians(cfg.max_rotation_step_deg), cfg.max_translation_step_m)
        return poses

    def _check_arm(self, D_world: np.ndarray, axis_xy: np.ndarray, arm_state):
        """IK of the arm's tool along the object displacements D_world (K, 4, 4), spun about
        the object's vertical axis by each of ``config.feasibility_spins_deg`` (all in one
        batch). Returns (index of the first feasible spin or None, displacements per spin,
        ``planning.TrackIK``)."""
        from ..planning import get_arm, tool_offset_from_observation, track_ik

        cfg = self.config
        arm = get_arm(cfg.feasibility_arm)
        q0, T_tool0 = arm_state
        spins = [D_world] + [g.spin_about_axis(D_world, axis_xy, math.radians(a), cfg.feasibility_spin_fraction)
                             for a in cfg.feasibility_spins_deg if a != 0]
        Ds = np.stack(spins)
        ik = track_ik(arm, Ds @ T_tool0, q0, tool_offset_from_observation(arm, q0, T_tool0),
                      min_margin_rad=math.radians(cfg.feasibility_min_margin_deg))
        ok = np.nonzero(ik.feasible)[0]
        return (int(ok[0]) if ok.size else None), Ds, ik

    @torch.no_grad()
    def plan_once(self, moving_world, target_world, tasks, num_candidates: int | None = None,
                  generator: torch.Generator | None = None, arm_states=None) -> list[dict]:
        """Plan one label for B scenes: M candidates in one batch → selection → correction → poses.

        Returns per scene a dict: ``plan`` (:class:`~lerobot_particle.planning.Plan`, cup
        frame), ``candidates`` (M, T, N, 3) cup frame, ``cup_centre`` (3,) world,
        ``poses_world`` (T, 4, 4), ``actions`` (T, 7) (``relative_pose_wxyz``) and, with an
        arm state per scene (``arm_states``: (q, T_base_tool) or None), ``feasibility``: the
        candidates are tried in order of D_M² and the first the arm can follow is executed
        (none: the one it follows longest).
        """
        cfg = self.config
        moving, target, centres = self.prepare_observation(moving_world, target_world)
        B = len(moving)
        if isinstance(tasks, str):
            tasks = [tasks] * B
        arm_states = list(arm_states) if arm_states is not None else [None] * B
        cands = self.generate_tracks(torch.as_tensor(moving), torch.as_tensor(target), tasks, num_candidates, generator)
        cands = cands.cpu().double().numpy()
        out = []
        for b in range(B):
            label = cfg.action_labels[self.label_index(tasks[b])]
            need_stats = cfg.use_selection or cfg.use_rotation_correction
            stats = self.feature_stats(label) if need_stats else FeatureStats(np.zeros(3), np.eye(3), 0)

            def make_plan(index=None, pose_reference=cfg.pose_reference):
                return plan_from_candidates(cands[b], target[b], stats, select=cfg.use_selection,  # noqa: B023
                                            correct=cfg.use_rotation_correction,
                                            correction_fraction=cfg.correction_fraction,
                                            smoothing_window=cfg.execution_smoothing_window, index=index,
                                            pose_reference=pose_reference)

            p = make_plan()
            poses = self._execution_poses(p, moving[b])
            D_world = world_displacements(poses, centres[b])
            feasibility = None
            if arm_states[b] is not None:
                order = np.argsort(p.scores, kind="stable") if cfg.use_selection else np.arange(len(cands[b]))
                order = order[:max(1, cfg.feasibility_max_candidates)]
                try:  # the bottle's own vertical axis (its visible cloud's centroid is off it)
                    axis_xy, _ = g.vertical_axis_xy(moving[b] + centres[b])
                except g.GeometryError:
                    axis_xy = (moving[b] + centres[b]).mean(axis=0)[:2]
                best = None
                # the candidate's poses as configured, then from the other pose estimate (the
                # two read a generated, not quite rigid, track differently; either is its motion)
                references = [cfg.pose_reference] + [r for r in ("first", "previous") if r != cfg.pose_reference]
                found = False
                for tried, index in enumerate(order, start=1):
                    for ref in references:
                        same = index == p.index and ref == cfg.pose_reference
                        p_i = p if same else make_plan(int(index), ref)
                        poses_i = poses if same else self._execution_poses(p_i, moving[b])
                        spin, Ds, ik = self._check_arm(world_displacements(poses_i, centres[b]), axis_xy, arm_states[b])
                        k = spin if spin is not None else int(np.argmax(ik.first_failure))
                        reach = len(poses_i) if spin is not None else int(ik.first_failure[k])
                        if best is None or reach > best[0]:
                            best = (reach, p_i, poses_i, Ds[k], ik, k, ref)
                        if spin is not None:
                            found = True
                            break
                    if found:
                        break
                _, p, poses, D_world, ik, k, used_ref = best
                spins = [0.0] + [a for a in cfg.feasibility_spins_deg if a != 0]
                feasibility = {"arm": cfg.feasibility_arm, "feasible": bool(ik.feasible[k]), "tried": tried,
                               "pose_reference": used_ref,
                               "spin_deg": float(spins[k]), "first_failure": int(ik.first_failure[k]),
                               "q_end": ik.q[k, -1].copy(), "min_margin_rad": float(ik.margin_rad[k].min())}
            poses_world = D_world @ _translated(poses[0], centres[b])  # the object's poses, world frame
            out.append({"plan": p, "candidates": cands[b], "cup_centre": centres[b], "poses_world": poses_world,
                        "actions": displacement_actions(D_world), "target_cup": target[b],
                        "feasibility": feasibility})
        return out

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """The whole plan as actions (B, T, 7): D_0 (identity) … D_{T-1}."""
        cfg = self.config
        for key in (cfg.moving_key, cfg.target_key):
            if key not in batch:
                raise ParticlePolicyError(f"observation {key!r} missing (have {sorted(batch)})")
        moving, target = batch[cfg.moving_key], batch[cfg.target_key]
        B = moving.shape[0] if moving.ndim == 3 else 1
        tasks = batch.get(TASK)
        if tasks is None:
            raise ParticlePolicyError(f"batch has no {TASK!r}; give the action label ({cfg.action_labels})")
        plans = self.plan(moving, target, tasks if not isinstance(tasks, str) else [tasks] * B,
                          generator=kwargs.get("generator"), robot_state=batch.get(OBS_STATE))
        self.last_plans = plans
        device = moving.device if isinstance(moving, Tensor) else "cpu"
        # retimed plans differ in length: hold each one's final pose up to the longest
        longest = max(len(p["actions"]) for p in plans)
        chunk = np.stack([np.concatenate([p["actions"], np.repeat(p["actions"][-1:], longest - len(p["actions"]), 0)])
                          for p in plans])
        return torch.as_tensor(chunk, device=device)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """The next step's action (B, 7) (``relative_pose_wxyz``).

        The first call after :meth:`reset` plans from the observation; call i (0-based)
        returns D_{min(i+1, T-1)}, the displacement to reach the plan's frame i + 1, and
        after the plan's last frame the final displacement is held.
        """
        if self._plan_actions is None:
            chunk = self.predict_action_chunk(batch, **kwargs)
            self._plan_actions = chunk
            self._plan_step = 0
        self._plan_step += 1
        step = min(self._plan_step, self._plan_actions.shape[1] - 1)
        return self._plan_actions[:, step]


# ---------------------------------------------------------------------------------------
# The diffusion model: φ, the UNet and the noise scheduler
# ---------------------------------------------------------------------------------------


def make_noise_scheduler(config: ParticleDiffusionConfig):
    common = dict(num_train_timesteps=config.num_train_timesteps, beta_start=config.beta_start, beta_end=config.beta_end,
                  beta_schedule=config.beta_schedule, prediction_type=config.prediction_type,
                  timestep_spacing=config.timestep_spacing)
    if config.noise_scheduler_type == "DDIM":
        return DDIMScheduler(**common, clip_sample=config.clip_sample, clip_sample_range=config.clip_sample_range)
    if config.noise_scheduler_type == "DDPM":
        return DDPMScheduler(**common, clip_sample=config.clip_sample, clip_sample_range=config.clip_sample_range)
    return DPMSolverMultistepScheduler(**common, algorithm_type="dpmsolver++", solver_order=2)


class ParticleDiffusionModel(nn.Module):
    """ε_θ(X_k, c, k) with c = φ([P̄_moving, P̄_target, e_a, k]) (eq. 4.2, 4.5)."""

    def __init__(self, config: ParticleDiffusionConfig):
        super().__init__()
        self.config = config
        N, L = config.n_particles, len(config.action_labels)
        d_in = 2 * 3 * N + L + (1 if config.condition_on_timestep else 0)
        self.condition_projection = nn.Linear(d_in, config.condition_dim)  # φ
        if config.backbone == "unet2d":
            self.unet = UNet2DConditionModel(
                sample_size=(N, config.horizon), in_channels=3, out_channels=3,
                down_block_types=tuple(config.down_block_types), up_block_types=tuple(config.up_block_types),
                block_out_channels=tuple(config.block_out_channels), layers_per_block=config.layers_per_block,
                dropout=config.dropout, cross_attention_dim=config.condition_dim,
                attention_head_dim=config.attention_head_dim, norm_num_groups=config.norm_num_groups)
        else:
            self.unet = ConditionalUnet1D(
                input_dim=3 * N, cond_dim=config.condition_dim, down_dims=tuple(config.unet1d_down_dims),
                kernel_size=config.unet1d_kernel_size, n_groups=config.unet1d_n_groups,
                step_embed_dim=config.unet1d_step_embed_dim, film_scale=config.unet1d_film_scale)
        self.noise_scheduler = make_noise_scheduler(config)

    def condition(self, moving: Tensor, target: Tensor, labels: Tensor, timesteps: Tensor, keep: Tensor | None = None) -> Tensor:
        """c (B, d_c) from normalised clouds (B, N, 3), one-hot labels (B, L), diffusion steps (B,).

        ``keep`` (B,) in {0, 1} zeroes the observation and label of dropped samples: the ∅
        condition of classifier-free guidance (k stays, it is not part of the condition).
        """
        parts = torch.cat([moving.flatten(1), target.flatten(1), labels], dim=1)
        if keep is not None:
            parts = parts * keep[:, None]
        if self.config.condition_on_timestep:
            k = timesteps.to(parts.dtype)[:, None] / self.config.num_train_timesteps
            parts = torch.cat([parts, k], dim=1)
        return self.condition_projection(parts)

    def denoise(self, x: Tensor, timesteps: Tensor, cond: Tensor) -> Tensor:
        """UNet prediction for images x (B, 3, N, T)."""
        if self.config.backbone == "unet2d":
            return self.unet(x, timesteps, encoder_hidden_states=cond[:, None, :]).sample
        B, C, N, T = x.shape
        out = self.unet(x.reshape(B, C * N, T), timesteps, cond)
        return out.reshape(B, C, N, T)

    def compute_loss(self, x0: Tensor, moving: Tensor, target: Tensor, labels: Tensor) -> Tensor:
        """Eq. 4.5: ‖ε − ε_θ(X_k, c, k)‖² with X_k of eq. 4.4 (or x0-prediction)."""
        B = x0.shape[0]
        noise = torch.randn_like(x0)
        timesteps = torch.randint(0, self.noise_scheduler.config.num_train_timesteps, (B,), device=x0.device).long()
        noisy = self.noise_scheduler.add_noise(x0, noise, timesteps)
        keep = None
        if self.training and self.config.condition_dropout_prob > 0:
            keep = (torch.rand(B, device=x0.device) >= self.config.condition_dropout_prob).to(x0.dtype)
        pred = self.denoise(noisy, timesteps, self.condition(moving, target, labels, timesteps, keep))
        goal = noise if self.config.prediction_type == "epsilon" else x0
        return F.mse_loss(pred, goal)

    @torch.no_grad()
    def sample(self, moving: Tensor, target: Tensor, labels: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """Reverse process (eq. 4.6, 4.7) from X_K ~ N(0, I): images (B, 3, N, T) in [-1, 1]."""
        cfg = self.config
        B = moving.shape[0]
        dtype = self.condition_projection.weight.dtype
        device = self.condition_projection.weight.device
        x = torch.randn((B, 3, cfg.n_particles, cfg.horizon), generator=generator, dtype=dtype, device=device)
        scheduler = self.noise_scheduler
        scheduler.set_timesteps(cfg.num_inference_steps)
        guided = cfg.guidance_scale != 1.0
        step_kwargs = {"eta": cfg.ddim_eta} if cfg.noise_scheduler_type == "DDIM" else {}
        if cfg.noise_scheduler_type != "DPMSolver":
            step_kwargs["generator"] = generator
        for k in scheduler.timesteps:
            t = torch.full((B,), int(k), device=device, dtype=torch.long)
            if guided:  # eq. 3.17, conditional and ∅ in one batch
                cond = self.condition(moving, target, labels, t)
                null = self.condition(moving, target, labels, t, keep=torch.zeros(B, device=device, dtype=dtype))
                eps_c, eps_u = self.denoise(torch.cat([x, x]), torch.cat([t, t]), torch.cat([cond, null])).chunk(2)
                eps = eps_u + cfg.guidance_scale * (eps_c - eps_u)
            else:
                eps = self.denoise(x, t, self.condition(moving, target, labels, t))
            x = scheduler.step(eps, k, x, **step_kwargs).prev_sample
        return x.clamp(-cfg.clip_sample_range, cfg.clip_sample_range) if cfg.clip_sample else x


# ---------------------------------------------------------------------------------------
# 1D temporal UNet with FiLM conditioning (Chi et al., Diffusion Policy)
# ---------------------------------------------------------------------------------------


class SinusoidalPosEmb(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim

    def forward(self, x: Tensor) -> Tensor:
        half = self.dim // 2
        freq = torch.exp(torch.arange(half, device=x.device) * -(math.log(10000) / (half - 1)))
        emb = x.float()[:, None] * freq[None, :]
        return torch.cat([emb.sin(), emb.cos()], dim=-1)


class Conv1dBlock(nn.Sequential):
    """Conv1d → GroupNorm → Mish."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, n_groups: int):
        super().__init__(nn.Conv1d(in_channels, out_channels, kernel_size, padding=kernel_size // 2),
                         nn.GroupNorm(n_groups, out_channels), nn.Mish())


class ConditionalResidualBlock1D(nn.Module):
    """Two conv blocks; the condition modulates the first one's output by FiLM (scale and bias)."""

    def __init__(self, in_channels: int, out_channels: int, cond_dim: int, kernel_size: int, n_groups: int, film_scale: bool):
        super().__init__()
        self.film_scale = film_scale
        self.out_channels = out_channels
        self.conv1 = Conv1dBlock(in_channels, out_channels, kernel_size, n_groups)
        self.cond_encoder = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, out_channels * (2 if film_scale else 1)))
        self.conv2 = Conv1dBlock(out_channels, out_channels, kernel_size, n_groups)
        self.residual = nn.Conv1d(in_channels, out_channels, 1) if in_channels != out_channels else nn.Identity()

    def forward(self, x: Tensor, cond: Tensor) -> Tensor:
        out = self.conv1(x)
        film = self.cond_encoder(cond)[:, :, None]
        if self.film_scale:
            scale, bias = film[:, : self.out_channels], film[:, self.out_channels :]
            out = scale * out + bias
        else:
            out = out + film
        return self.conv2(out) + self.residual(x)


class ConditionalUnet1D(nn.Module):
    """UNet over time: input (B, C = 3N, T); global condition = [step embedding, c] by FiLM.

    Chi et al.'s ConditionalUnet1D, with one change: every resolution's skip connection is
    used (Chi's drops the full-resolution one), so that full-resolution detail — the noise
    ε of an ε-prediction at full resolution — need not pass the downsampled bottleneck.
    """

    def __init__(self, input_dim: int, cond_dim: int, down_dims: Sequence[int], kernel_size: int = 5, n_groups: int = 8,
                 step_embed_dim: int = 128, film_scale: bool = True):
        super().__init__()
        self.step_encoder = nn.Sequential(SinusoidalPosEmb(step_embed_dim), nn.Linear(step_embed_dim, 4 * step_embed_dim),
                                          nn.Mish(), nn.Linear(4 * step_embed_dim, step_embed_dim))
        gdim = step_embed_dim + cond_dim
        dims = [input_dim, *down_dims]
        in_out = list(zip(dims[:-1], dims[1:]))
        block = lambda i, o: ConditionalResidualBlock1D(i, o, gdim, kernel_size, n_groups, film_scale)  # noqa: E731
        self.down = nn.ModuleList()
        for i, (d_in, d_out) in enumerate(in_out):
            last = i == len(in_out) - 1
            self.down.append(nn.ModuleList([block(d_in, d_out), block(d_out, d_out),
                                             nn.Conv1d(d_out, d_out, 3, 2, 1) if not last else nn.Identity()]))
        self.mid = nn.ModuleList([block(down_dims[-1], down_dims[-1]), block(down_dims[-1], down_dims[-1])])
        self.up = nn.ModuleList()
        for d_in, d_out in reversed(in_out[1:]):  # d_in: the skip's width at the finer resolution
            self.up.append(nn.ModuleList([nn.ConvTranspose1d(d_out, d_out, 4, 2, 1), block(d_out + d_in, d_in), block(d_in, d_in)]))
        self.final = nn.Sequential(Conv1dBlock(down_dims[0], down_dims[0], kernel_size, n_groups),
                                   nn.Conv1d(down_dims[0], input_dim, 1))

    def forward(self, x: Tensor, timesteps: Tensor, cond: Tensor) -> Tensor:
        if timesteps.ndim == 0:
            timesteps = timesteps.expand(x.shape[0])
        gc = torch.cat([self.step_encoder(timesteps), cond], dim=-1)
        skips = []
        for res1, res2, down in self.down:
            x = res2(res1(x, gc), gc)
            skips.append(x)
            x = down(x)
        for m in self.mid:
            x = m(x, gc)
        skips.pop()  # the coarsest level's output is x itself
        for up, res1, res2 in self.up:
            x = torch.cat([up(x), skips.pop()], dim=1)
            x = res2(res1(x, gc), gc)
        return self.final(x)
