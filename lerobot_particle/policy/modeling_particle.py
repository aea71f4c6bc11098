"""Particle-trajectory diffusion policy (thesis chapter 4).

A conditional diffusion model generates the moving object's particle trajectory
X ∈ R^{3×N×T} (the UNet's "image": channels x, y, z; one axis particles, one axis time)
given the scene's first-frame clouds and the action label (eq. 4.2 - 4.7); the planner
(:class:`~lerobot_particle.planning.Planner`) picks one of M candidates by Mahalanobis
distance (eq. 4.8 - 4.10), corrects its final orientation and turns it into rigid poses
(4.3.2), and ``select_action`` hands the env one pose displacement per step.

Frames and units: the model works in the cup frame (origin at the mean of the target cloud
at t = 0, world axes, z up, metres) normalised to [-1, 1] per axis with bounds kept in
:class:`~lerobot_particle.policy.statistics.ParticleStatistics` (saved in
``model.safetensors``). LeRobot's processors do not normalise particles or actions (see
``processor_particle.py``): in ``lerobot-eval`` the action feature is replaced by the env's
(7,) pose, so an action normaliser would apply the wrong stats.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812
from diffusers.models.unets.unet_2d_condition import UNet2DConditionModel
from diffusers.schedulers.scheduling_ddim import DDIMScheduler
from diffusers.schedulers.scheduling_ddpm import DDPMScheduler
from diffusers.schedulers.scheduling_dpmsolver_multistep import DPMSolverMultistepScheduler
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor, nn

from .. import geometry as g
from ..geometry import FeatureStats
from ..planning import Planner, PlanResult
from . import augmentation as aug
from . import rigid_motion, time_knots
from .amount import REQUEST_KEY, pour_requests
from .configuration_particle import TASK, ParticleDiffusionConfig
from .errors import ParticlePolicyError
from .execution import PlanExecution, arm_states, as_cloud_batch, planner_config, scene_obstacles
from .full_task import FullTaskExecution
from .reference import demonstration_bank
from .statistics import ParticleStatistics, as_numpy
from .unet1d import ConditionalUnet1D


def track_to_image(track: Tensor) -> Tensor:
    """(B, T, N, 3) track → (B, 3, N, T) trajectory tensor X of the thesis."""
    return track.permute(0, 3, 2, 1)


def image_to_track(image: Tensor) -> Tensor:
    """(B, 3, N, T) → (B, T, N, 3)."""
    return image.permute(0, 3, 2, 1)


def one_hot_labels(config: ParticleDiffusionConfig, tasks, batch_size: int, device) -> Tensor:
    """e_a (B, L) from a batch's ``task`` strings (eq. 4.2)."""
    if tasks is None:
        raise ParticlePolicyError(f"batch has no {TASK!r}; it must carry the action label, one of {config.action_labels}")
    tasks = [tasks] * batch_size if isinstance(tasks, str) else list(tasks)
    if len(tasks) != batch_size:
        raise ParticlePolicyError(f"{TASK!r}: {len(tasks)} labels for a batch of {batch_size}")
    idx = torch.tensor([config.label_index(t) for t in tasks], device=device)
    return F.one_hot(idx, len(config.action_labels)).float()


def request_conditioned(config: ParticleDiffusionConfig) -> bool:
    """Whether the model is conditioned on the request (fill level, share; beyond the thesis, its 6.3):
    it was trained on a dataset with ``observation.pour_request``."""
    return REQUEST_KEY in (config.input_features or {})


def request_condition(config: ParticleDiffusionConfig, batch, batch_size: int, device) -> Tensor | None:
    """c_req (B, 2): the fill level and the share asked of each scene, the condition beside e_a; None
    for a model trained without it. A batch without a request asks for all of a full bottle (1, 1);
    one outside what the policy was made for is a typed error (:func:`~.amount.pour_requests`)."""
    if not request_conditioned(config):
        return None
    requests = pour_requests(batch, batch_size) if REQUEST_KEY in batch else None
    rows = [(1.0, 1.0)] * batch_size if requests is None else [(r.fill, r.share) for r in requests]
    return torch.tensor(rows, dtype=torch.float32, device=device)


def training_track(config: ParticleDiffusionConfig, action: Tensor) -> Tensor:
    """A training batch's ``action`` as tracks (B, T, N, 3): given so (format 2), or flat (B, T·N·3) as prepared
    format 3 stores each track."""
    T, N = config.horizon, config.n_particles
    if action.ndim == 2 and action.shape[1] == T * N * 3:
        action = action.reshape(-1, T, N, 3)
    if action.ndim != 4 or tuple(action.shape[1:]) != (T, N, 3):
        raise ParticlePolicyError(f"batch['action']: expected (B, T={T}, N={N}, 3) or (B, {T * N * 3}) (each sample's "
                                  f"stored track, format 2 or 3), got {tuple(action.shape)}")
    return action


def stats_at_request(feature_stats, request: Tensor | None):
    """``feature_stats`` (label -> FeatureStats) for a scene asked ``request`` (1, 2): μ, Σ at the request
    where the statistics were fitted on it (:meth:`~lerobot_particle.geometry.FeatureStats.at_request`)."""
    if request is None:
        return feature_stats
    fill, share = (float(v) for v in request[0])
    return lambda label: s.at_request(fill, share) if (s := feature_stats(label)).request_conditioned else s


def prepare_observation(config: ParticleDiffusionConfig, moving_world, target_world, rng=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Env clouds (B, n ≥ 3, 3) world frame → model inputs (B, N, 3) cup frame + cup centres (B, 3).

    Thesis 4.3.1 / 4.3.2 through the same :func:`~lerobot_particle.geometry.prepare_cloud`
    and :func:`~lerobot_particle.geometry.to_cup_frame` as training samples (grid order
    skipped with ``random_point_order``); ``rng`` (default: seed 0) draws synthetic points
    when a cloud has fewer than N.
    """
    cfg = config
    moving = as_numpy(as_cloud_batch(moving_world, cfg.moving_key))
    target = as_numpy(as_cloud_batch(target_world, cfg.target_key))
    if moving.shape[0] != target.shape[0]:
        raise ParticlePolicyError(f"batch sizes differ: {cfg.moving_key} {moving.shape}, {cfg.target_key} {target.shape}")
    rng = np.random.default_rng(0) if rng is None else rng
    ordered = not cfg.random_point_order
    out_m, out_t, centres = [], [], []
    for m, t in zip(moving, target):
        m_n = g.prepare_cloud(m, cfg.n_particles, rng, ordered=ordered)
        t_n = g.prepare_cloud(t, cfg.n_particles, rng, ordered=ordered)
        try:
            m_cup, centre = g.to_cup_frame(m_n, t_n, cfg.cup_frame_origin)
        except g.GeometryError as exc:
            raise ParticlePolicyError(f"{cfg.target_key}: {exc}") from None
        out_m.append(m_cup)
        out_t.append(t_n - centre)
        centres.append(centre)
    return np.stack(out_m), np.stack(out_t), np.stack(centres)


class ParticleDiffusionPolicy(PreTrainedPolicy):
    """Conditional diffusion over particle trajectories + planning (thesis chapter 4)."""

    config_class = ParticleDiffusionConfig
    name = "particle"

    def __init__(self, config: ParticleDiffusionConfig, dataset_stats: dict | None = None, dataset_meta=None, **kwargs):
        """
        Args:
            config: the policy configuration.
            dataset_stats: LeRobot dataset statistics; the ``min`` / ``max`` of ``action`` and the target cloud
                give the [-1, 1] normalisation bounds (not needed before ``from_pretrained`` loads the buffers).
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
        self.ema_model = None
        if config.ema_decay > 0:  # the averaged weights that sample; not optimised
            self.ema_model = copy.deepcopy(self.model).requires_grad_(False)
            self.register_buffer("ema_updates", torch.zeros((), dtype=torch.long))
        if config.feasibility_arm:  # the arm's chain is read (and checked) now, not at the first plan
            from ..planning.kinematics import load_arm

            load_arm(config.feasibility_arm, config.feasibility_tool_frame)
        self.statistics = ParticleStatistics(config.action_labels)
        self._reach_checked: set[int] = set()  # dataset indices of the training tracks _check_rigid_reach passed
        if dataset_stats is not None:
            self.statistics.set_bounds_from_dataset_stats(dataset_stats, config)
        if dataset_meta is not None:
            prepared_centre = self.statistics.set_feature_stats_from_dataset(dataset_meta, config.n_particles,
                                                                             config.horizon, config.cup_centre)
            if config.cup_centre is None:  # the training data's frame, saved with the checkpoint's config
                config.cup_centre = prepared_centre
        self.reset()

    def get_optim_params(self):
        return self.model.parameters()

    def generate_model_card(self, dataset_repo_id, model_type, license, tags, cfg=None, dataset_meta=None):
        """The plugin's own model card (install line, env, formats, measured results) for ``push_to_hub``."""
        from .card import particle_model_card

        return particle_model_card(self, dataset_repo_id, license=license, tags=tags, cfg=cfg)

    @torch.no_grad()
    def update(self) -> None:
        """After an optimiser step (LeRobot calls it): move the averaged weights towards the model's."""
        if self.ema_model is None:
            return
        n = int(self.ema_updates)
        decay = min(self.config.ema_decay, (1 + n) / (10 + n))
        for avg, p in zip(self.ema_model.parameters(), self.model.parameters()):
            avg.lerp_(p.detach(), 1.0 - decay)
        for avg, b in zip(self.ema_model.buffers(), self.model.buffers()):
            avg.copy_(b)
        self.ema_updates += 1

    def reset(self):
        """Forget the plan; the next ``select_action`` plans again. Call on ``env.reset()``."""
        self.last_plans: list[PlanResult] | None = None
        cls = FullTaskExecution if self.config.protocol == "full" else PlanExecution
        self._execution = cls(self.config, self.predict_action_chunk, lambda: self.last_plans)

    @property
    def servos(self):
        """The closed loop's :class:`~lerobot_particle.planning.closed_loop.PlanServo` per scene (None: open loop)."""
        return self._execution.servos

    @property
    def full_task(self) -> FullTaskExecution | None:
        """The full task's execution (its ``grasps`` and ``place_sources`` per scene); None: lifted."""
        return self._execution if isinstance(self._execution, FullTaskExecution) else None

    def feature_stats(self, label: str) -> FeatureStats:
        """μ_a, Σ_a (eq. 4.8) of an action label or a task sentence naming one."""
        return self.statistics.feature_stats(self.config.action_labels[self.config.label_index(label)])

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """Training loss of eq. 4.5 on a batch of prepared samples, with the augmentation of 4.3.1.

        ``batch["action"]`` (B, T, N, 3) is the trajectory (cup frame, metres), or (B, T·N·3) as
        prepared format 3 stores it (shaped here, so that a LeRobotDataset's batches train
        with or without LeRobot's preprocessor, and a checkpoint of any version resumes on it);
        ``batch[moving_key]`` / ``batch[target_key]`` (B, N, 3) the clouds at frame 0;
        ``batch["task"]`` the B action labels.
        """
        cfg = self.config
        for key in (ACTION, cfg.moving_key, cfg.target_key):
            if key not in batch:
                raise ParticlePolicyError(f"batch: missing {key!r} (have {sorted(batch)}); train on a prepared particle dataset")
        traj = training_track(cfg, batch[ACTION])
        moving, target = batch[cfg.moving_key], batch[cfg.target_key]
        if moving.ndim == 4:  # (B, 1, N, 3) if an observation time axis was kept
            moving, target = moving[:, 0], target[:, 0]
        labels = one_hot_labels(cfg, batch.get(TASK), traj.shape[0], traj.device)
        request = request_condition(cfg, batch, traj.shape[0], traj.device)
        traj, moving, target = traj.float(), moving.float(), target.float()
        if cfg.trajectory_representation == "rigid":
            self._check_rigid_reach(traj, batch.get("index"))
        if self.training and cfg.augment:
            traj, moving, target = aug.augment_training_sample(traj, moving, target, cfg)
        if cfg.random_point_order:
            traj, moving, target = aug.shuffle_point_order(traj, moving, target)
        normalize = self.statistics.normalize
        if cfg.trajectory_representation == "rigid":
            x0 = rigid_motion.motion_from_track(traj, self._translation_scale(traj), cfg.rigid_reference_point)
        else:
            x0 = track_to_image(normalize(traj))
        if cfg.sample_knots:
            x0 = time_knots.to_knots(x0, cfg.sample_knots)
        loss = self.model.compute_loss(x0, normalize(moving), normalize(target), labels, request)
        return loss, {"loss": float(loss.detach())}

    @torch.no_grad()
    def generate_tracks(self, moving_cup, target_cup, tasks, num_candidates: int | None = None,
                        generator: torch.Generator | None = None, request: Tensor | None = None) -> Tensor:
        """M candidate trajectories (B, M, T, N, 3), metres, cup frame, for prepared inputs:
        clouds (B, N, 3) already resampled to N, grid-ordered and in the cup frame; ``request`` (B, 2)
        the fill level and share asked (:func:`request_condition`) of a model conditioned on them."""
        cfg = self.config
        M = int(num_candidates or cfg.num_candidates)
        device = self.statistics.bounds_low.device
        moving = as_cloud_batch(moving_cup, cfg.moving_key).to(device).float()
        target = as_cloud_batch(target_cup, cfg.target_key).to(device).float()
        if moving.shape[1] != cfg.n_particles or target.shape[1] != cfg.n_particles:
            raise ParticlePolicyError(f"generate_tracks: clouds must have N={cfg.n_particles} points, got "
                                      f"{moving.shape[1]} and {target.shape[1]}")
        B = moving.shape[0]
        if cfg.generator == "nearest_demonstration":  # the non-learned reference (policy/reference.py)
            names = [cfg.action_labels[cfg.label_index(t)] for t in ([tasks] * B if isinstance(tasks, str) else tasks)]
            return demonstration_bank(cfg).candidates(moving, target, names, M, cfg.rigid_reference_point)
        labels = one_hot_labels(cfg, tasks, B, device)
        normalize = self.statistics.normalize
        # (B * M, ...): the candidates of one scene side by side
        moving_m, target_m = (normalize(x).repeat_interleave(M, dim=0) for x in (moving, target))
        sampler = self.ema_model if self.ema_model is not None else self.model
        request = None if request is None else request.to(device).repeat_interleave(M, dim=0)
        image = sampler.sample(moving_m, target_m, labels.repeat_interleave(M, dim=0), generator=generator, request=request)
        if cfg.sample_knots:  # the spline through the sampled knots, every frame
            image = time_knots.from_knots(image, cfg.horizon)
        if cfg.trajectory_representation == "rigid":
            tracks = rigid_motion.track_from_motion(image, self._translation_scale(image), moving.repeat_interleave(M, dim=0),
                                                    cfg.rigid_reference_point)
        else:
            tracks = self.statistics.denormalize(image_to_track(image))
        return tracks.reshape(B, M, cfg.horizon, cfg.n_particles, 3)

    def _translation_scale(self, like: Tensor) -> Tensor:
        """Metres per unit of a rigid sample's centroid displacement (3,): ``rigid_translation_scale_m``."""
        return torch.as_tensor(self.config.rigid_translation_scale_m).to(like)

    def _check_rigid_reach(self, traj: Tensor, index: Tensor | None = None) -> None:
        """:func:`~.rigid_motion.check_reach` on the training tracks (B, T, N, 3) not seen yet
        (``index``: their dataset indices; the check's answer never changes)."""
        ids = None if index is None else [int(i) for i in torch.as_tensor(index).reshape(-1)]
        new = list(range(len(traj))) if ids is None else [k for k, i in enumerate(ids) if i not in self._reach_checked]
        if new:
            rigid_motion.check_reach(traj[new], self._translation_scale(traj), self.config)
        if ids is not None:
            self._reach_checked.update(ids[k] for k in new)

    def prepare_observation(self, moving_world, target_world, rng=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Env clouds (B, n ≥ 3, 3) world frame → model inputs (B, N, 3) cup frame + cup centres (B, 3)
        (:func:`prepare_observation`)."""
        return prepare_observation(self.config, moving_world, target_world, rng)

    @torch.no_grad()
    def plan(self, moving_world, target_world, tasks, num_candidates: int | None = None, generator: torch.Generator | None = None,
             robot_state=None, chain=None, held_points_world=None, obstacle_world=None, request=None) -> list[PlanResult]:
        """Plan for B scenes from world-frame clouds (B, n, 3) and task labels (one
        :class:`~lerobot_particle.planning.PlanResult` each).

        A label in ``config.plan_chains`` is planned as its chain of labels (e.g. pick, then pour from the
        pick's predicted end). ``robot_state`` (B, 7 + n) (``observation.state``: tool xyz, quaternion wxyz,
        the n joint angles) enables the feasibility filter when ``config.feasibility_arm`` is set. ``chain``:
        the labels to plan in turn for every scene, whatever its task (the full task's pick, pour, place).
        Per scene or None: ``held_points_world`` the held bottle's body (H, 3), world frame, kept clear of the
        cup (:func:`arm_states`); ``obstacle_world`` the scene cloud (M, 3) to keep clear of (:func:`scene_obstacles`).
        ``request`` (B, 2): the fill level and share asked (:func:`request_condition`; the selection's μ, Σ at it).
        """
        cfg = self.config
        moving = as_numpy(as_cloud_batch(moving_world, cfg.moving_key))
        target = as_numpy(as_cloud_batch(target_world, cfg.target_key))
        tasks = [tasks] * len(moving) if isinstance(tasks, str) else list(tasks)
        arms, obstacles = arm_states(cfg, robot_state, len(moving), held_points_world, moving), obstacle_world or [None] * len(moving)
        planner = Planner(planner_config(cfg, obstacle=any(o is not None for o in obstacles)))

        plans = []
        for b in range(len(moving)):
            asked = None if request is None else request[b:b + 1]

            def sample(moving_w: np.ndarray, target_w: np.ndarray, label: str, asked=asked):
                m, t, centres = self.prepare_observation(moving_w[None], target_w[None])
                cands = self.generate_tracks(torch.as_tensor(m), torch.as_tensor(t), [label], num_candidates, generator, asked)
                return cands.cpu().double().numpy()[0], m[0], t[0], centres[0]

            label = cfg.action_labels[cfg.label_index(tasks[b])]
            labels = tuple(chain) if chain else dict(cfg.plan_chains).get(label, (label,))
            plans.append(planner.plan_chain(labels, moving[b], target[b], sample, stats_at_request(self.feature_stats, asked),
                                            arms[b], obstacles[b]))
        return plans

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """The whole plan as actions (B, K, 7): D_0 (identity) … D_{K-1}."""
        cfg = self.config
        for key in (cfg.moving_key, cfg.target_key):
            if key not in batch:
                raise ParticlePolicyError(f"observation {key!r} missing (have {sorted(batch)})")
        moving, target = batch[cfg.moving_key], batch[cfg.target_key]
        tasks = batch.get(TASK)
        if tasks is None:
            raise ParticlePolicyError(f"batch has no {TASK!r}; give the action label ({cfg.action_labels})")
        plans = self.plan(moving, target, tasks, generator=kwargs.get("generator"), robot_state=batch.get(OBS_STATE),
                          chain=kwargs.get("chain"), held_points_world=kwargs.get("held_points_world"),
                          obstacle_world=scene_obstacles(batch, len(moving)),
                          request=request_condition(cfg, batch, len(moving), "cpu"))
        self.last_plans = plans
        # retimed plans differ in length: hold each one's final pose up to the longest
        longest = max(len(p.actions) for p in plans)
        chunk = np.stack([np.concatenate([p.actions, np.repeat(p.actions[-1:], longest - len(p.actions), 0)]) for p in plans])
        return torch.as_tensor(chunk, device=moving.device if isinstance(moving, Tensor) else "cpu")

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """The next step's action (B, 7) (``relative_pose_wxyz``).

        Open loop (``replan_hz`` = 0, the thesis): the first call after :meth:`reset` plans
        from the observation; call i (0-based) returns D_{min(i+1, K-1)}, the displacement to
        reach the plan's frame i + 1, and after the plan's last frame the final one is held.

        Closed loop: the policy reads the observation every ``control_hz / replan_hz`` calls.
        With ``plan_at_first_tick`` it holds the object still until the first of those ticks
        and plans from that fresh frame, so the reset frame alone does not decide the episode.
        Later ticks correct what is executed
        (:class:`~lerobot_particle.planning.closed_loop.PlanServo`).
        """
        return self._execution.next_action(batch, **kwargs)

    @property
    def plan_executed(self) -> bool:
        """Whether every scene's plan has been commanded to its last frame (what follows holds it)."""
        return self._execution.finished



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
        # the sample's (channels, rows) per timestep: x, y, z of N particles, or one rigid motion
        self.sample_channels, self.sample_rows = (
            (rigid_motion.RIGID_CHANNELS, 1) if config.trajectory_representation == "rigid" else (3, N))
        self.sample_length = config.sample_knots or config.horizon  # knots, or one value per frame
        d_in = 2 * 3 * N + L + (2 if request_conditioned(config) else 0) + (1 if config.condition_on_timestep else 0)
        self.condition_projection = nn.Linear(d_in, config.condition_dim)  # φ
        if config.backbone == "unet2d":
            self.unet = UNet2DConditionModel(
                sample_size=(N, self.sample_length), in_channels=3, out_channels=3,
                down_block_types=tuple(config.down_block_types), up_block_types=tuple(config.up_block_types),
                block_out_channels=tuple(config.block_out_channels), layers_per_block=config.layers_per_block,
                dropout=config.dropout, cross_attention_dim=config.condition_dim,
                attention_head_dim=config.attention_head_dim, norm_num_groups=config.norm_num_groups)
        else:
            self.unet = ConditionalUnet1D(
                input_dim=self.sample_channels * self.sample_rows, cond_dim=config.condition_dim, down_dims=tuple(config.unet1d_down_dims),
                kernel_size=config.unet1d_kernel_size, n_groups=config.unet1d_n_groups,
                step_embed_dim=config.unet1d_step_embed_dim, film_scale=config.unet1d_film_scale)
        self.noise_scheduler = make_noise_scheduler(config)

    def condition(self, moving: Tensor, target: Tensor, labels: Tensor, timesteps: Tensor, keep: Tensor | None = None,
                  request: Tensor | None = None) -> Tensor:
        """c (B, d_c) from normalised clouds (B, N, 3), one-hot labels (B, L), diffusion steps (B,) and,
        for a model conditioned on it, the request (B, 2): fill level and share, in [0, 1] as they are.

        ``keep`` (B,) in {0, 1} zeroes the observation and label of dropped samples: the ∅
        condition of classifier-free guidance (k stays, it is not part of the condition).
        """
        if (request is not None) != request_conditioned(self.config):
            raise ParticlePolicyError("the model is " + ("not " if request is not None else "") + "conditioned on the "
                                      f"request ({REQUEST_KEY}); " + ("drop it" if request is not None else "give it"))
        parts = torch.cat([moving.flatten(1), target.flatten(1), labels, *([] if request is None else [request.to(labels)])], dim=1)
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

    def compute_loss(self, x0: Tensor, moving: Tensor, target: Tensor, labels: Tensor, request: Tensor | None = None) -> Tensor:
        """Eq. 4.5: ‖ε − ε_θ(X_k, c, k)‖² with X_k of eq. 4.4 (or x0-prediction)."""
        B = x0.shape[0]
        noise = torch.randn_like(x0)
        timesteps = torch.randint(0, self.noise_scheduler.config.num_train_timesteps, (B,), device=x0.device).long()
        noisy = self.noise_scheduler.add_noise(x0, noise, timesteps)
        keep = None
        if self.training and self.config.condition_dropout_prob > 0:
            keep = (torch.rand(B, device=x0.device) >= self.config.condition_dropout_prob).to(x0.dtype)
        pred = self.denoise(noisy, timesteps, self.condition(moving, target, labels, timesteps, keep, request))
        goal = noise if self.config.prediction_type == "epsilon" else x0
        return F.mse_loss(pred, goal)

    @torch.no_grad()
    def sample(self, moving: Tensor, target: Tensor, labels: Tensor, generator: torch.Generator | None = None,
               request: Tensor | None = None) -> Tensor:
        """Reverse process (eq. 4.6, 4.7) from X_K ~ N(0, I): samples (B, C, rows, T) in [-1, 1]
        (the image (B, 3, N, T) of the thesis, or (B, 9, 1, T) rigid motions; K knots instead of
        T frames with ``sample_knots``)."""
        cfg = self.config
        B = moving.shape[0]
        dtype = self.condition_projection.weight.dtype
        device = self.condition_projection.weight.device
        x = torch.randn((B, self.sample_channels, self.sample_rows, self.sample_length), generator=generator, dtype=dtype,
                        device=device)
        scheduler = self.noise_scheduler
        scheduler.set_timesteps(cfg.num_inference_steps)
        guided = cfg.guidance_scale != 1.0
        step_kwargs = {"eta": cfg.ddim_eta} if cfg.noise_scheduler_type == "DDIM" else {}
        if cfg.noise_scheduler_type != "DPMSolver":
            step_kwargs["generator"] = generator
        for k in scheduler.timesteps:
            t = torch.full((B,), int(k), device=device, dtype=torch.long)
            if guided:  # eq. 3.17, conditional and ∅ in one batch
                cond = self.condition(moving, target, labels, t, request=request)
                null = self.condition(moving, target, labels, t, keep=torch.zeros(B, device=device, dtype=dtype), request=request)
                eps_c, eps_u = self.denoise(torch.cat([x, x]), torch.cat([t, t]), torch.cat([cond, null])).chunk(2)
                eps = eps_u + cfg.guidance_scale * (eps_c - eps_u)
            else:
                eps = self.denoise(x, t, self.condition(moving, target, labels, t, request=request))
            x = scheduler.step(eps, k, x, **step_kwargs).prev_sample
        return x.clamp(-cfg.clip_sample_range, cfg.clip_sample_range) if cfg.clip_sample else x
