"""lerobot-particle: learn manipulation from human RGB-D video as 3D particle tracks.

Layers, bottom to top (imports only point downwards):

- ``lerobot_particle.geometry``: every thesis step as a pure numpy function.
- ``lerobot_particle.planning``: candidates -> selection -> correction -> poses -> the arm's
  feasibility -> actions (pure numpy, on geometry).
- ``lerobot_particle.data``: particle-track dataset formats, tracker ingestion, preparation.
- ``lerobot_particle.policy``: the LeRobot policy (configuration / modeling / processor), on
  the three above.
- the edges: ``sim`` (simulated demonstrations), ``baseline`` (robot demonstrations for visual
  policies), ``evaluation`` (grid evaluation and reports; the main job in
  ``evaluation/main_job.py``, the experiment runners in ``evaluation/experiments.py``, the
  experiments' splits in ``evaluation/registry.py``), ``lerobot_env`` (``--env.type=pour``),
  ``synthetic_demo``, ``viewer``, and the command line, the package ``cli/`` (one module per
  group of subcommands). The environments are a package of their own, ``gym_pour``, which
  imports nothing of this one.

Importing this package is cheap: it does not import LeRobot, torch or MuJoCo.
"""

__version__ = "0.1.0"
