"""One ``PourHuman-v0`` demonstration as an RGB-D recording in the TUM RGB-D layout.

What a depth camera would record of the demonstration, in the folder
``lerobot-particle ingest-rgbd`` reads (:mod:`~lerobot_particle.data.rgbd_recording`): the
front camera's colour frames, its depth frames with sensor noise (std growing with z²,
``depth_noise_std_at_1m`` at 1 m; the far background beyond the 16-bit range reads 0, no
reading), ``camera.json``, the first frame's masks from the simulator's segmentation and
``phases.json`` from the demonstrator's phase labels. The true object poses come back for
checks; nothing of them is in the folder.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..data.errors import ParticleDataError
from ..data.rgbd_recording import TUM_DEPTH_SCALE, phase_ranges, write_tum_rgbd
from .collect import CAMERA_FPS, DATASET_FPS, OBJECTS, camera_model


def export_human_demo(folder, *, seed: int, configuration, image_hw=(240, 320), depth_noise_std_at_1m: float = 0.002,
                      appearance: str = "default", n_grains: int = 60, depth_scale: float = TUM_DEPTH_SCALE,
                      env=None) -> dict[str, np.ndarray]:
    """Run one human demonstration (env seed ``seed``, a grid ``configuration`` like ``"A1->C1"``)
    and write it as a TUM RGB-D recording at ``folder`` (new or empty).

    ``env``: a ``PourHuman-v0`` env to reuse (its image size, appearance and frame rate win); None
    makes one recording at collect's camera rate (``sim.collect.CAMERA_FPS``, 20 frames a second).
    Returns the true poses per frame: {"bottle": (T, 4, 4), "cup": (T, 4, 4)} world frame."""
    import gymnasium as gym

    import gym_pour
    from gym_pour.perception import noisy_depth

    folder = Path(folder)
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise ParticleDataError(f"{folder}: exists and is not an empty folder; export the recording into a new one")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParticleDataError(f"seed {seed!r}: expected an integer >= 0")
    if not (isinstance(depth_noise_std_at_1m, (int, float)) and depth_noise_std_at_1m >= 0):
        raise ParticleDataError(f"depth_noise_std_at_1m {depth_noise_std_at_1m!r}: expected metres >= 0")
    gym_pour.get_configuration(configuration)  # PourEnvError naming the valid configurations
    own = env is None
    if own:  # the camera's frame rate is collect's (20 frames a second)
        from gym_pour.tasks import task_for

        hz = CAMERA_FPS["pixel"]
        env = gym.make("gym_pour/PourHuman-v0", image_size=tuple(image_hw), obs_every=0, appearance=appearance,
                       control_hz=hz, max_episode_steps=task_for(None).max_episode_steps * hz // DATASET_FPS)
    try:
        base = env.unwrapped
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x52474244]))  # "RGBD"
        _, info = env.reset(seed=int(seed), options={"configuration": configuration, "n_grains": int(n_grains)})
        camera = camera_model(env)
        fps = int(env.metadata["render_fps"])
        rgb, depth, labels = base.render_views()
        masks = {name: labels == gym_pour.scene.LABELS[name] for name in OBJECTS}
        for name, mask in masks.items():
            if not mask.any():
                raise ParticleDataError(f"seed {seed}: the {name} is not visible in the first frame ({configuration})")
        colour, depths = [rgb], [noisy_depth(depth, rng, depth_noise_std_at_1m)]
        poses = {name: [info[f"T_world_{name}"]] for name in OBJECTS}
        phases = [info["phase"]]
        action = base.bottle_pose()  # ignored by the human demonstrator
        while True:
            _, _, terminated, truncated, info = env.step(action)
            if info.get("sim_fault"):
                raise ParticleDataError(f"seed {seed}: simulation fault {info['sim_fault']!r} ({configuration})")
            rgb, depth, _ = base.render_views()
            colour.append(rgb)
            depths.append(noisy_depth(depth, rng, depth_noise_std_at_1m))
            for name in OBJECTS:
                poses[name].append(info[f"T_world_{name}"])
            phases.append(info["phase"])
            if terminated or truncated:
                break
    finally:
        if own:
            env.close()
    write_tum_rgbd(folder, colour, depths, fps, camera, masks, phases=phase_ranges(phases), depth_scale=depth_scale)
    return {name: np.stack([np.asarray(p, dtype=np.float64) for p in poses[name]]) for name in OBJECTS}
