# LeRobot discovers plugins by the lerobot_policy_ distribution name and imports this module;
# importing it registers --policy.type=particle and --env.type=pour (lerobot_particle stays light).
import lerobot_particle.lerobot_env
import lerobot_particle.policy  # noqa: F401
from lerobot_particle.errors import install_lerobot_excepthook

# lerobot-train / lerobot-eval: our typed input errors as one line and exit 2, as in lerobot-particle
install_lerobot_excepthook()
