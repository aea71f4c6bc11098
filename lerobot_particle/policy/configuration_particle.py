"""Configuration of the particle-trajectory diffusion policy (thesis chapter 4, appendix A)."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.configs.types import FeatureType
from lerobot.optim import AdamConfig, DiffuserSchedulerConfig

from ..data.prepared import ACTIONS
from ..geometry import CUP_CENTRES
from ..planning.plan import CORRECTION_TARGETS
from ..planning.planner import POSE_REFERENCES, SPIN_AXES, PlannerConfig
from .amount import AmountLoopConfig
from .errors import ParticlePolicyError
from .optim import FusedAdamConfig
from .reference import check_generator_fields
from .rigid_motion import RIGID_REFERENCES

#: The batch key of the action label (LeRobot carries the task string under it; it has no constant for it).
TASK = "task"
BACKBONES = ("unet2d", "unet1d")
NOISE_SCHEDULERS = ("DDIM", "DDPM", "DPMSolver")
ACTION_REPRESENTATIONS = ("relative_pose_wxyz",)
TRAJECTORY_REPRESENTATIONS = ("points", "rigid")

#: the full task's fingers (their pads' outer faces) keep this far (m) outside the cup (feasibility_finger_clearance_m None)
FULL_TASK_FINGER_CLEARANCE_M = 0.005


@PreTrainedConfig.register_subclass("particle")
@dataclass
class ParticleDiffusionConfig(PreTrainedConfig, PlannerConfig, AmountLoopConfig):
    """Configuration class for :class:`ParticleDiffusionPolicy`.

    The policy generates the moving object's particle trajectory X ∈ R^{3×N×T} (cup frame,
    metres, normalised to [-1, 1]) conditioned on c = φ([P̄_moving, P̄_target, e_a, k])
    (eq. 4.2), then plans with it (thesis 4.3.2, 4.4). Defaults are the compact CPU model
    (``configs/particle_cpu.json``: a 1D temporal UNet (32, 64, 128), X_0-prediction, DDIM with
    2 trailing steps (``benchmarks/sweep_sampler.py``, ``docs/results/denoising_steps``), Adam
    1e-3 — chosen by ``benchmarks/compare_backbones.py``, results in ``docs/results/backbones.md``
    — generating the held object's rigid motion, with the
    least-D² rotation correction); ``configs/particle_thesis.json`` is appendix A exactly (free
    points, the thesis' correction to the mean θ_rel).

    Inputs / outputs (a prepared particle dataset, ``lerobot_particle/data/prepared.py``):
        n_particles: N, particles per cloud (appendix A.2: 25).
        horizon: T, trajectory timesteps per action (appendix A.2: 100). Training reads
            each sample's ``action``, the whole (T, N, 3) track, from its single frame.
        moving_object / target_object: object names; observation keys are
            ``observation.particles.<name>``.
        action_labels: the discrete actions, in one-hot order.
        action_representation: what ``select_action`` returns. ``"relative_pose_wxyz"``: a
            float32 7-vector [x, y, z, qw, qx, qy, qz] = the rigid displacement D_t of the
            held object since the plan's first frame, in the world frame (metres, unit
            quaternion, scalar first): T_world_obj(t) = D_t · T_world_obj(0).

    What is generated: sample_knots (0: every frame, the thesis) generates K knots in time
        instead, through which a Catmull-Rom spline passes at the T frames (smooth by
        construction; ``policy/time_knots.py``). trajectory_representation ``"points"`` is the thesis' free-point
        trajectory X (3 x N x T); ``"rigid"`` (the default) generates the held object's rigid motion (centroid
        displacement + 6-D rotation per frame, 9 x T) and applies it to the observed cloud, so
        every candidate is rigid and starts exactly on the observation (beyond the thesis,
        which lists non-rigid clouds as a weakness in 5.3). rigid_reference: the point that
        motion turns about, "centroid" (the observed cloud's), "axis" (that centroid moved onto
        the round object's symmetry axis, off which the camera's one-sided view shifts it) or
        "axis_middle" (on that axis, halfway between the cloud's ends: steadier in height, yet
        no better on the Franka grid, docs/policy.md; ``policy/rigid_motion.py``); unset, "centroid".

    Backbone (one code path, two sizes):
        backbone: ``"unet2d"`` = diffusers ``UNet2DConditionModel`` on the 3×N×T "image",
            condition through cross attention (thesis 4.3, appendix A.1); ``"unet1d"`` = a
            1D temporal UNet over T with the 3N particle coordinates as channels and FiLM
            conditioning (Chi et al., Diffusion Policy).
        down_block_types / up_block_types / block_out_channels / layers_per_block / dropout /
            attention_head_dim / norm_num_groups: ``UNet2DConditionModel`` arguments.
        condition_dim: d_c, the width of φ's output (the cross-attention / FiLM space).
        condition_on_timestep: put k (as k / num_train_timesteps) into φ's input, as eq. 4.2
            writes it. Both UNets also embed k themselves (sinusoidal + MLP), so this is
            redundant but harmless; kept to follow the thesis.
        unet1d_down_dims / unet1d_kernel_size / unet1d_n_groups / unet1d_step_embed_dim /
            unet1d_film_scale: the 1D UNet (``len(unet1d_down_dims) - 1`` halvings of T).

    Noise scheduler (appendix A.1): noise_scheduler_type (``DDIM``, ``DDPM`` or
        ``DPMSolver`` = DPM-Solver++ multistep), num_train_timesteps, beta_start, beta_end,
        beta_schedule (``scaled_linear``; ``squaredcos_cap_v2`` is the cosine schedule of
        Table 5.1), prediction_type (``epsilon`` or ``sample``), clip_sample,
        clip_sample_range, num_inference_steps, timestep_spacing (diffusers' ``leading``
        as in the thesis, or ``trailing``, which starts few-step sampling at k = K - 1),
        ddim_eta (η of eq. 3.16).

    Classifier-free guidance (thesis 3.3): condition_dropout_prob is the share of training
        samples whose observation and action label are zeroed (∅); guidance_scale is w of
        eq. 3.17 at inference (1.0 = conditional only, one UNet pass per step).

    Weight averaging (beyond the thesis): ema_decay > 0 keeps an exponential moving average
        of the model's weights, updated after every optimiser step (LeRobot calls the
        policy's ``update()``), with diffusers' warm-up ``min(ema_decay, (1 + n) / (10 + n))``;
        sampling then uses the averaged weights. 0 disables it (the thesis trains without).

    Planning (4.3.2, 4.4) and execution: num_candidates M, plan_chains, and the fields it
        inherits from :class:`~lerobot_particle.planning.PlannerConfig` (selection, rotation
        correction, smoothing, anchoring, retiming, pose reference, the arm's feasibility
        search), defined there once.

    Closed loop (beyond the thesis, its 6.3): replan_hz > 0 re-reads the clouds and the arm
        state that often while the plan runs and corrects its execution for the cup's and the
        bottle's observed motion (:mod:`~lerobot_particle.planning.closed_loop`); 0 is the
        thesis' open loop. control_hz is the env's action rate. plan_at_first_tick: the object is
        held still until the first tick, and the plan is made from that fresh frame. Asked for
        part of the content, the loop ends the pour at the amount (the amount_* fields, policy/amount.py).

    Augmentation inside the training step (4.3.1, 5.1): augment, observation_volume_range,
        observation_noise_fraction, trajectory_angle_range (radians), trajectory_scale_range;
        random_point_order shuffles the particle order of every training sample and skips
        grid ordering at inference (the ablation of thesis 5.3.1).
        normalization_margin widens the [-1, 1] bounds (fraction of the span per side).
        cup_centre: the cup frame's origin, "mean" (the cup cloud's centroid, thesis 4.3.1) or
        "axis" (the cup's symmetry axis, :func:`~lerobot_particle.geometry.cup_centre`); it must be
        the one the training data were prepared with (``prepare --cup-centre``; checked at training).
        None (the default): the training dataset's, written into the checkpoint's config; a
        checkpoint from before the field existed reads "mean", the frame it was trained in.
    """

    # Inputs / output structure.
    n_particles: int = 25
    horizon: int = 100
    moving_object: str = "bottle"
    target_object: str = "cup"
    action_labels: tuple[str, ...] = ACTIONS
    action_representation: str = "relative_pose_wxyz"

    # The policy normalises to [-1, 1] itself with bounds saved in its safetensors (see
    # modeling_particle.py); LeRobot's normaliser must leave particles and actions alone.
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.IDENTITY,
            "ENV": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )
    # Each sample is a one-frame episode whose ``action`` is the whole (T, N, 3) track.
    drop_n_last_frames: int = 0

    # What the model generates: "rigid" (the object's rigid motion, 9 x T, applied to the observed cloud;
    # policy/rigid_motion.py) or "points" (the thesis' 3 x N x T). Rigid, because a generated free-point
    # cloud deforms and Kabsch reads that as rotation (docs/policy.md, "What is generated").
    trajectory_representation: str = "rigid"
    # rigid only: the point the motion turns about (rigid_motion.RIGID_REFERENCES); None reads
    # "centroid", which every checkpoint trained before the option used.
    rigid_reference: str | None = None
    # rigid only: metres of the reference point's displacement per unit of the sample, per axis. The
    # demonstrations move the bottle at most 0.40 m horizontally and 0.14 m vertically (0.44 /
    # 0.15 after the 1.1x augmentation scale); training refuses a track that moves beyond it.
    rigid_translation_scale_m: tuple[float, float, float] = (0.5, 0.5, 0.2)
    # The sample's time axis: 0 = one value per trajectory frame (the thesis); K > 0 = K knots of a
    # Catmull-Rom spline through which the T frames pass (policy/time_knots.py): smooth by construction.
    sample_knots: int = 0

    # Backbone.
    backbone: str = "unet1d"
    # UNet2DConditionModel (appendix A.1).
    down_block_types: tuple[str, ...] = ("CrossAttnDownBlock2D", "CrossAttnDownBlock2D", "CrossAttnDownBlock2D", "DownBlock2D")
    up_block_types: tuple[str, ...] = ("UpBlock2D", "CrossAttnUpBlock2D", "CrossAttnUpBlock2D", "CrossAttnUpBlock2D")
    block_out_channels: tuple[int, ...] = (64, 128, 256, 256)
    layers_per_block: int = 2
    dropout: float = 0.1
    attention_head_dim: int = 8
    norm_num_groups: int = 32
    condition_dim: int = 256
    condition_on_timestep: bool = True
    # 1D temporal UNet (Chi et al.).
    unet1d_down_dims: tuple[int, ...] = (32, 64, 128)
    unet1d_kernel_size: int = 5
    unet1d_n_groups: int = 8
    unet1d_step_embed_dim: int = 128
    unet1d_film_scale: bool = True

    # Noise scheduler.
    noise_scheduler_type: str = "DDIM"
    num_train_timesteps: int = 1000
    beta_start: float = 0.0001
    beta_end: float = 0.02
    beta_schedule: str = "scaled_linear"
    prediction_type: str = "sample"
    clip_sample: bool = True
    clip_sample_range: float = 1.0
    num_inference_steps: int = 2
    timestep_spacing: str = "trailing"
    ddim_eta: float = 0.0

    # Classifier-free guidance.
    condition_dropout_prob: float = 0.1
    guidance_scale: float = 1.0

    # Exponential moving average of the weights, used for sampling (0: off).
    ema_decay: float = 0.0

    # What generates the M candidates: "diffusion" (the trained model) or "nearest_demonstration" (the
    # non-learned reference, policy/reference.py: the nearest demonstrations of reference_dataset, replayed).
    generator: str = "diffusion"
    reference_dataset: str | None = None
    # Planning and execution: M, then the fields inherited from planning.PlannerConfig.
    num_candidates: int = 20
    # A task label -> the labels planned and executed in turn, e.g. {"pour": ["pick", "pour"]}:
    # the demonstrations' pour starts in the air after the pick, a robot's pour may start on
    # the table. Off by default: with the bottle starting in the hand the pour alone does better.
    plan_chains: dict = field(default_factory=dict)
    # What the policy executes. "lifted" (the thesis' protocol, 5.2): the bottle starts in the hand and the
    # actions (7,) move it (gym_pour's Pour*-v0). "full": grasp the bottle where it stands (planning/grasp.py),
    # close, plan pick, pour and place from the observation after closing and execute them through the hand's
    # measured pose, set it down, release, back out; the actions (8,): TCP pose, gripper (Pour*Full-v0).
    # Default "lifted"; an env whose action is the full task's (8,) switches it to "full" (validate_features).
    protocol: str = "lifted"
    # the full task's approach: "side" (from the side away from the cup) or "behind" (from the
    # robot's base); None: the feasibility arm's (planning.grasp.GRASP_STYLES)
    grasp_style: str | None = None
    # the table top's height in the world frame (m): where the bottle stands and is set down
    table_z_m: float = 0.0
    # the full task: where no candidate of a re-plan is feasible from either view of the bottle, draw M new
    # candidates and search again, at most this many times (0: execute the one followed longest)
    full_task_redraws: int = 2
    # Closed loop (beyond the thesis; planning/closed_loop.py): replan_hz > 0 re-reads the observation at
    # this rate and servos the plan on the cup's and the bottle's motion. 0: the thesis' open loop.
    # control_hz: the env's action rate (gym_pour: 10).
    replan_hz: float = 0.0
    control_hz: float = 10.0
    # closed loop: hold the object still until the first observation tick and plan from that fresh frame (off:
    # it planned no better than the reset frame on a noisy first frame; docs/policy.md, "Closed loop")
    plan_at_first_tick: bool = False
    # closed loop: also correct a slip of the bottle in the hand (off: noisy; planning.closed_loop.ServoConfig)
    servo_correct_slip: bool = False

    # Augmentation (training only) and normalisation.
    augment: bool = True
    observation_volume_range: tuple[float, float] = (0.9, 1.1)
    observation_noise_fraction: float = 0.01
    trajectory_angle_range: tuple[float, float] = (-math.pi, math.pi)
    trajectory_scale_range: tuple[float, float] = (0.9, 1.1)
    random_point_order: bool = False
    normalization_margin: float = 0.05
    cup_centre: str | None = None

    # Training presets (appendix A.2: Adam 1e-4, cosine schedule with warm-up; the compact
    # default trains at 1e-3, chosen by benchmarks/compare_backbones.py).
    optimizer_lr: float = 1e-3
    optimizer_betas: tuple[float, float] = (0.9, 0.999)
    optimizer_eps: float = 1e-8
    optimizer_weight_decay: float = 0.0
    # torch's fused Adam: one kernel for every parameter instead of a Python loop over them, the
    # same update (benchmarks/bench_train_step.py); False: torch's per-parameter default
    optimizer_fused: bool = True
    scheduler_name: str = "cosine"
    scheduler_warmup_steps: int = 500

    def __post_init__(self):
        super().__post_init__()
        try:
            self.check_values()
        except ParticlePolicyError as exc:
            # lerobot-train's parser (draccus) re-raises this as "Couldn't instantiate class" and
            # drops the message: say it here, so the user learns which field is wrong
            logging.getLogger("lerobot_particle").error("--policy: %s", exc)
            raise

    def check_values(self) -> None:
        """Normalise the tuple fields and refuse inconsistent values (:class:`ParticlePolicyError`)."""
        self.action_labels = tuple(self.action_labels)
        check_generator_fields(self)
        self.check_amount_loop()
        if self.protocol not in ("full", "lifted"):
            raise ParticlePolicyError(f"protocol={self.protocol!r}: expected 'full' (grasp, pour, put back: 8-value TCP + "
                                      f"gripper actions) or 'lifted' (the bottle starts in the hand: 7-value actions)")
        if self.grasp_style not in (None, "side", "behind"):
            raise ParticlePolicyError(f"grasp_style={self.grasp_style!r}: expected 'side', 'behind' or null (the arm's)")
        if self.protocol == "full" and not all(label in self.action_labels for label in ("pick", "pour", "place")):
            raise ParticlePolicyError(f"protocol='full' plans pick, pour and place; the policy's labels are {self.action_labels}")
        self.plan_chains = {str(k): tuple(v) for k, v in dict(self.plan_chains).items()}
        self.stage_steps = {str(k): v for k, v in dict(self.stage_steps).items()}
        for key, steps in self.stage_steps.items():
            if key not in self.action_labels or isinstance(steps, bool) or not isinstance(steps, int) or steps < 2:
                raise ParticlePolicyError(f"stage_steps[{key!r}] = {steps!r}: expected a label among {self.action_labels} "
                                          f"and an int >= 2 (control steps)")
        for key, chain in self.plan_chains.items():
            unknown = [label for label in (key, *chain) if label not in self.action_labels]
            if unknown or not chain:
                raise ParticlePolicyError(f"plan_chains[{key!r}] = {chain}: labels must be among {self.action_labels}")
        if isinstance(self.pour_point_correction, str):  # --policy.pour_point_correction=pour
            self.pour_point_correction = (self.pour_point_correction,)
        self.pour_point_correction = tuple(str(label) for label in self.pour_point_correction)
        unknown = [label for label in self.pour_point_correction if label not in self.action_labels]
        if unknown:
            raise ParticlePolicyError(f"pour_point_correction: {unknown} not among the action labels {self.action_labels}; "
                                      f"name the labels whose pour point to correct (e.g. [pour]) or [] for none")
        if self.feasibility_arm is not None:
            from ..geometry import GeometryError
            from ..planning import KNOWN_ARMS, description_path

            try:
                description_path(self.feasibility_arm)
            except GeometryError as err:
                raise ParticlePolicyError(f"feasibility_arm: expected one of {sorted(KNOWN_ARMS)}, the path of a URDF / "
                                          f"MJCF robot description, or None; {err}") from err
        lifts = self.feasibility_lifts_m or ()
        if (not self.feasibility_spins_deg or self.feasibility_spins_deg[0] != 0 or not 0 < self.feasibility_spin_fraction <= 1
                or not all(isinstance(h, int | float) and not isinstance(h, bool) and 0 <= h <= 0.2 for h in lifts)):
            raise ParticlePolicyError(f"feasibility_spins_deg must start with 0 (the plan as generated), got "
                                      f"{self.feasibility_spins_deg}; feasibility_spin_fraction in (0, 1], got "
                                      f"{self.feasibility_spin_fraction}; feasibility_lifts_m None or metres in [0, 0.2] "
                                      f"(e.g. [0, 0.04, 0.08]), got {list(lifts)}")
        if self.feasibility_target_clearance_m is not None and not 0.0 <= self.feasibility_target_clearance_m <= 0.3:
            raise ParticlePolicyError(f"feasibility_target_clearance_m: expected None (off) or metres in [0, 0.3] (e.g. "
                                      f"0.05: half the hand's width), got {self.feasibility_target_clearance_m!r}")
        if self.feasibility_finger_clearance_m is not None and not 0.0 <= self.feasibility_finger_clearance_m <= 0.1:
            raise ParticlePolicyError(f"feasibility_finger_clearance_m: expected None (the full task: {FULL_TASK_FINGER_CLEARANCE_M}"
                                      f" m; lifted: off) or metres in [0, 0.1], got {self.feasibility_finger_clearance_m!r}")
        if self.feasibility_floor_clearance_m is not None and not 0.0 <= self.feasibility_floor_clearance_m <= 0.5:
            raise ParticlePolicyError(f"feasibility_floor_clearance_m: expected None (off) or metres in [0, 0.5] (e.g. "
                                      f"0.08: link radius + housing), got {self.feasibility_floor_clearance_m!r}")
        if self.feasibility_spin_axis not in SPIN_AXES:
            raise ParticlePolicyError(f"feasibility_spin_axis: expected one of {SPIN_AXES} ('cloud': the observed "
                                      f"cloud's axis, 'tool': through the tool point), got {self.feasibility_spin_axis!r}")
        if self.pose_reference not in POSE_REFERENCES:
            raise ParticlePolicyError(f"pose_reference: expected 'previous' (thesis) or 'first', got {self.pose_reference!r}")
        if self.cup_centre is not None and self.cup_centre not in CUP_CENTRES:
            raise ParticlePolicyError(f"cup_centre: expected one of {CUP_CENTRES} ('mean': the thesis) or None (the "
                                      f"training dataset's), got {self.cup_centre!r}")
        if self.correction_target not in CORRECTION_TARGETS:
            raise ParticlePolicyError(f"correction_target: expected one of {CORRECTION_TARGETS} ('mean': the thesis), got "
                                      f"{self.correction_target!r}")
        if not 0.0 <= self.start_anchor_fraction <= 1.0:
            raise ParticlePolicyError(f"start_anchor_fraction: expected [0, 1], got {self.start_anchor_fraction}")
        if self.trajectory_representation not in TRAJECTORY_REPRESENTATIONS:
            raise ParticlePolicyError(f"trajectory_representation: expected one of {TRAJECTORY_REPRESENTATIONS}, "
                                      f"got {self.trajectory_representation!r}")
        if self.rigid_reference is not None and self.rigid_reference not in RIGID_REFERENCES:
            raise ParticlePolicyError(f"rigid_reference: expected one of {RIGID_REFERENCES} ('centroid': the observed "
                                      f"cloud's; 'axis': on a round object's symmetry axis; 'axis_middle': on it, halfway between "
                                      f"the cloud's ends), got {self.rigid_reference!r}")
        if self.trajectory_representation == "rigid" and self.backbone != "unet1d":
            raise ParticlePolicyError("trajectory_representation='rigid' (the default) needs backbone='unet1d' (a 9 x T "
                                      "sample has no particle axis for the 2D UNet); for the 2D UNet pass "
                                      "--policy.trajectory_representation=points")
        self.rigid_translation_scale_m = tuple(float(v) for v in self.rigid_translation_scale_m)
        if len(self.rigid_translation_scale_m) != 3 or not all(math.isfinite(v) and v > 0 for v in self.rigid_translation_scale_m):
            raise ParticlePolicyError(f"rigid_translation_scale_m: expected three positive metres (x, y, z), got "
                                      f"{self.rigid_translation_scale_m}")
        if self.backbone not in BACKBONES:
            raise ParticlePolicyError(f"backbone: expected one of {BACKBONES}, got {self.backbone!r}")
        if self.noise_scheduler_type not in NOISE_SCHEDULERS:
            raise ParticlePolicyError(
                f"noise_scheduler_type: expected one of {NOISE_SCHEDULERS}, got {self.noise_scheduler_type!r}")
        if self.prediction_type not in ("epsilon", "sample"):
            raise ParticlePolicyError(f"prediction_type: expected 'epsilon' or 'sample', got {self.prediction_type!r}")
        if self.action_representation not in ACTION_REPRESENTATIONS:
            raise ParticlePolicyError(
                f"action_representation: expected one of {ACTION_REPRESENTATIONS}, got {self.action_representation!r}")
        if self.n_particles < 3 or self.horizon < 2:
            raise ParticlePolicyError(f"n_particles >= 3 and horizon >= 2 needed, got {self.n_particles}, {self.horizon}")
        if len(set(self.action_labels)) != len(self.action_labels) or not self.action_labels:
            raise ParticlePolicyError(f"action_labels: expected distinct labels, got {self.action_labels}")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ParticlePolicyError(f"ema_decay: expected [0, 1) (0 disables the weight average), got {self.ema_decay}")
        if not 0.0 <= self.condition_dropout_prob < 1.0:
            raise ParticlePolicyError(f"condition_dropout_prob: expected [0, 1), got {self.condition_dropout_prob}")
        if not (math.isfinite(self.control_hz) and self.control_hz > 0):
            raise ParticlePolicyError(f"control_hz: expected the env's action rate in Hz (> 0, gym_pour: 10), got {self.control_hz}")
        if not (math.isfinite(self.replan_hz) and 0.0 <= self.replan_hz <= self.control_hz):
            raise ParticlePolicyError(f"replan_hz: expected 0 (open loop) up to control_hz={self.control_hz} (observe every step), "
                                      f"got {self.replan_hz}")
        if self.num_candidates < 1 or self.num_inference_steps < 1 or self.full_task_redraws < 0:
            raise ParticlePolicyError(f"num_candidates and num_inference_steps must be >= 1 and full_task_redraws >= 0, got "
                                      f"{self.num_candidates}, {self.num_inference_steps}, {self.full_task_redraws}")
        if self.sample_knots and not 4 <= self.sample_knots <= self.horizon:
            raise ParticlePolicyError(f"sample_knots: expected 0 (one value per frame) or 4..horizon={self.horizon} "
                                      f"knots, got {self.sample_knots}")
        if self.backbone == "unet1d":
            halvings = len(self.unet1d_down_dims) - 1
            length, name = (self.sample_knots, "sample_knots") if self.sample_knots else (self.horizon, "horizon")
            if length % (2**halvings) != 0:
                raise ParticlePolicyError(
                    f"{name} {length} must be divisible by 2^{halvings} for unet1d_down_dims={self.unet1d_down_dims}")
        elif len(self.down_block_types) != len(self.block_out_channels) or len(self.up_block_types) != len(self.block_out_channels):
            raise ParticlePolicyError("down_block_types, up_block_types and block_out_channels must have the same length")

    # --- keys and labels ----------------------------------------------------------------
    @property
    def moving_key(self) -> str:
        return f"observation.particles.{self.moving_object}"

    @property
    def target_key(self) -> str:
        return f"observation.particles.{self.target_object}"

    def label_index(self, label: str) -> int:
        """Index of an action label in ``action_labels``: an exact label, or a task sentence
        containing exactly one label word ("pour the grains into the cup" → pour)."""
        text = str(label).strip().lower()
        if text in self.action_labels:
            return self.action_labels.index(text)
        words = set(text.replace(",", " ").replace(".", " ").split())
        hits = [a for a in self.action_labels if a in words]
        if len(hits) == 1:
            return self.action_labels.index(hits[0])
        raise ParticlePolicyError(f"task {label!r}: unknown action label; expected one of {self.action_labels}")

    # --- LeRobot hooks ------------------------------------------------------------------
    def get_optimizer_preset(self) -> AdamConfig:
        kind = FusedAdamConfig if self.optimizer_fused else AdamConfig
        return kind(lr=self.optimizer_lr, betas=self.optimizer_betas, eps=self.optimizer_eps,
                    weight_decay=self.optimizer_weight_decay)

    def get_scheduler_preset(self) -> DiffuserSchedulerConfig:
        return DiffuserSchedulerConfig(name=self.scheduler_name, num_warmup_steps=self.scheduler_warmup_steps)

    @property
    def rigid_reference_point(self) -> str:
        """What a rigid sample's motion turns about: ``rigid_reference``, or "centroid" where it is unset."""
        return self.rigid_reference or "centroid"

    @property
    def cup_frame_origin(self) -> str:
        """The cup frame the policy reads observations in: ``cup_centre``, or "mean" where it is unset."""
        return self.cup_centre or "mean"

    def validate_features(self) -> None:
        """The inputs must hold both objects' clouds (N, 3); a dataset's ``action`` must be (T, N, 3).

        A new policy takes N and T from the dataset it is trained on (``prepare --points``,
        ``--timesteps``), as LeRobot's policies take their input shapes from the data; a
        pretrained one keeps its own, and a dataset of another size is an error naming both."""
        action = (self.output_features or {}).get("action")
        # In lerobot-eval the env's (7,) pose action replaces the dataset's, and the env's
        # clouds may have any number of points >= 3 (the policy resamples them to N).
        env_side = action is not None and tuple(action.shape) in ((7,), (8,))
        if env_side:  # the env's action says which protocol it runs: (8,) TCP + gripper is the full task
            self.protocol = "full" if tuple(action.shape) == (8,) else "lifted"
        track_shape = None if env_side or action is None else self._track_shape(tuple(action.shape))
        if track_shape is not None and self.pretrained_path is None:
            horizon, n_particles = track_shape
            if (horizon, n_particles) != (self.horizon, self.n_particles):
                logging.getLogger(__name__).info(
                    "particle policy: N=%d points, T=%d steps, read from the dataset (config: N=%d, T=%d)",
                    n_particles, horizon, self.n_particles, self.horizon)
                self.n_particles, self.horizon = n_particles, horizon
                self.check_values()
        if not env_side and action is None and any(k.endswith(".valid") for k in self.input_features or {}):
            raise ParticlePolicyError("the dataset is a raw particle-track dataset (per-frame clouds with validity, no "
                                      "(T, N, 3) track as 'action'); prepare it first: `lerobot-particle prepare --raw "
                                      "RAW --output PREPARED`, then train on PREPARED")
        expected = (self.n_particles, 3)
        for key in (self.moving_key, self.target_key):
            ft = self.input_features.get(key) if self.input_features else None
            if ft is None:
                have = sorted(self.input_features or {})
                raise ParticlePolicyError(
                    f"input feature {key!r} missing (have {have}); train on a prepared particle dataset "
                    f"(`lerobot-particle prepare`) or set --policy.moving_object / --policy.target_object")
            shape = tuple(ft.shape)
            ok = (len(shape) == 2 and shape[1] == 3 and shape[0] >= 3) if env_side else shape == expected
            if not ok:
                raise ParticlePolicyError(f"input feature {key!r}: expected shape {expected}, got {shape}; the policy "
                                          f"has N={self.n_particles} points: prepare the dataset with --points "
                                          f"{self.n_particles}, or train a new policy on it")
        track = (self.horizon, self.n_particles, 3)
        flat = (self.horizon * self.n_particles * 3,)
        if action is not None and action.type is FeatureType.ACTION and tuple(action.shape) not in (track, flat, (7,), (8,)):
            raise ParticlePolicyError(
                f"output feature 'action': expected {flat} or {track} (a prepared particle dataset's track, stored "
                f"flat or not) or (7,) (an env pose), got {tuple(action.shape)}")

    def _track_shape(self, shape: tuple) -> tuple[int, int] | None:
        """(T, N) of a dataset's ``action`` feature: (T, N, 3) (prepared format 2), or (T·N·3,)
        (format 3, flat) with N read from the clouds' (N, 3); None for any other shape (checked later)."""
        if len(shape) == 3:
            return int(shape[0]), int(shape[1])
        cloud = (self.input_features or {}).get(self.moving_key)
        if len(shape) != 1 or cloud is None or len(cloud.shape) != 2:
            return None
        n = int(cloud.shape[0])
        if n < 1 or shape[0] % (3 * n):
            raise ParticlePolicyError(f"output feature 'action': {shape[0]} values are no track of the {n} points of "
                                      f"{self.moving_key!r} (T x {n} x 3); re-run `lerobot-particle prepare`")
        return shape[0] // (3 * n), n

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None  # the stored action is already the (T, N, 3) track

    @property
    def reward_delta_indices(self) -> None:
        return None
