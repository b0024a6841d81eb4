"""What the research scripts of ``experiments/`` share (none of it ships in the wheel).

- ``demos``: a dataset's frames in memory, their frames of reference, the expert's phases;
- ``bc_trainer``: the in-memory BC trainer and its networks as robot-frame policies;
- ``labellers``: DAgger's labellers (the scripted expert in shadow and versions of it);
- ``rollouts``: rollouts on validation placements, hand-overs, open-loop errors, the JSON report;
- ``noisy_demos``: demonstrations with noise on the executed command.

The scripts run as ``.venv/bin/python experiments/<script>.py``, so this folder is on their path and
they import ``common.<module>``.
"""
