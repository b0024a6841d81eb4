"""The two places that lean on LeRobot's internals, pinned so that a LeRobot upgrade that moves
them fails here, loudly, instead of silently slowing or breaking the package:

- ``data/writer.py`` swaps ``lerobot.datasets.dataset_writer.embed_images`` for the identity on
  tables without images while it writes (paper-scale collection would otherwise spend most of its
  time there); if LeRobot stopped calling it by that name, the swap would be a silent no-op;
- ``frames.py``'s two steps subclass LeRobot's relative/absolute action steps so that
  ``make_pre_post_processors(pretrained_path=...)`` re-links them after loading: pinned by
  ``tests/test_frames.py::test_pair_is_relinked_after_loading``.
"""

import contextlib

import lerobot.datasets.dataset_writer as dataset_writer

from lerobot_chopsticks.data import writer
from lerobot_chopsticks.data.synthetic import synthetic_trajectory


def test_lerobot_saves_each_episode_through_the_embed_images_the_writer_swaps(tmp_path, monkeypatch):
    calls = []
    original = dataset_writer.embed_images

    def spy(dataset):
        calls.append(len(dataset))
        return original(dataset)

    monkeypatch.setattr(dataset_writer, "embed_images", spy)
    episodes = [synthetic_trajectory(seed, length=20) for seed in range(2)]
    # Without the swap, LeRobot's save_episode goes through dataset_writer.embed_images per episode.
    with monkeypatch.context() as m:
        m.setattr(writer, "_skip_noop_image_embedding", contextlib.nullcontext)
        writer.write_dataset(episodes, tmp_path / "plain", "t/x", "ball14")
    assert len(calls) >= len(episodes) and all(calls)
    # With it, the image-less episodes skip it, and LeRobot's function is put back afterwards.
    calls.clear()
    writer.write_dataset(episodes, tmp_path / "swapped", "t/x", "ball14")
    assert calls == [] and dataset_writer.embed_images is spy
