"""The LeRobot policy ``particle`` (configuration / modeling / processor, as LeRobot lays out
its own policies). Importing this package registers ``--policy.type=particle``; it imports
torch and LeRobot, unlike :mod:`lerobot_particle` itself."""

from .configuration_particle import ParticleDiffusionConfig
from .errors import ParticlePolicyError
from .modeling_particle import ParticleDiffusionPolicy
from .processor_particle import make_particle_pre_post_processors

__all__ = [
    "ParticleDiffusionConfig",
    "ParticleDiffusionPolicy",
    "ParticlePolicyError",
    "make_particle_pre_post_processors",
]
