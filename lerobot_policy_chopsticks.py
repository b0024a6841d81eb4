"""Entry module for LeRobot's plugin discovery.

LeRobot imports the module named after every installed distribution whose name starts
with ``lerobot_policy_`` (``register_third_party_plugins``); importing it registers the
policies, the env, the robot and the teleoperators of :mod:`lerobot_chopsticks`.
"""

import lerobot_chopsticks  # noqa: F401
