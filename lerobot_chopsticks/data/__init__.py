"""Demonstrations as LeRobotDataset v3.0 (docs/DATA.md).

``features`` (the dataset schema, shared with ``lerobot-record``), ``trajectory`` (one
demonstration and its checks), ``raw`` (npz / csv / parquet files), ``writer`` (all-or-nothing
writing through LeRobot's API), ``collect`` and ``convert`` (the commands), ``hub`` (push and
dataset card), ``synthetic`` (test and benchmark data).
"""
