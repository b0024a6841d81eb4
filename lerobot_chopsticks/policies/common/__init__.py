"""The core the learned policies share, as LeRobot's ``policies/common/`` is for its policies.

- ``settings``: the config classes (cheap to import): :class:`PoseWeights`, the weights of the pose
  error, shared by the BC loss and the k-NN distance; :class:`BCSettings`; :class:`KnnSettings`;
- ``mlp``: the fully connected network (also used by the MuJoCo noise experiments);
- ``bc``: the BC network, its loss and its noise injection;
- ``knn``: the k-NN's features, k-d tree, index and state history;
- ``stats``: the dataset's states and their statistics in the policy's frame;
- ``checkpoint``: the check of the weights a policy loads, naming the file;
- ``processors``: the processor factory (the frame pair) that their ``processor_*`` modules name.

``noise_bc``, ``knn`` and ``bc_knn_ensemble`` import from here; no policy imports another one's
``modeling_*`` module. Nothing here registers a type.
"""
