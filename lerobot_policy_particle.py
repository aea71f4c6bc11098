# LeRobot discovers plugins by the lerobot_policy_ distribution name and imports this module;
# importing it registers --policy.type=particle and --env.type=pour (lerobot_particle stays light).
import lerobot_particle.lerobot_env
import lerobot_particle.policy  # noqa: F401
