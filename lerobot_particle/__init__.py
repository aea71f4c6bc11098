"""lerobot-particle: learn manipulation from human RGB-D video as 3D particle tracks.

Layers, bottom to top (imports only point downwards):

- ``lerobot_particle.geometry``: every thesis step as a pure numpy function.
- ``lerobot_particle.data``: particle-track dataset format, tracker ingestion, preparation.
- ``lerobot_particle.policy``: the LeRobot policy (configuration / modeling / processor).
- ``lerobot_particle.planning``: candidates -> selection -> correction -> poses.

Importing this package is cheap: it does not import LeRobot, torch or MuJoCo.
"""

__version__ = "0.1.0"
