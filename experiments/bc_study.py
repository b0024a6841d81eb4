"""Decisive experiments on why BC fails (issue #11): in-process BC training, rollouts, DAgger.

    .venv/bin/python experiments/bc_study.py open-loop --data outputs/x/data/cube
    .venv/bin/python experiments/bc_study.py rollouts --data outputs/x/data/cube [--eta 0.1]
    .venv/bin/python experiments/bc_study.py dagger --data outputs/x/data/cube --rounds 4
    .venv/bin/python experiments/bc_study.py shadow-labels --data outputs/x/data/cube --episodes 100

``shadow-labels``: DAgger's labeller on the first ``--episodes`` demonstrations' own states,
against their recorded actions.

The trainer is a bare in-memory loop over the project's own BC network and loss
(``policies/noise_bc``), the frame transform of ``frames.py`` and the env of ``sim/env.py``; it is
~20x faster than ``lerobot-train`` and is for sweeps only (every agent of the final table is trained
by ``lerobot-train``). Evaluation is on validation placements: uniform random, seeds
``VALIDATION_START_SEED`` + i (never the Table I grid). DAgger's own rollouts use seeds from
``DAGGER_START_SEED``; its labeller is ``make_labeller``'s (``--labeller``): by default the
mean-style scripted expert run in shadow along the learner's trajectory (its phase counters follow
the learner's states), or versions of it without that history. ``labeller-drives`` lets a labeller
drive the robot itself on the validation placements.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from lerobot.optim.schedulers import CosineDecayWithWarmupSchedulerConfig
from scipy.spatial.transform import Rotation
from torch import Tensor
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

from lerobot_chopsticks.frames import action_from_object_frame, action_to_object_frame, state_to_object_frame
from lerobot_chopsticks.layout import ACTION_DIM, OBJECT, OPENING, POS, QUAT, STATE_DIM
from lerobot_chopsticks.noise import inject_state_noise
from lerobot_chopsticks.policies.common.bc import (
    BCNetwork,
    noise_scales,
    pose_loss,
)
from lerobot_chopsticks.policies.common.mlp import build_mlp
from lerobot_chopsticks.policies.common.settings import BCSettings
from lerobot_chopsticks.reproduce.report import wilson
from lerobot_chopsticks.seeds import DAGGER_START_SEED, VALIDATION_START_SEED

DEPTH_TOLERANCE = 0.003  # m: the depth labeller lifts only with the tip this close above the grasp
# make_labeller's kinds
LABELLERS = ("shadow", "state", "settle", "ramp", "depth", "geometric", "matched", "styled")


@dataclass
class Demos:
    states: np.ndarray  # (N, 11) robot frame
    actions: np.ndarray  # (N, 8) robot frame
    episode: np.ndarray  # (N,)


def load_demos(root: Path, episodes: int | None = None) -> Demos:
    """A collected dataset's frames, or an ``.npz`` written by ``noisy-demos``."""
    import pyarrow.parquet as pq

    if root.suffix == ".npz":
        z = np.load(root)
        d = Demos(z["states"], z["actions"], z["episode"])
        keep = np.ones(len(d.episode), bool) if episodes is None else d.episode < episodes
        return Demos(d.states[keep], d.actions[keep], d.episode[keep])

    table = pq.read_table(sorted((root / "data").rglob("*.parquet")), columns=None)
    states = np.stack(table.column("observation.state").to_numpy(zero_copy_only=False)).astype(np.float64)
    actions = np.stack(table.column("action").to_numpy(zero_copy_only=False)).astype(np.float64)
    episode = table.column("episode_index").to_numpy()
    if episodes is not None:
        keep = episode < episodes
        states, actions, episode = states[keep], actions[keep], episode[keep]
    return Demos(states, actions, episode)


def _sticks_rotation(states: np.ndarray) -> torch.Tensor:
    """(N, 3, 3) rotations of the states' sticks (wxyz quaternions) into the world."""
    matrices = Rotation.from_quat(np.asarray(states)[:, QUAT], scalar_first=True).as_matrix()
    return torch.as_tensor(matrices, dtype=torch.float32)


def to_frame(states: np.ndarray, actions: np.ndarray | None, frame: str):
    """States and actions in ``frame``: robot, object (positions relative to the object) or
    sticks (those relative positions rotated into the state's sticks frame, where the expert
    decides: ``x`` along the sticks, ``y`` towards the top stick)."""
    s = torch.as_tensor(states, dtype=torch.float32)
    a = None if actions is None else torch.as_tensor(actions, dtype=torch.float32)
    if frame in ("object", "sticks"):
        origin = s[:, OBJECT]
        s = state_to_object_frame(s)
        a = None if a is None else action_to_object_frame(a, origin)
    if frame == "sticks":
        to_sticks = _sticks_rotation(states).transpose(1, 2)
        s[:, POS] = (to_sticks @ s[:, POS, None])[..., 0]
        if a is not None:
            a[:, POS] = (to_sticks @ a[:, POS, None])[..., 0]
    return s, a


def from_frame(actions: Tensor, states: np.ndarray, frame: str) -> Tensor:
    """Robot-frame actions from ``frame``'s (the inverse of :func:`to_frame` on the action)."""
    out = actions.clone()
    if frame == "sticks":
        out[:, POS] = (_sticks_rotation(states) @ out[:, POS, None])[..., 0]
    if frame in ("object", "sticks"):
        out = action_from_object_frame(
            out, torch.as_tensor(np.asarray(states)[:, OBJECT], dtype=torch.float32)
        )
    return out


def train(
    states: np.ndarray,
    actions: np.ndarray,
    settings: BCSettings,
    frame: str = "object",
    steps: int = 10_000,
    batch: int = 256,
    seed: int = 1000,
    lr: float = 1e-3,
    weights: np.ndarray | None = None,
    noise_scale: str = "std",
    cosine: bool = False,
    grad_clip: float | None = None,
    epoch_sampling: bool = False,
    phases: np.ndarray | None = None,
    ema: float | None = None,
) -> BCNetwork:
    """The project's BC network trained on (states, actions) with its own loss and noise.

    With ``ema`` the network returned is the exponential moving average of the weights along
    training (decay per step), which smooths the step-to-step drift of the constant learning rate.

    Batches are drawn with replacement, or with ``epoch_sampling`` as lerobot-train's
    EpisodeAwareSampler does: a new permutation each epoch, its last short batch kept. With
    ``phases`` (index into ``PHASES`` per frame) the network is a :class:`PhaseBC` given them.
    """
    torch.manual_seed(seed)
    s, a = to_frame(states, actions, frame)
    net = (BCNetwork if phases is None else PhaseBC)(settings.hidden_dims, settings.residual_pose)
    ph = None if phases is None else torch.as_tensor(phases)
    std, mean = s.std(0), s.mean(0)
    net.set_state_stats({"mean": mean.numpy(), "std": std.numpy()})
    dims = noise_scales(settings)
    # sigma_hat of the paper's noise: the std per dimension (the project's reading), the variance
    # (the paper's words), or 1 ("sigma = eta also achieves comparable performance").
    sigma_hat = {"std": std, "var": std.square(), "unit": torch.ones_like(std)}[noise_scale]
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    # --cosine: LeRobot's scheduler as a config's "scheduler" builds it (no warm-up, decay to 0).
    schedule = CosineDecayWithWarmupSchedulerConfig(0, steps, lr, 0.0).build(opt, steps) if cosine else None
    gen = torch.Generator().manual_seed(seed)
    probs = None if weights is None else torch.as_tensor(weights / weights.sum(), dtype=torch.float64)
    epoch_batches = iter(())
    averaged = None if ema is None else AveragedModel(net, multi_avg_fn=get_ema_multi_avg_fn(ema))
    net.train()
    for _ in range(steps):
        if epoch_sampling:
            idx = next(epoch_batches, None)
            if idx is None:
                epoch_batches = iter(torch.randperm(len(s), generator=gen).split(batch))
                idx = next(epoch_batches)
        elif probs is None:
            idx = torch.randint(len(s), (batch,), generator=gen)
        else:
            idx = torch.multinomial(probs, batch, replacement=True, generator=gen)
        state = s[idx]
        if settings.noise_eta > 0:
            state, _ = inject_state_noise(state, sigma_hat, settings.noise_eta, settings.noise_fraction, dims)
        out = net(state) if ph is None else net(state, ph[idx])
        loss, _ = pose_loss(
            out, a[idx], settings.position_weight, settings.rotation_weight, settings.opening_weight
        )
        opt.zero_grad()
        loss.backward()
        if grad_clip is not None:  # lerobot-train clips at AdamConfig.grad_clip_norm (10)
            torch.nn.utils.clip_grad_norm_(net.parameters(), grad_clip)
        opt.step()
        if schedule is not None:
            schedule.step()
        if averaged is not None:
            averaged.update_parameters(net)
    if averaged is not None:
        net.load_state_dict(averaged.module.state_dict())
    net.eval()
    return net


class Learner:
    """A trained network as a robot-frame policy: state (11,) -> action (8,)."""

    def __init__(self, net: BCNetwork, frame: str):
        self.net, self.frame = net, frame

    def __call__(self, states: np.ndarray) -> np.ndarray:
        states = np.atleast_2d(states)
        with torch.no_grad():
            s, _ = to_frame(states, None, self.frame)
            out = from_frame(self.net(s), states, self.frame)
        return out.numpy().astype(np.float64)


class MeanLearner:
    """Several learners as one policy: the mean of their actions, its quaternion renormalised
    (``rollouts --members N``: tells the members' shared error from each one's own)."""

    def __init__(self, learners: list[Learner]):
        self.learners = learners

    def __call__(self, states: np.ndarray) -> np.ndarray:
        out = np.mean([learner(states) for learner in self.learners], axis=0)
        out[:, QUAT] /= np.linalg.norm(out[:, QUAT], axis=1, keepdims=True)
        return out


def as_policy(nets: list[BCNetwork], frame: str) -> Learner | MeanLearner:
    learners = [Learner(net, frame) for net in nets]
    return learners[0] if len(learners) == 1 else MeanLearner(learners)


def load_net(path: Path, settings: BCSettings) -> BCNetwork:
    net = BCNetwork(settings.hidden_dims, settings.residual_pose)
    net.load_state_dict(torch.load(path))
    return net.eval()


@dataclass
class Episode:
    seed: int
    success: bool
    steps: int
    states: np.ndarray = field(repr=False)
    labels: np.ndarray = field(repr=False)  # the shadow expert's actions at the visited states
    phases: list[str] = field(repr=False)


def make_labeller(task: str, kind: str = "shadow", seed: int | None = None):
    """DAgger's labeller: the mean-style expert run in shadow (``shadow``: its phase and counters
    follow the trajectory), as a function of the state alone (``state``, ``ramp``), with only its
    closing count (``settle``, ``depth``, ``geometric``), in shadow with the style that the state's
    orientation shows (``matched``), or in shadow with the style drawn from ``seed`` (``styled``, as a
    demonstration of that seed's)."""
    from lerobot_chopsticks.layout import orientation_quat
    from lerobot_chopsticks.sim.expert import SETTLE_STEPS, STYLE_RANGES, ScriptedExpert, Style
    from lerobot_chopsticks.sim.expert import _rotate as rotate
    from lerobot_chopsticks.sim.scene import plate_of

    class StateLabeller(ScriptedExpert):
        """The mean-style expert without memory: every call starts from the same phase memory, so
        descend is 'near the descent path', lift is 'squeezed between the sticks' (no settling count)."""

        def act(self, state: np.ndarray) -> np.ndarray:
            self.phase, self._closing = "descend", SETTLE_STEPS
            return super().act(state)

    class SettleLabeller(ScriptedExpert):
        """As ``StateLabeller``, but keeping the one count the state cannot tell: the steps spent
        closing (reset on approach), so that the squeeze settles before the lift."""

        def act(self, state: np.ndarray) -> np.ndarray:
            self.phase = "descend"
            return super().act(state)

    class RampLabeller(StateLabeller):
        """As ``StateLabeller``, but squeezed sticks move at 20 % of the speed, rising to full speed
        over the object's first 3 mm above its rest: a slow start of the lift instead of a count."""

        def __init__(self, task: str, seed: int | None = None):
            super().__init__(task, seed)
            self.rest_z = plate_of(task).top + self.object.half_size  # once, not per step (builds the model)

        def act(self, state: np.ndarray) -> np.ndarray:
            lifted = max(0.0, float(state[OBJECT][2]) - self.rest_z)
            squeezed = state[OPENING] < self._contact + 0.015
            self.style = replace(
                Style(), speed=Style().speed * (min(1.0, 0.2 + lifted / 0.003) if squeezed else 1.0)
            )
            return super().act(state)

    class DepthLabeller(SettleLabeller):
        """As ``SettleLabeller``, but the closing count stops short of the lift while the tip is more
        than ``DEPTH_TOLERANCE`` above the grasp height: a squeeze above the grasp is labelled "keep closing
        and descend", not "lift" (the object held, the grasp height moves with it)."""

        def act(self, state: np.ndarray) -> np.ndarray:
            obj, s = state[OBJECT], self.style
            grasp_quat = orientation_quat(float(self.heading(obj)), s.pitch, s.roll)
            grasp_z = obj[2] - rotate(grasp_quat, self._offset)[2]
            grasp_z = max(grasp_z, obj[2] - self.object.half_size + self._stick_radius + 0.0015)
            if state[2] - grasp_z > DEPTH_TOLERANCE:
                self._closing = min(self._closing, SETTLE_STEPS - 1)
            return super().act(state)

    class GeometricLabeller(SettleLabeller):
        """As ``SettleLabeller``, but without the expert's opening-keyed close rule (close once the
        opening is 20 mrad below open): sticks that began to close away from the grasp, not yet
        squeezed, are labelled "open and descend" instead of "keep closing"."""

        def act(self, state: np.ndarray) -> np.ndarray:
            if self._contact + 0.01 < state[OPENING] < self._opened - 0.02:
                state = state.copy()
                state[OPENING] = self._opened - 0.02  # the rule's bound, which it does not pass
            return super().act(state)

    class MatchedLabeller(ScriptedExpert):
        """The shadow expert whose style's heading offset, pitch and roll are, at every call, those of
        the state's orientation clipped to the styles' ranges: it keeps an orientation a styled
        demonstrator could hold, as the demonstrations do, and turns back only from one outside them."""

        def act(self, state: np.ndarray) -> np.ndarray:
            yaw, pitch, roll = Rotation.from_quat(state[QUAT], scalar_first=True).as_euler("ZYX")
            offset = np.angle(np.exp(1j * (yaw - np.arctan2(state[OBJECT][1], state[OBJECT][0]))))
            self.style = replace(
                self.style,
                yaw_offset=float(np.clip(offset, *STYLE_RANGES["yaw_offset"])),
                pitch=float(np.clip(pitch, *STYLE_RANGES["pitch"])),
                roll=float(np.clip(roll, *STYLE_RANGES["roll"])),
            )
            return super().act(state)

    labellers = {
        "geometric": GeometricLabeller,
        "matched": MatchedLabeller,
        "shadow": ScriptedExpert,
        "state": StateLabeller,
        "settle": SettleLabeller,
        "ramp": RampLabeller,
        "depth": DepthLabeller,
    }
    if kind == "styled":
        return ScriptedExpert(task, seed=seed)
    return labellers[kind](task, seed=None)


def rollout(
    env, policy, task: str, seed: int, beta: float = 0.0, rng=None, labeller: str = "shadow"
) -> Episode:
    """One episode of ``policy`` (or, with probability ``beta`` per step, the expert; ``policy=None``:
    the labeller drives) with DAgger's labeller (``make_labeller``, styled by ``seed``) labelling
    every visited state."""
    expert = make_labeller(task, labeller, seed)
    obs, _ = env.reset(seed=seed)
    states, labels, phases = [], [], []
    done, info, n = False, {}, 0
    while not done:
        state = obs["agent_pos"]
        label = expert.act(state)
        action = label if policy is None or (beta > 0 and rng.random() < beta) else policy(state)[0]
        states.append(state)
        labels.append(label)
        phases.append(expert.phase)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        n += 1
    return Episode(seed, bool(info["is_success"]), n, np.array(states), np.array(labels), phases)


def evaluate(
    policy,
    task: str,
    episodes: int,
    start_seed: int = VALIDATION_START_SEED,
    labeller: str = "shadow",
    object_y: tuple[float, float] | None = None,
    **env_kw,
) -> list[Episode]:
    """``episodes`` rollouts on the random placements of seeds ``start_seed``, ``start_seed + 1``, ...;
    with ``object_y`` = (low, high), on the first of those seeds whose object lies in that band of y."""
    from lerobot_chopsticks.sim.env import ChopsticksEnv

    env = ChopsticksEnv(task, placement="random", **env_kw)
    seeds = itertools.count(start_seed)
    if object_y is not None:
        seeds = (
            s for s in seeds if object_y[0] <= env.reset(seed=s)[0]["agent_pos"][OBJECT][1] <= object_y[1]
        )
    out = [rollout(env, policy, task, s, labeller=labeller) for s in itertools.islice(seeds, episodes)]
    env.close()
    return out


def summarise(episodes: list[Episode]) -> dict:
    return summarise_bools([e.success for e in episodes])


def summarise_bools(successes: list[bool]) -> dict:
    k, n = sum(successes), len(successes)
    return {"success": f"{k}/{n}", "rate": 100.0 * k / n, "ci95": wilson(k, n)}


# ----------------------------------------------------------------------------- privileged BC
PHASES = ("approach", "descend", "close", "lift")


def demo_phases(root: Path, demos: Demos, task: str) -> np.ndarray:
    """The phase of each demonstration frame, replayed by the expert with the episode's own style."""
    import pyarrow.parquet as pq

    from lerobot_chopsticks.sim.expert import ScriptedExpert

    table = pq.read_table(
        sorted((root / "meta" / "episodes").rglob("*.parquet")), columns=["episode_index", "seed"]
    )
    seed_of = dict(
        zip(table.column("episode_index").to_pylist(), table.column("seed").to_pylist(), strict=True)
    )
    expert, last, phases = ScriptedExpert(task), None, []
    for state, episode in zip(demos.states, demos.episode, strict=True):
        if episode != last:
            expert.reset(seed_of[int(episode)])
            last = episode
        expert.act(state)
        phases.append(PHASES.index(expert.phase))
    return np.array(phases)


class PhaseBC(BCNetwork):
    """BC given the expert's phase (one-hot) beside the 11-D state: what the state hides of it."""

    def __init__(self, hidden_dims: list[int], residual_pose: bool = False):
        super().__init__(hidden_dims, residual_pose)
        self.mlp = build_mlp(STATE_DIM + len(PHASES), ACTION_DIM, hidden_dims)

    def forward(self, state: Tensor, phase: Tensor) -> Tensor:
        x = torch.cat([self.normalise(state), torch.nn.functional.one_hot(phase, len(PHASES)).float()], -1)
        return self.pose_from_output(state, self.mlp(x))


def privileged_rollout(env, net: PhaseBC, frame: str, task: str, seed: int) -> Episode:
    """An episode of the privileged agent, the mean-style expert in shadow telling it the phase."""
    from lerobot_chopsticks.sim.expert import ScriptedExpert

    expert = ScriptedExpert(task, seed=None)
    obs, _ = env.reset(seed=seed)
    states, labels, phases = [], [], []
    done, info = False, {}
    while not done:
        state = obs["agent_pos"]
        labels.append(expert.act(state))
        states.append(state)
        phases.append(expert.phase)
        with torch.no_grad():
            s, _ = to_frame(state[None], None, frame)
            out = from_frame(net(s, torch.tensor([PHASES.index(expert.phase)])), state[None], frame)
        obs, _, terminated, truncated, info = env.step(out.numpy()[0].astype(np.float64))
        done = terminated or truncated
    return Episode(seed, bool(info["is_success"]), len(states), np.array(states), np.array(labels), phases)


# ----------------------------------------------------------------------------- takeover
TAKEOVER_POINTS = ("start", "approach+50", "descend", "close", "lift+5", "expert")


def takeover(env, policy, task: str, seed: int, when: str, trace: list | None = None) -> bool:
    """The mean-style expert drives until ``when`` (its phase entered, or N steps into it), the
    policy from there on; ``start`` is the policy alone, ``expert`` the expert alone. ``trace``
    gets one row per policy step: tip above the object (mm), state / commanded / expert opening
    (mrad), the expert's phase."""
    from lerobot_chopsticks.sim.expert import ScriptedExpert

    expert = ScriptedExpert(task, seed=None)
    obs, _ = env.reset(seed=seed)
    phase, _, after = when.partition("+")
    wait = int(after or 0)
    expert_drives, steps_in_phase = when != "start", 0
    while True:
        state = obs["agent_pos"]
        label = expert.act(state)
        if expert_drives and when != "expert" and expert.phase == phase:
            steps_in_phase += 1
            expert_drives = steps_in_phase <= wait
        action = label if expert_drives else policy(state)[0]
        if trace is not None and not expert_drives:
            trace.append(
                {
                    "tip_above_object_mm": round(1000 * float(state[2] - state[OBJECT][2]), 1),
                    "opening_mrad": round(1000 * float(state[OPENING]), 1),
                    "commanded_mrad": round(1000 * float(action[OPENING]), 1),
                    "expert_mrad": round(1000 * float(label[OPENING]), 1),
                    "expert_phase": expert.phase,
                }
            )
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return bool(info["is_success"])


# ----------------------------------------------------------------------------- noisy demonstrations
class OUNoise:
    """Temporally correlated noise on the executed pose command (position m, opening rad)."""

    def __init__(self, rng, pos_std: float, open_std: float, rho: float):
        self.rng, self.rho = rng, rho
        self.std = np.array([pos_std] * 3 + [0.0] * 4 + [open_std])
        self.n = np.zeros(8)

    def reset(self) -> None:
        self.n = self.rng.normal(0.0, 1.0, 8) * self.std

    def __call__(self) -> np.ndarray:
        self.n = self.rho * self.n + np.sqrt(1 - self.rho**2) * self.rng.normal(0.0, 1.0, 8) * self.std
        return self.n


def face_aligned_expert(task: str):
    """The scripted expert with the sticks' heading taken from the cube's faces (world x: the
    cube rests axis-aligned) instead of the object's bearing from the base, turned by the style."""
    from lerobot_chopsticks.sim.expert import ScriptedExpert

    class FaceAlignedExpert(ScriptedExpert):
        def heading(self, obj: np.ndarray) -> float:
            return self.style.yaw_offset

    return FaceAlignedExpert(task)


def scaled_style_expert(task: str, scale: float, face_aligned: bool = False):
    """The scripted expert (or :func:`face_aligned_expert`) whose per-episode style is the mean
    style plus ``scale`` times the drawn style's offset from it: 0 demonstrates one style, 1 the
    collector's spread."""
    from lerobot_chopsticks.sim.expert import ScriptedExpert, Style

    base = type(face_aligned_expert(task)) if face_aligned else ScriptedExpert

    class ScaledStyleExpert(base):
        def reset(self, seed: int | None = None) -> None:
            super().reset(seed)
            mean, drawn = asdict(Style()), asdict(self.style)
            scaled = {k: mean[k] + scale * (drawn[k] - mean[k]) for k in mean}
            scaled["pause_steps"] = round(scaled["pause_steps"])
            self.style = Style(**scaled)
            self._above = np.array([0.0, 0.0, self.style.approach_height])

    return ScaledStyleExpert(task)


def noisy_demos(
    task: str,
    episodes: int,
    pos_std: float,
    open_std: float,
    rho: float,
    out: Path,
    face_aligned: bool = False,
    style_scale: float = 1.0,
):
    """Expert demonstrations (seeded styles, random placements, seeds 0..) whose executed command
    carries OU noise. Two files from the same rollouts: ``out`` labels the states with the clean
    expert action (DART), ``out`` with ``_executed`` added with the executed one (a noisy human
    operator's recorded command). Failed episodes are dropped, as the collector drops them.
    ``face_aligned``: :func:`face_aligned_expert` demonstrates; ``style_scale``: see
    :func:`scaled_style_expert`."""
    from tqdm import tqdm

    from lerobot_chopsticks.sim.env import ChopsticksEnv
    from lerobot_chopsticks.sim.expert import ScriptedExpert

    env = ChopsticksEnv(task, placement="random")
    if style_scale == 1.0:
        expert = face_aligned_expert(task) if face_aligned else ScriptedExpert(task)
    else:
        expert = scaled_style_expert(task, style_scale, face_aligned)
    noise = OUNoise(np.random.default_rng(12345), pos_std, open_std, rho)
    S, A, X, E = [], [], [], []
    seed, kept = 0, 0
    bar = tqdm(total=episodes, desc="noisy demos")
    while kept < episodes:
        obs, _ = env.reset(seed=seed)
        expert.reset(seed)
        noise.reset()
        states, labels, executions = [], [], []
        while True:
            state = obs["agent_pos"]
            clean = expert.act(state)
            executed = clean + noise()
            executed[OPENING] = np.clip(executed[OPENING], 0.0, 0.4)
            states.append(state)
            labels.append(clean)
            executions.append(executed)
            obs, _, terminated, truncated, info = env.step(executed)
            if terminated or truncated:
                break
        seed += 1
        if info["is_success"]:
            S.append(np.array(states))
            A.append(np.array(labels))
            X.append(np.array(executions))
            E.append(np.full(len(states), kept))
            kept += 1
            bar.update(1)
    bar.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(out, states=np.concatenate(S), actions=np.concatenate(A), episode=np.concatenate(E))
    executed_out = out.with_name(out.stem + "_executed.npz")
    np.savez(executed_out, states=np.concatenate(S), actions=np.concatenate(X), episode=np.concatenate(E))
    return {"kept": kept, "simulated": seed}


# ----------------------------------------------------------------------------- keyframes
def keyframe_weights(demos: Demos, window: int, weight: float) -> np.ndarray:
    """Sampling weights that favour the frames near the expert's decisions (Wen et al., "Keyframe-
    Focused Visual Imitation Learning", ICML 2021): ``weight`` within ``window`` steps of a frame
    whose opening command jumps by more than 10 mrad (the close) or whose commanded vertical motion
    turns from down to up (the lift); 1 elsewhere."""
    opening_jump = np.abs(np.diff(demos.actions[:, OPENING], prepend=demos.actions[:1, OPENING])) > 0.01
    dz = demos.actions[:, 2] - demos.states[:, 2]
    turns_up = (dz > 0) & (np.roll(dz, 1) <= 0)
    same_episode = demos.episode == np.roll(demos.episode, 1)
    keys = np.flatnonzero((opening_jump | turns_up) & same_episode)
    near = np.zeros(len(demos.episode), bool)
    for k in keys:
        lo, hi = max(0, k - window), k + window + 1
        near[lo:hi] |= demos.episode[lo:hi] == demos.episode[k]
    return np.where(near, weight, 1.0)


# ----------------------------------------------------------------------------- open loop
def shadow_expert(demos: Demos, task: str, labeller: str = "shadow") -> tuple[np.ndarray, list[str]]:
    """DAgger's labeller (``make_labeller``, as in ``rollout``) along each demonstration: its label
    and its phase at every state (its counters run per episode)."""
    expert = make_labeller(task, labeller)
    labels, phases, last = np.empty_like(demos.actions), [], None
    for i, (state, episode) in enumerate(zip(demos.states, demos.episode, strict=True)):
        if episode != last:
            expert.reset(None)
            last = episode
        labels[i] = expert.act(state)
        phases.append(expert.phase)
    return labels, phases


def shadow_label_gaps(demos: Demos, task: str, episodes: int, labeller: str = "shadow") -> dict:
    """DAgger's labeller (the mean-style expert in shadow, as in ``rollout``) on the demonstrations'
    own states: how far its labels are from the recorded actions of the styled demonstrations."""
    from scipy.spatial.transform import Rotation

    keep = np.isin(demos.episode, np.unique(demos.episode)[:episodes])
    demos = Demos(demos.states[keep], demos.actions[keep], demos.episode[keep])
    labels, actions = shadow_expert(demos, task, labeller)[0], demos.actions
    gaps = {
        "position_mm": 1e3 * np.linalg.norm(labels[:, POS] - actions[:, POS], axis=1),
        "orientation_deg": np.degrees(
            (
                Rotation.from_quat(labels[:, QUAT], scalar_first=True).inv()
                * Rotation.from_quat(actions[:, QUAT], scalar_first=True)
            ).magnitude()
        ),
        "opening_mrad": 1e3 * np.abs(labels[:, OPENING] - actions[:, OPENING]),
    }
    summary = {k: {"median": float(np.median(v)), "p90": float(np.quantile(v, 0.9))} for k, v in gaps.items()}
    return {"episodes": episodes, "frames": len(labels), **summary}


def open_loop_errors(policy, states, actions, phases) -> dict:
    pred = policy(states)
    err_pos = 1000 * np.linalg.norm(pred[:, POS] - actions[:, POS], axis=1)
    step = 1000 * np.linalg.norm(actions[:, POS] - states[:, POS], axis=1)
    dot = np.abs((pred[:, QUAT] * actions[:, QUAT]).sum(1)).clip(max=1)
    err_rot = np.degrees(2 * np.arccos(dot))
    err_open = 1000 * (pred[:, OPENING] - actions[:, OPENING])
    out = {}
    phases = np.array(phases)
    for ph in ("approach", "descend", "close", "lift", "all"):
        m = np.ones(len(phases), bool) if ph == "all" else phases == ph
        if not m.any():
            continue
        out[ph] = {
            "frames": int(m.sum()),
            "pos_err_mm_median": round(float(np.median(err_pos[m])), 2),
            "cmd_step_mm_median": round(float(np.median(step[m])), 2),
            "rot_err_deg_median": round(float(np.median(err_rot[m])), 2),
            "opening_err_mrad_median": round(float(np.median(err_open[m])), 1),
            "opening_abs_err_mrad_p90": round(float(np.percentile(np.abs(err_open[m]), 90)), 1),
        }
    return out


def settings_from(args) -> BCSettings:
    s = BCSettings(noise_eta=args.eta)
    if args.hidden:
        s.hidden_dims = [int(h) for h in args.hidden.split("x")]
    if args.opening_weight is not None:
        s.opening_weight = args.opening_weight
    if args.noise_dims:
        s.noise_dims = args.noise_dims.split(",")
    s.noise_fraction = args.noise_fraction
    s.residual_pose = args.residual
    s.opening_noise_eta = args.opening_eta
    return s


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "mode",
        choices=[
            "open-loop",
            "rollouts",
            "dagger",
            "noisy-demos",
            "takeover",
            "privileged",
            "shadow-labels",
            "labeller-drives",
        ],
    )
    p.add_argument("--data", type=Path, required=True, help="a collected dataset root (one object)")
    p.add_argument("--task", default="cube")
    p.add_argument("--demos", type=int, default=None, help="first N demonstrations (default all)")
    p.add_argument("--frame", default="object", choices=["robot", "object", "sticks"])
    p.add_argument("--eta", type=float, default=0.0)
    p.add_argument("--hidden", default="", help="e.g. 64x32")
    p.add_argument("--noise-dims", default="", help="comma-separated state names (default all)")
    p.add_argument("--noise-fraction", type=float, default=0.2)
    p.add_argument("--opening-weight", type=float, default=None)
    p.add_argument("--steps", type=int, default=10_000)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--episodes", type=int, default=25, help="validation rollouts")
    p.add_argument(
        "--object-y",
        type=float,
        nargs=2,
        default=None,
        metavar=("LOW", "HIGH"),
        help="rollouts, labeller-drives: only validation seeds whose object's y (m) is in this band",
    )
    p.add_argument(
        "--members", type=int, default=1, help="rollouts: average N networks (seeds SEED..SEED+N-1)"
    )
    p.add_argument("--rounds", type=int, default=4, help="DAgger rounds")
    p.add_argument("--round-episodes", type=int, default=50, help="DAgger rollouts per round")
    p.add_argument("--aggregate-steps", type=int, default=None, help="dagger: first N steps per rollout")
    p.add_argument(
        "--demo-share", type=float, default=None, help="dagger: share of each batch from the demonstrations"
    )
    p.add_argument("--no-model-error", action="store_true")
    p.add_argument("--residual", action="store_true", help="BCSettings.residual_pose")
    p.add_argument("--opening-eta", type=float, default=None, help="BCSettings.opening_noise_eta")
    p.add_argument("--cosine", action="store_true", help="cosine-annealed learning rate to 0")
    p.add_argument(
        "--ema", type=float, default=None, help="exponential moving average of the weights (decay)"
    )
    p.add_argument("--grad-clip", type=float, help="clip the gradient norm (lerobot-train: 10)")
    p.add_argument(
        "--relabel-demos", action="store_true", help="dagger: train on the labeller's labels of the demos"
    )
    p.add_argument(
        "--epoch-sampling", action="store_true", help="lerobot-train's order: a permutation per epoch"
    )
    p.add_argument(
        "--labeller",
        choices=LABELLERS,
        default="shadow",
        help="DAgger's labeller (make_labeller)",
    )
    p.add_argument("--keyframe-weight", type=float, default=1.0, help="rollouts: keyframe_weights")
    p.add_argument("--keyframe-window", type=int, default=10, help="rollouts: steps either side")
    p.add_argument("--noise-scale", choices=["std", "var", "unit"], default="std", help="sigma_hat")
    p.add_argument("--save", type=Path, default=None, help="save the (last) network's state_dict here")
    p.add_argument(
        "--load",
        type=Path,
        nargs="+",
        default=None,
        help="takeover, rollouts: networks saved with --save (several: their mean)",
    )
    p.add_argument("--out", type=Path, default=None, help="JSON output")
    p.add_argument("--pos-noise", type=float, default=0.003, help="noisy-demos: m")
    p.add_argument("--open-noise", type=float, default=0.015, help="noisy-demos: rad")
    p.add_argument("--rho", type=float, default=0.95, help="noisy-demos: per-step correlation")
    p.add_argument("--npz", type=Path, default=None, help="noisy-demos: output file")
    p.add_argument("--face-aligned", action="store_true", help="noisy-demos: face_aligned_expert")
    p.add_argument("--style-scale", type=float, default=1.0, help="noisy-demos: scaled_style_expert")
    args = p.parse_args()
    torch.set_num_threads(1)
    env_kw = {"model_error": 0.0, "actuation_noise": 0.0} if args.no_model_error else {}
    settings = settings_from(args)
    if args.mode == "noisy-demos":
        n = args.demos or 500
        print(
            json.dumps(
                noisy_demos(
                    args.task,
                    n,
                    args.pos_noise,
                    args.open_noise,
                    args.rho,
                    args.npz,
                    args.face_aligned,
                    args.style_scale,
                )
            )
        )
        return
    demos = load_demos(args.data, args.demos)
    n_eps = len(np.unique(demos.episode))
    t0 = time.time()
    result: dict = {"args": {k: str(v) for k, v in vars(args).items()}, "settings": asdict(settings)}

    def fit(
        states: np.ndarray,
        actions: np.ndarray,
        weights: np.ndarray | None = None,
        phases=None,
        seed: int = args.seed,
    ) -> BCNetwork:
        return train(
            states,
            actions,
            settings,
            args.frame,
            args.steps,
            seed=seed,
            weights=weights,
            noise_scale=args.noise_scale,
            cosine=args.cosine,
            ema=args.ema,
            grad_clip=args.grad_clip,
            epoch_sampling=args.epoch_sampling,
            phases=phases,
        )

    if args.mode == "open-loop":
        held = demos.episode >= int(0.9 * n_eps)
        net = fit(demos.states[~held], demos.actions[~held])
        phases = shadow_expert(
            Demos(demos.states[held], demos.actions[held], demos.episode[held]), args.task
        )[1]
        result["held_out"] = open_loop_errors(
            Learner(net, args.frame), demos.states[held], demos.actions[held], phases
        )
        phases_train = shadow_expert(
            Demos(demos.states[~held], demos.actions[~held], demos.episode[~held]), args.task
        )[1]
        result["train"] = open_loop_errors(
            Learner(net, args.frame), demos.states[~held], demos.actions[~held], phases_train
        )
    elif args.mode == "privileged":
        from lerobot_chopsticks.sim.env import ChopsticksEnv

        phases = demo_phases(args.data, demos, args.task)
        result["demo_phase_fractions"] = {p: float(np.mean(phases == i)) for i, p in enumerate(PHASES)}
        net = fit(demos.states, demos.actions, phases=phases)
        if args.save:
            torch.save(net.state_dict(), args.save)
        env = ChopsticksEnv(args.task, placement="random", **env_kw)
        seeds = range(VALIDATION_START_SEED, VALIDATION_START_SEED + args.episodes)
        result["validation"] = summarise_bools(
            [privileged_rollout(env, net, args.frame, args.task, s).success for s in seeds]
        )
    elif args.mode == "shadow-labels":
        result["shadow_label_gaps"] = shadow_label_gaps(demos, args.task, args.episodes, args.labeller)
    elif args.mode == "labeller-drives":
        result["validation"] = summarise(
            evaluate(None, args.task, args.episodes, labeller=args.labeller, object_y=args.object_y, **env_kw)
        )
    elif args.mode == "takeover":
        from lerobot_chopsticks.sim.env import ChopsticksEnv

        env = ChopsticksEnv(args.task, placement="random", **env_kw)
        learner = as_policy([load_net(path, settings) for path in args.load], args.frame)
        seeds = range(VALIDATION_START_SEED, VALIDATION_START_SEED + args.episodes)
        result["takeover"] = {
            when: summarise_bools([takeover(env, learner, args.task, s, when) for s in seeds])
            for when in TAKEOVER_POINTS
        }
        trace: list = []  # the first placement, handed over at the start of the descent
        takeover(env, learner, args.task, seeds[0], "descend", trace)
        result["trace_first_placement_from_descent"] = trace[:200]
    elif args.mode == "rollouts":
        weights = None
        if args.keyframe_weight != 1.0:
            weights = keyframe_weights(demos, args.keyframe_window, args.keyframe_weight)
            result["keyframe_fraction"] = float(np.mean(weights > 1))
        if args.load:
            nets = [load_net(path, settings) for path in args.load]
        else:
            nets = [
                fit(demos.states, demos.actions, weights, seed=args.seed + i) for i in range(args.members)
            ]
        if args.save:
            for i, net in enumerate(nets):
                path = args.save if len(nets) == 1 else args.save.with_name(f"{args.save.stem}_{i}.pt")
                torch.save(net.state_dict(), path)
        policy = as_policy(nets, args.frame)
        result["validation"] = summarise(
            evaluate(policy, args.task, args.episodes, object_y=args.object_y, **env_kw)
        )
    else:
        from lerobot_chopsticks.sim.env import ChopsticksEnv

        states, labels = demos.states, demos.actions
        if args.relabel_demos:  # the demonstrations' own actions replaced by the labeller's
            labels = shadow_expert(demos, args.task, args.labeller)[0]
        env = ChopsticksEnv(args.task, placement="random", **env_kw)
        rounds = []
        seed = DAGGER_START_SEED
        n_demos = len(states)
        for r in range(args.rounds + 1):
            weights = None
            if args.demo_share is not None and len(states) > n_demos:
                # Each batch draws this share from the demonstrations, the rest from the rollouts.
                weights = np.where(
                    np.arange(len(states)) < n_demos,
                    args.demo_share / n_demos,
                    (1 - args.demo_share) / (len(states) - n_demos),
                )
            net = fit(states, labels, weights)
            if args.save:
                torch.save(net.state_dict(), args.save.with_name(f"{args.save.stem}_round{r}.pt"))
            learner = Learner(net, args.frame)
            val = summarise(evaluate(learner, args.task, args.episodes, **env_kw))
            rounds.append(
                {"round": r, "labels": len(states), "validation": val, "elapsed_s": round(time.time() - t0)}
            )
            print(json.dumps(rounds[-1]), flush=True)
            if r == args.rounds:
                break
            new = [
                rollout(env, learner, args.task, seed + i, labeller=args.labeller)
                for i in range(args.round_episodes)
            ]
            seed += args.round_episodes
            rounds[-1]["rollout_success"] = summarise(new)["success"]
            keep = slice(args.aggregate_steps)  # None: whole episodes, failed tails too
            states = np.concatenate([states] + [e.states[keep] for e in new])
            labels = np.concatenate([labels] + [e.labels[keep] for e in new])
            if args.save:
                np.savez(args.save.with_name(f"{args.save.stem}_data.npz"), states=states, actions=labels)
        result["rounds"] = rounds
    result["elapsed_s"] = round(time.time() - t0)
    report(result, args.out)


def report(result: dict, out: Path | None) -> None:
    """Print the result as JSON and, given ``out``, write it there."""
    text = json.dumps(result, indent=1)
    print(text)
    if out:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)


if __name__ == "__main__":
    main()
