"""The ``grasp`` executor: a physical parallel jaw (the 2F-85's 85 mm stroke) on a floating mocap base.

The jaw: a palm and two fingers on slide joints, coupled by an equality
constraint, driven by one position servo with a limited force. Grasps are
top-down. Candidates come from the observation only, the depth image and the
predicted object's *visible* mask: along each candidate finger line the
object's extent must fit the stroke, and the bands the fingers sweep while
closing must be lower than the fingertips (free space); the best of K is
tried, with up to 2 retries re-planned on a fresh observation. Success: the
object ends at least 10 cm above its start, touching both fingers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from unograsp.robot.interface import Outcome

STROKE_M = 0.085
MAX_WIDTH_M = 0.081  # the object across the finger line, leaving 2 mm each side
MIN_OVERLAP_M = 0.008  # pad length on the object, at least
BULGE_TOL = 0.0015  # points this close to the object's extent on the finger line count as its widest part
PRESHAPE_M = 0.006  # opening beyond the object on each side
FINGER_T = 0.008  # finger thickness along the closing line
FINGER_W = 0.02  # finger width across it
FINGER_L = 0.05  # finger length below the palm
GRIP_DEPTH = 0.02  # fingertips this far below the object's top
FORCE_N = 40.0
PAD_STIFFNESS, PAD_DAMPING = 30000.0, 300.0  # N/m, N s/m
KP = 4000.0  # N/m: the force limit, not the gain, sets the grip
BASE = "jaw_base"
TARGET = "jaw_target"
PARK = (-3.0, 3.0, 1.5)
K = 8
RETRIES = 2
SUCCESS_RISE_M = 0.10


def add_jaw(spec, mujoco, ids) -> None:
    """The jaw, parked far from the bin: base (mocap), palm, two coupled slide fingers, one servo."""
    # A mocap body's motion is kinematic (it has no velocity), so friction would never drag an object along:
    # the jaw is a free body welded to the mocap target, and that weld moves it.
    spec.worldbody.add_body(name=TARGET, pos=list(PARK), mocap=True)
    base = spec.worldbody.add_body(name=BASE, pos=list(PARK), gravcomp=1.0)
    base.add_freejoint(name=f"{BASE}_free")
    weld = spec.add_equality(name="jaw_weld", type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                             name1=TARGET, name2=BASE)
    weld.data[:11] = [0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1]
    weld.solref = [0.008, 1.0]  # stiff (2 timesteps): the jaw should be where the target is
    add_jaw_hand(spec, mujoco, base)


def add_jaw_hand(spec, mujoco, base) -> None:
    """Palm, two coupled slide fingers and their servo on ``base`` (the floating base, or an arm's flange).

    The base's origin is the palm's underside; the fingers hang along its -z.
    """
    box = mujoco.mjtGeom.mjGEOM_BOX
    base.add_geom(name="jaw_palm", type=box, size=[STROKE_M / 2 + FINGER_T, FINGER_W / 2, 0.008], pos=[0, 0, 0.008],
                  rgba=[0.2, 0.2, 0.22, 1], group=1, contype=0, conaffinity=0, mass=0.5)
    half = STROKE_M / 2
    for side, sign in (("left", -1.0), ("right", 1.0)):
        f = base.add_body(name=f"jaw_{side}", pos=[sign * (half + FINGER_T / 2), 0, -FINGER_L / 2])
        f.add_joint(name=f"jaw_{side}_slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[-sign, 0, 0],
                    range=[0, half], armature=0.01, damping=[20.0, 0, 0])
        f.add_geom(name=f"jaw_{side}_pad", type=box, size=[FINGER_T / 2, FINGER_W / 2, FINGER_L / 2], mass=0.05,
                   rgba=[0.3, 0.3, 0.33, 1], group=1, friction=[1.5, 0.02, 0.002], condim=4,
                   # Direct stiffness: the light pads would otherwise sink centimetres into what they squeeze.
                   solref=[-PAD_STIFFNESS, -PAD_DAMPING])
    eq = spec.add_equality(name="jaw_couple", type=mujoco.mjtEq.mjEQ_JOINT, name1="jaw_right_slide",
                           name2="jaw_left_slide")
    eq.data[:5] = [0, 1, 0, 0, 0]
    eq.solref = [0.008, 1.0]  # a stiff coupling (2 timesteps): the two fingers move as one
    # Soft friction lets a squeezed object creep down between the pads; elliptic cones with a high
    # impedance ratio make friction stiff (MuJoCo's advice for grasping). Only the grasp world has them.
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    act = spec.add_actuator(name="jaw_servo", target="jaw_left_slide", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    act.set_to_position(kp=KP)
    act.ctrlrange = [0, half]
    act.forcerange = [-FORCE_N, FORCE_N]
    act.forcelimited = 1


class _Jaw:
    """The floating jaw; :class:`unograsp.robot.arm.ArmHand` is the same jaw on an arm's flange."""

    def __init__(self, world):
        m, mj = world.model, world.mujoco
        self._find_fingers(world)
        self.mid = int(m.body_mocapid[mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, TARGET)])
        j = m.body_jntadr[mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, BASE)]
        self.base_q, self.base_v = m.jnt_qposadr[j], m.jnt_dofadr[j]

    def _find_fingers(self, world) -> None:
        m, mj = world.model, world.mujoco
        self.world = world
        self.act = mj.mj_name2id(m, mj.mjtObj.mjOBJ_ACTUATOR, "jaw_servo")
        self.q = [m.jnt_qposadr[mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, f"jaw_{s}_slide")] for s in ("left", "right")]
        self.v = [m.jnt_dofadr[mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, f"jaw_{s}_slide")] for s in ("left", "right")]
        self.pads = {mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, f"jaw_{s}_pad") for s in ("left", "right")}

    def place(self, pos, yaw: float, opening: float) -> None:
        d = self.world.data
        quat = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        d.mocap_pos[self.mid], d.mocap_quat[self.mid] = pos, quat
        d.qpos[self.base_q:self.base_q + 3], d.qpos[self.base_q + 3:self.base_q + 7] = pos, quat
        d.qvel[self.base_v:self.base_v + 6] = 0.0
        travel = max(0.0, (STROKE_M - opening) / 2)
        for q, v in zip(self.q, self.v):
            d.qpos[q], d.qvel[v] = travel, 0.0
        d.ctrl[self.act] = travel
        self.world.mujoco.mj_forward(self.world.model, d)

    def move(self, delta_z: float, seconds: float, ctrl: float | None = None, on_chunk=None) -> None:
        w, d = self.world, self.world.data
        n = max(1, int(round(seconds / w.model.opt.timestep)))
        start = d.mocap_pos[self.mid].copy()
        c0 = float(d.ctrl[self.act])
        for k in range(0, n, 5):
            a = min(1.0, (k + 5) / n)
            d.mocap_pos[self.mid] = start + (0.0, 0.0, delta_z * a)
            if ctrl is not None:
                d.ctrl[self.act] = c0 + (ctrl - c0) * a
            w.mujoco.mj_step(w.model, d, nstep=5)
            if on_chunk is not None:
                on_chunk()

    def attempt(self, oid: int, cands: list["Candidate"], on_chunk) -> tuple[bool, str | None]:
        """Grasp and lift with the best candidate (the arm's hand tries the next ones it can reach)."""
        return _attempt(self.world, self, oid, cands[0], on_chunk)

    def park(self) -> None:
        self.place(PARK, 0.0, STROKE_M)

    def touching(self, oid: int) -> set[int]:
        """Which pads touch the object now."""
        d, gi = self.world.data, self.world.geom_inst
        out = set()
        for k in range(d.ncon):
            g1, g2 = int(d.contact.geom[k, 0]), int(d.contact.geom[k, 1])
            for pad, other in ((g1, g2), (g2, g1)):
                if pad in self.pads and gi[other] == oid:
                    out.add(pad)
        return out


def park_jaw(world) -> None:
    _Jaw(world).park()


# ------------------------------------------------------------------ planning
@dataclass(frozen=True)
class Candidate:
    """A top-down grasp: centre (world x, y), closing direction (yaw), fingertip height, object width."""

    x: float
    y: float
    yaw: float
    z_tip: float
    width: float
    score: float


def _world_maps(obs) -> tuple[np.ndarray, np.ndarray]:
    """World (x, y, z) of every pixel (NaN where depth is invalid), and metres per pixel at each depth."""
    intr = obs.intrinsics
    h, w = obs.depth.shape
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    d = obs.depth.astype(np.float64)
    cam = np.stack([(u - intr["cx"]) / intr["fx"] * d, (v - intr["cy"]) / intr["fy"] * d, d], -1)
    T = np.asarray(obs.camera_pose)
    xyz = cam @ T[:3, :3].T + T[:3, 3]
    xyz[d <= 0] = np.nan
    return xyz, d / intr["fx"]


CELL_M = 0.001  # the height map's cell for the finger footprints


def _height_map(pts: np.ndarray, origin: np.ndarray, n: int) -> np.ndarray:
    """The highest seen point in each ``CELL_M`` cell of an ``n`` x ``n`` grid from ``origin`` (NaN: unseen)."""
    v = (pts[:, :2] - origin) / CELL_M
    ok = (v[:, 0] >= 0) & (v[:, 1] >= 0) & (v[:, 0] < n) & (v[:, 1] < n)  # floor(v) in [0, n) exactly when v is
    ij = np.floor(v[ok]).astype(int)
    hmap = np.full(n * n, -np.inf)
    np.maximum.at(hmap, ij[:, 0] * n + ij[:, 1], pts[ok, 2])
    hmap[np.isneginf(hmap)] = np.nan
    return hmap.reshape(n, n)


_ACROSS = np.arange(-FINGER_W / 2 + CELL_M / 2, FINGER_W / 2 - CELL_M / 4, CELL_M / 2)  # a footprint's samples


def _band_top(hmap: np.ndarray, origin: np.ndarray, centre: np.ndarray, along: np.ndarray, s0: float,
              s1: float) -> float:
    """The highest seen non-object surface over a finger's footprint in world x, y, ``inf`` if mostly unseen.

    The footprint runs ``s0..s1`` metres along the closing line from ``centre`` and ``FINGER_W`` across it.
    Points sit where they are in the world, not where they show in the picture: a tall neighbour's side
    seen at an angle covers pixels beside the object but not the floor the finger lands on. A footprint
    with under a quarter of its cells seen lies in a shadow (occluded, or outside the picture): nothing
    says it is free.
    """
    # Sample half a cell in from the edges: a cell only partly under the footprint is not under it.
    S = np.arange(s0 + CELL_M / 2, s1 - CELL_M / 4, CELL_M / 2)[None, :]
    C = _ACROSS[:, None]  # broadcast as np.meshgrid(S, C) would lay them out
    x = centre[0] + S * along[0] - C * along[1]
    y = centre[1] + S * along[1] + C * along[0]
    i = np.floor((x - origin[0]) / CELL_M).astype(int)
    j = np.floor((y - origin[1]) / CELL_M).astype(int)
    n = hmap.shape[0]
    if i.min() < 0 or j.min() < 0 or i.max() >= n or j.max() >= n:
        return np.inf
    cells = np.unique(i * n + j)
    zz = hmap.reshape(-1)[cells]
    seen = zz[np.isfinite(zz)]
    if len(seen) < 0.25 * len(cells):
        return np.inf
    return float(seen.max()) if len(seen) else -np.inf


def candidates(obs, oid: int, bin_half: tuple[float, float], rng: np.random.Generator, k: int = K,
               why: dict | None = None) -> list[Candidate]:
    """The best ``k`` top-down grasps of ``oid`` from depth and its visible mask, best first (may be empty).

    The fingertips go 20 mm below the object's top, or just below its lowest
    visible point or its bulge on the finger line (the highest point at its
    full extent there) when those are higher up (round things are held below
    their bulge), but never lower than the tallest neighbour seen in the world
    footprints the fingers sweep: a grasp in tight clutter is shallower, and
    one that cannot reach below the bulge with at least 8 mm of pad on the
    object, or whose footprint is mostly unseen, is crowded. Crowded lines
    are tried only when no line is free (an object wedged between taller
    ones, a small ball in a pile): the least crowded first (the lowest
    neighbour in the footprints), the pads at their own depth, pushing their
    way down; whether it holds is the simulation's answer, not the
    sampler's. ``why``: counts of each finger line's reason for being no
    free candidate, filled in when given (benchmarks/bench_grasp_candidates.py).
    """
    why = {} if why is None else why

    def no(reason: str) -> None:
        why[reason] = why.get(reason, 0) + 1

    import cv2

    inst = obs.instance_map
    mask = inst == oid
    if mask.sum() < 4:
        return []
    xyz, mpp = _world_maps(obs)
    z = xyz[..., 2]
    obj_z = z[mask]
    z_top = float(np.nanpercentile(obj_z, 95))
    z_low = float(np.nanpercentile(obj_z, 5))
    want_tip = max(0.005, min(z_top - GRIP_DEPTH, z_low - 0.005))
    dist = cv2.distanceTransform(np.pad(mask.astype(np.uint8), 1), cv2.DIST_L2, 5)[1:-1, 1:-1]
    cy, cx = np.unravel_index(int(np.argmax(dist)), dist.shape)
    ys, xs = np.nonzero(mask)
    # The deepest inside point, the centroid, a point half-way along the mask's ridge, and points a quarter
    # of the way from the middle to each end of the mask's long axis (long objects held off their middle
    # where a neighbour crowds it).
    ridge = np.argwhere(dist >= 0.8 * dist.max())
    centres = [(int(cx), int(cy)), (int(round(xs.mean())), int(round(ys.mean())))]
    if len(ridge) > 2:
        y, x = ridge[np.argsort(np.hypot(ridge[:, 0] - cy, ridge[:, 1] - cx))[len(ridge) // 2]]
        centres.append((int(x), int(y)))
    if len(xs) > 10:
        m = np.array([xs.mean(), ys.mean()])
        evals, evecs = np.linalg.eigh(np.cov(np.stack([xs, ys]) - m[:, None]))
        axis = evecs[:, 1]
        half_len = 2.0 * np.sqrt(max(evals[1], 0.0))  # a uniform bar's half length is sqrt(3) sigma
        for f in (-0.5, 0.5):
            u, v = np.rint(m + f * half_len * axis).astype(int)
            if 0 <= v < mask.shape[0] and 0 <= u < mask.shape[1] and mask[v, u]:
                centres.append((int(u), int(v)))
    px_m = float(np.nanmedian(mpp[mask]))  # metres per pixel on the object's top
    h, w = inst.shape
    reach = int(np.ceil((STROKE_M / 2 + FINGER_T + 0.01) / px_m))
    # Everything else the camera sees near the object, in world coordinates, for the finger footprints.
    obj_pts = xyz[mask]
    obj_pts = obj_pts[np.isfinite(obj_pts).all(1)]
    if len(obj_pts) < 4:
        return []
    mid_xy = obj_pts[:, :2].mean(0)
    radius = float(np.linalg.norm(obj_pts[:, :2] - mid_xy, axis=1).max()) + STROKE_M / 2 + FINGER_T + 0.02
    rest = xyz[~mask]
    rest = rest[np.isfinite(rest).all(1)]
    origin = mid_xy - radius
    hmap = _height_map(rest, origin, int(np.ceil(2 * radius / CELL_M)))
    out: list[Candidate] = []
    crowded: list[Candidate] = []
    angles = (np.arange(24) + rng.uniform(0, 1)) * np.pi / 24
    for (u0, v0) in dict.fromkeys(centres):
        for th in angles:
            du, dv = np.cos(th), np.sin(th)
            ts = np.arange(-reach, reach + 1)
            uu = np.clip(np.rint(u0 + ts * du).astype(int), 0, w - 1)
            vv = np.clip(np.rint(v0 + ts * dv).astype(int), 0, h - 1)
            on = inst[vv, uu] == oid
            mid = reach
            if not on[mid]:
                no("centre off the mask")
                continue
            lo = mid
            while lo > 0 and (on[lo - 1] or (lo > 1 and on[lo - 2])):
                lo -= 1
            hi = mid
            while hi < len(ts) - 1 and (on[hi + 1] or (hi < len(ts) - 2 and on[hi + 2])):
                hi += 1
            if lo == 0 or hi == len(ts) - 1:
                no("longer than the reach")
                continue  # the object runs past the jaw's reach
            a, b = xyz[vv[lo], uu[lo]], xyz[vv[hi], uu[hi]]
            if np.isnan(a).any() or np.isnan(b).any() or np.linalg.norm((b - a)[:2]) < px_m:
                no("no depth at the ends")
                continue
            # The object's profile on the finger line, in world coordinates: s along the line, z up.
            along = (b - a)[:2] / np.linalg.norm((b - a)[:2])
            line = xyz[vv[lo:hi + 1], uu[lo:hi + 1]][on[lo:hi + 1]]
            line = line[np.isfinite(line).all(1)]
            sl = (line[:, :2] - a[:2]) @ along
            s_min, s_max = float(sl.min()), float(sl.max())
            width = s_max - s_min + px_m
            if width > MAX_WIDTH_M:
                no("wider than the stroke")
                continue
            opening = min(STROKE_M, width + 2 * PRESHAPE_M)
            centre = np.array([*(a[:2] + along * (s_min + s_max) / 2), 0.0])
            reach_out = opening / 2 + FINGER_T
            tops = [_band_top(hmap, origin, centre, along, -reach_out, -width / 2),
                    _band_top(hmap, origin, centre, along, width / 2, reach_out)]
            # The object's bulge on each side: the highest point still at its full extent there (a box's
            # wall seen from above is vertical, a ball's widest part is its equator). The pads must reach
            # below it, or squeezing pushes a round object down and out.
            bulge = float(min(line[sl <= s_min + BULGE_TOL, 2].max(), line[sl >= s_max - BULGE_TOL, 2].max()))
            yaw = float(np.arctan2(along[1], along[0]))
            ux, uy = abs(np.cos(yaw)) * reach_out, abs(np.sin(yaw)) * reach_out
            if abs(centre[0]) + ux > bin_half[0] or abs(centre[1]) + uy > bin_half[1]:
                no("finger on a bin wall")
                continue  # a finger would land on a bin wall
            off = float(np.hypot(u0 - cx, v0 - cy)) * px_m
            room = min(z_top - MIN_OVERLAP_M, bulge - 0.002)
            z_tip = max(min(want_tip, bulge - 0.005), max(tops) + 0.003)
            if z_tip > room:
                no("unseen footprint" if not np.isfinite(max(tops)) else "no room below the bulge")
                z_own = min(want_tip, bulge - 0.005)  # where the pads belong, whatever stands beside
                if z_own <= room:
                    # Crowded: a finger would land on (or in the shadow of) a neighbour. Kept, the least
                    # crowded first, for when no line is free: the fingers then push their way down.
                    crowded.append(Candidate(float(centre[0]), float(centre[1]), yaw, z_own, width,
                                             float(min(max(tops), 1.0)) + width + 2.0 * off))
                continue  # no room for the fingers beside the object, below its widest part
            out.append(Candidate(float(centre[0]), float(centre[1]), yaw, z_tip, width,
                                 # Off-centre lines look narrow because they cut corners: centred ones first.
                                 width + 2.0 * off - 0.5 * (z_top - z_tip) + 1e-4 * float(rng.uniform())))
    if not out and crowded:
        why["crowded fallback"] = len(crowded)
        out = crowded  # a well-visible object wedged between taller ones still gets a try
    out.sort(key=lambda c: c.score)
    return out[:k]


# ------------------------------------------------------------------ execution
def _approach_and_close(jaw: _Jaw, c: Candidate, on_chunk) -> None:
    """The jaw comes down from 10 cm above candidate ``c``, opened to the object's width plus the pre-shape,
    and closes (a grasp's first half; the extraction truth's probe makes the same motion)."""
    opening = min(STROKE_M, c.width + 2 * PRESHAPE_M)
    base_z = c.z_tip + FINGER_L
    jaw.place((c.x, c.y, base_z + 0.10), c.yaw, opening)
    jaw.move(-0.10, 0.4, on_chunk=on_chunk)
    jaw.move(0.0, 0.1, on_chunk=on_chunk)  # the welded base catches up with its target
    jaw.move(0.0, 0.5, ctrl=STROKE_M / 2, on_chunk=on_chunk)


def _attempt(world, jaw: _Jaw, oid: int, c: Candidate, on_chunk) -> tuple[bool, str | None]:
    body = world.objs.body[oid]
    z0 = float(world.data.xpos[body][2])
    _approach_and_close(jaw, c, on_chunk)
    jaw.move(0.20, 0.8, on_chunk=on_chunk)
    jaw.move(0.0, 0.3, on_chunk=on_chunk)
    risen = float(world.data.xpos[body][2]) - z0
    held = len(jaw.touching(oid)) == 2
    if risen >= SUCCESS_RISE_M and held:
        return True, None
    return False, f"rose {risen * 1000:.0f} mm, {'held' if held else 'not held'} between the jaws"


def grasp(world, oid: int, observation, rng, observe=None, hand=None, frames=None) -> Outcome:
    """Plan on the observation, grasp and lift; retry (re-planned on ``observe()``) up to 2 times.

    ``rng``: a generator for every attempt, or ``rng(attempt)`` giving each attempt its own (the simulated
    robot seeds each from the execution's key and the attempt number). ``hand`` is the jaw that does it:
    the floating one by default, or an arm's (:class:`unograsp.robot.arm.ArmHand`).
    An object that leaves the bin without being held (the target thrown out included) is taken out of the
    world and listed in ``dropped``. ``frames``: called after every chunk (``robot run --animate``).
    """
    rng_for = rng if callable(rng) else (lambda attempt: rng)
    from unograsp.robot.lift import drop_escaped
    from unograsp.robot.rig import positions_array

    others = [i for i in sorted(world.present) if i != oid]
    base = world.mujoco.MjData(world.model)  # the do-nothing baseline runs beside the grasp
    world.mujoco.mj_copyData(base, world.model, world.data)
    jaw = _Jaw(world) if hand is None else hand
    worst = [0.0]
    peak = np.zeros(len(others))  # each other object's largest displacement (mm)

    def on_chunk() -> None:
        world.mujoco.mj_step(world.model, base, nstep=5)
        gap = np.linalg.norm(positions_array(world, others) - base.xpos[[world.objs.body[i] for i in others]], axis=1)
        worst[0] = max(worst[0], float(gap.max()) * 1000.0 if len(gap) else 0.0)
        np.maximum(peak, gap * 1000.0, out=peak)
        if frames is not None:
            frames()  # reads the state between chunks (robot.film), never steps

    obs, attempts, reason = observation, 0, "no grasp candidate (too wide, or no free space for the fingers)"
    ok = False
    for attempt in range(1 + RETRIES):
        cands = candidates(obs, oid, (world.bin_spec.half_x, world.bin_spec.half_y), rng_for(attempt))
        if not cands:
            break
        attempts += 1
        ok, reason = jaw.attempt(oid, cands, on_chunk)
        if ok:
            break
        jaw.move(0.0, 0.3, ctrl=0.0, on_chunk=on_chunk)  # open, let it drop
        jaw.park()
        world.settle(max_time=1.0)
        if observe is None or attempt == RETRIES:
            break  # no re-planning after the last attempt: its observation would go unused
        obs = observe()
    if ok:
        jaw.move(0.0, 0.2, ctrl=0.0, on_chunk=on_chunk)
        world.remove(oid)
    jaw.park()
    for _ in range(int(1.0 / (5 * world.model.opt.timestep))):
        world.mujoco.mj_step(world.model, world.data, nstep=5)
        on_chunk()
    # Whatever left the bin is gone, the grasped object's own failed try included (a thin box thrown out).
    dragged = drop_escaped(world, keep=set())
    gap = np.linalg.norm(positions_array(world, [i for i in others if i in world.present])
                         - base.xpos[[world.objs.body[i] for i in others if i in world.present]], axis=1)
    settled = float(gap.max()) * 1000.0 if len(gap) else 0.0
    stage = None if ok else ("no_candidate" if attempts == 0 else
                             "unplannable" if reason in ("unreachable", "arm collides with the bin") else "slipped")
    from unograsp.robot.lift import DISPLACED_MM

    moved = {i: round(float(mm), 2) for i, mm in zip(others, peak) if mm > DISPLACED_MM}
    return Outcome(ok, oid, removed=([oid] if ok else []) + dragged, disturbance_max_mm=max(worst[0], settled),
                   disturbance_settled_mm=settled, attempts=attempts, reason=None if ok else reason, stage=stage,
                   dropped=dragged, displaced_mm=moved)


def extraction(world, oid: int, observation, rng: np.random.Generator) -> Outcome:
    """The extraction truth's probe under the grasp executor (spec §7.2): the jaw's approach, closing and lift.

    The jaw comes down from above on the executor's own first candidate (the
    same sampler on the same observation, ``rng`` seeded as the execution's
    first attempt) and closes as a grasp would; then the object rises its
    whole lift path with the jaw around it, welded to the lift rig, so that
    no grip can fail (whether the jaw holds is the grasp stage's question,
    not the truth's). Every other object's peak displacement is measured
    against the do-nothing run of the bin over the approach, the closing,
    the lift and the settling (``Outcome.displaced_mm``): a neighbour that a
    finger lands on or pushes aside is moved, as is one lying over the
    object. No candidate: the lift alone (the jaw cannot come down, which is
    a failure of the grasp stage, not an obstruction).
    """
    from unograsp.robot import lift

    cands = candidates(observation, oid, (world.bin_spec.half_x, world.bin_spec.half_y), rng)
    if not cands:
        return lift.lift(world, oid)
    others = [i for i in sorted(world.present) if i != oid]
    base = lift._baseline(world)  # the do-nothing run every probe of this state shares
    cols = [base.ids.index(i) for i in others]
    bodies = [world.objs.body[i] for i in others]
    peak = np.zeros(len(others))
    chunks = [0]

    def on_chunk() -> None:  # one jaw chunk is lift.CHUNK physics steps, as the do-nothing run's rows
        if bodies:
            gap = np.linalg.norm(world.data.xpos[bodies] - base.at(chunks[0])[cols], axis=1) * 1000.0
            np.maximum(peak, gap, out=peak)
        chunks[0] += 1

    jaw = _Jaw(world)
    _approach_and_close(jaw, cands[0], on_chunk)
    return lift.lift(world, oid, hand=jaw, before=(base, chunks[0], peak))
