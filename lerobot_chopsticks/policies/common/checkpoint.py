"""Checks of the weights a policy loads, naming the file.

A corrupt or edited ``model.safetensors`` otherwise loads and fails later, at the first action,
deep in the k-NN or BC code: k-NN buffers of different lengths give rows that index no action (an
IndexError from ``knn.py``), a NaN ``state_std`` the BC network's "no state statistics". LeRobot's
``PreTrainedPolicy.from_pretrained`` loads through the classmethod ``_load_as_safetensor``, the one
place that knows the file; the policies check what they loaded there.
"""

from __future__ import annotations

from typing import Any


class CheckpointError(ValueError):
    """A policy's weights file holds weights the policy cannot act with; the message names the file."""


class CheckedLoad:
    """Mixin (before ``PreTrainedPolicy``): after loading a weights file, ``check_loaded()`` raises
    ValueError for what is wrong, re-raised as :class:`CheckpointError` naming the file."""

    def check_loaded(self) -> None:
        raise NotImplementedError

    @classmethod
    def _load_as_safetensor(cls, model: Any, model_file: str, map_location: str, strict: bool) -> Any:
        model = super()._load_as_safetensor(model, model_file, map_location, strict)
        try:
            model.check_loaded()
        except ValueError as err:
            raise CheckpointError(f"{model_file}: {err}") from None
        return model
