"""LeRobot's ``keyboard_ee`` with held keys that stay held until released.

``KeyboardEndEffectorTeleop.get_teleop_events()`` forgets every pressed key, so a held arrow
moves the tips once, then only at X's autorepeat rate after its delay, and a held shift or ctrl
(which X does not repeat) moves them once. This keeps the movement keys pressed until their
release event; other keys ('r') still count once per press.
"""

from __future__ import annotations

from typing import Any

from lerobot.teleoperators.keyboard import teleop_keyboard
from lerobot.teleoperators.keyboard.teleop_keyboard import KeyboardEndEffectorTeleop


class HeldKeysKeyboardTeleop(KeyboardEndEffectorTeleop):
    def get_teleop_events(self) -> dict[str, Any]:
        if not self.is_connected:
            return super().get_teleop_events()
        key = teleop_keyboard.keyboard.Key
        movement = {key.up, key.down, key.left, key.right, key.shift, key.shift_r, key.ctrl_l, key.ctrl_r}
        held = {k: v for k, v in self.current_pressed.items() if v and k in movement}
        events = super().get_teleop_events()
        self.current_pressed.update(held)
        return events
