"""Pre- and post-processors of ``bc_knn_ensemble``: the learned policies' frame pair, under the name LeRobot looks up."""

from lerobot_chopsticks.policies.common.processors import make_frame_policy_processors

make_bc_knn_ensemble_pre_post_processors = make_frame_policy_processors
