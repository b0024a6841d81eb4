"""Pre- and post-processors of ``knn``: the learned policies' frame pair, under the name LeRobot looks up."""

from lerobot_chopsticks.policies.common.processors import make_frame_policy_processors

make_knn_pre_post_processors = make_frame_policy_processors
