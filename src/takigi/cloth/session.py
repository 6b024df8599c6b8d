"""A garment simulated over a clip, from the bind-pose drape: what the bake, the tests
and the bench all run.

The simulation clock is the clip's (seconds from its first frame). It starts at
-(settle_s + lead_in_s) with the relaxed drape at rest in the bind pose (kamae, where the
figure stands at the clip's start): settle_s of hanging still (with the drag
SETTLE_DRAG, so the relaxed drape comes to rest sooner), then lead_in_s blending
into the clip's first pose (takigi.cloth.drive.Rig), then the clip. The state at time T
is therefore a pure function of (garment, clip, settings, T): every run steps from the
same start at the same fixed dt.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from takigi.cloth import drive
from takigi.cloth.colliders import Capsule, default_capsules
from takigi.cloth.garment import Garment, default_garment
from takigi.cloth.solver import Settings, Solver, relax
from takigi.errors import InputError
from takigi.motion.clip import Clip

CHUNK_STEPS = 600   # the bones' tracks are computed this many steps at a time
SETTLE_DRAG = 4.0   # 1/s, while the drape settles before the motion


@dataclass
class Setup:
    """A relaxed garment, its capsules (and their masks), and the solver settings."""

    garment: Garment
    capsules: list[Capsule]
    masks: np.ndarray
    settings: Settings


_CACHE: dict = {}


def default_setup(settings: Settings = Settings()) -> Setup:
    """The default maiginu, relaxed on the bundle skeleton's bind-pose capsules (cached per
    process: the relaxation is deterministic and takes seconds)."""
    key = repr(settings)
    if key not in _CACHE:
        garment = default_garment()
        capsules = default_capsules()
        masks = np.array([c.mask for c in capsules], np.int32)
        bind = drive.Rig(drive.swing_walk_clip(), lead_in_s=1.0)
        # the bind pose at the skeleton's own root position (the drape's frame)
        bind.clip = bind.clip.replace(root_translation=np.tile(bind.clip.offsets[0], (bind.clip.frame_count, 1)))
        caps = drive.capsule_track(bind, capsules, [-10.0])[0]
        relaxed = relax(garment, masks, caps, settings)
        _CACHE[key] = Setup(dataclasses.replace(garment, positions=relaxed), capsules, masks, settings)
    s = _CACHE[key]
    return Setup(s.garment, s.capsules, s.masks, s.settings)


class Run:
    """The garment of `setup` on `clip` (looped if `loop`), stepping from the start."""

    def __init__(self, setup: Setup, clip: Clip, loop: bool = False, settle_s: float = 2.0, lead_in_s: float = 1.0):
        self.setup = setup
        self.rig = drive.Rig(clip, loop=loop, lead_in_s=lead_in_s)
        dt = setup.settings.dt
        self.t_start = -(settle_s + lead_in_s)
        self.t_settled = -lead_in_s
        self.k = 0        # steps taken
        self._chunk = (-1, None, None)
        pins0, caps0 = self._tracks(0)
        start = setup.garment.positions + self.rig.bind_offset()
        self.solver = Solver(setup.garment, setup.masks, setup.settings, start=start, pins0=pins0, caps0=caps0)
        self.dt = dt

    @property
    def time(self) -> float:
        return self.t_start + self.k * self.setup.settings.dt

    def time_of(self, k: int) -> float:
        return self.t_start + k * self.setup.settings.dt

    def _tracks(self, k: int):
        c = k // CHUNK_STEPS
        if self._chunk[0] != c:
            ks = c * CHUNK_STEPS + np.arange(CHUNK_STEPS)
            times = self.t_start + ks * self.setup.settings.dt
            self._chunk = (c, drive.pin_track(self.rig, self.setup.garment, times),
                           drive.capsule_track(self.rig, self.setup.capsules, times))
        j = k - c * CHUNK_STEPS
        return self._chunk[1][j], self._chunk[2][j]

    def tracks(self, k: int):
        """The pins' targets (P, 3) and the capsules (C, 7) at step k's time."""
        return self._tracks(k)

    def step(self) -> None:
        pins, caps = self._tracks(self.k + 1)
        settling = self.time_of(self.k + 1) <= self.t_settled + 1e-9
        self.solver.step(pins, caps, drag=SETTLE_DRAG if settling else None)
        self.k += 1

    def advance_to(self, t: float) -> None:
        """Step until the clock reaches t (to the step at or just after it)."""
        while self.time < t - 1e-9:
            self.step()


def export_case(run: Run, n_steps: int) -> dict:
    """The solver's model, its settings and the tracks of the next n_steps, as JSON-ready
    lists (floats written by repr round-trip exactly): the TypeScript port replays it."""
    sol = run.solver
    s = run.setup.settings
    if s.sor != 1.0:
        raise InputError(f"sor {s.sor!r}: the TypeScript port solves the threads without over-relaxation (sor 1)",
                         entry="sor")
    pins = [run.tracks(run.k + i)[0].ravel().tolist() for i in range(n_steps + 1)]
    caps = [run.tracks(run.k + i)[1].ravel().tolist() for i in range(n_steps + 1)]
    model = {"positions": sol.x.ravel().tolist(), "invMass": sol.w.tolist(), "pairs": sol.pairs.ravel().tolist(),
             "rest": sol.rest.tolist(), "compliance": sol.alpha.tolist(), "tetherVertex": sol.tv.tolist(),
             "tetherAnchor": sol.ta.tolist(), "tetherLength": sol.tl.tolist(), "group": sol.group.tolist(),
             "capsuleMask": sol.cap_mask.tolist(), "pinIndex": sol.pin_idx.tolist(),
             "softRange": [int(sol.soft[0]), int(sol.soft[1])]}
    if len(sol.line_k):
        model.update({"threadRange": [int(sol.threads[0]), int(sol.threads[1])],
                      "lineStart": sol.line_start.tolist(), "lineK": sol.line_k.tolist()})
    settings = {"dt": s.dt, "substeps": int(s.substeps), "drag": s.drag, "damping": s.damping, "floorY": s.floor_y,
                "margin": s.margin, "friction": s.friction, "cullSlack": s.cull_slack, "softEvery": int(s.soft_every),
                "gravity": list(s.gravity)}
    return {"model": model, "settings": settings, "pins": pins, "caps": caps}
