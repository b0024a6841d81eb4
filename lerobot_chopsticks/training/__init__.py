"""LeRobot's training over a dataset held in memory (``lerobot-chopsticks train``, the pipeline's trainer).

:mod:`.memory` holds the frames and answers a batch at a time; :mod:`.train` is ``lerobot-train``'s
loop of LeRobot's own pieces over them. :mod:`.minibatch` is the loop of the trainers over bare
tensors (noise_gym's, the research scripts', the benchmarks'). Nothing here is imported by the
plugin's registration.
"""
