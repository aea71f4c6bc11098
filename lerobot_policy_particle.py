import lerobot_particle  # noqa: F401  LeRobot discovers plugins by the lerobot_policy_ distribution name
