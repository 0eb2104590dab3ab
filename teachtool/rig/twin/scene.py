"""The MuJoCo scene of the digital twin, generated as MJCF text from documented parameters.

Everything physical about the twin lives in three dataclasses: ``HandParams`` (the passive hand:
geometry, spring stiffness, rest posture = tendon pretension, contact behaviour), ``SceneParams``
(table, plate with its re-centring recess, release dowel, physics options) and the object
(``teachtool.types.ObjectSpec``). ``build_mjcf`` turns them into an MJCF string; nothing else in
the twin hard-codes a dimension. The outcomes are very sensitive to the rest posture, so the
defaults here are the tuned ones (see BENCHMARKS.md, "Twin outcomes") and tests pin them.

Frames (all SI units, metres and radians; the compiler works in radians):

* world = the UR "base frame" of the twin: z up, table top at z = 0, the recess centre (where the
  object rests) at x = y = 0.
* tool frame = the hand body frame, origin at the wrist (centre of the back of the hand),
  x from the wrist towards the fingertips, z out of the back of the hand (dorsal), y = z × x
  (towards the thumb side of a right hand). Rotation vector 0 means palm down, fingers along +x.

The wrist is driven kinematically through six joints on the hand body (slides x, y, z, then
hinges about z, y, x: the tool orientation is Rz(yaw) Ry(pitch) Rx(roll)), each with a stiff
position actuator and a velocity actuator fed the commanded velocity; gravity is compensated on
the whole hand. The fingers have no actuators: passive hinges with stiffness, damping and a
rest angle (``springref``) standing in for the tendon springs and their pretension.

Contact friction: MuJoCo combines two geoms' friction by taking the larger coefficient, so the
object's own friction is set low (0.2) and each pair is decided by the other side: plate, recess
and dowel 0.8, thumb and palm skin 0.5, index and middle skin 0.22: low enough that the pads
slide over the sphere instead of carrying it, so a sphere the fingertips land beyond the top of
rolls back into the thumb from the landing on, the paper's success (BENCHMARKS.md, "Twin
outcomes"; at 0.35 the pads dragged it forward and success and trap were decided together at
~8.7 s). Two no-slip
solver iterations stop a held sphere from creeping out of the grasp (MuJoCo's soft contacts
otherwise let it slide slowly under its weight); they cost ~40 % of the speed.

Imports the standard library and the shared types only (no MuJoCo: the text is compiled by
``sim.py``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

from teachtool.types import DEFAULT_OBJECT, ObjectSpec

DEG = math.pi / 180.0


@dataclass(frozen=True)
class FingerParams:
    """One passive finger: a chain of capsules with hinge joints, in the hand (tool) frame.

    ``base_m``: position of the first joint in the tool frame (m).
    ``base_pitch_rad``: direction of the first segment at zero joint angle, rotation about tool y
        (positive points the finger down, towards the palm side).
    ``base_yaw_rad``: rotation of the finger's base about tool z (positive turns it towards +y).
    ``segments_m``: segment lengths, proximal to distal (m).
    ``rest_rad``: joint rest angles (spring reference = where the tendon springs hold the joint
        with no load; positive = flexion, curling the finger towards the palm/fingers).
    ``stiffness_nm_per_rad``: joint spring stiffness (N·m/rad), proximal to distal.
    ``flex_sign``: +1 if flexion is rotation about the finger's +y axis (fingers), -1 for the
        thumb, which is mounted pointing down and flexes towards the fingers.
    ``friction``: this finger's skin friction (sliding, torsional, rolling), None = the hand's.
        MuJoCo combines two geoms' friction by taking the larger of each coefficient.
    """

    name: str
    base_m: tuple[float, float, float]
    base_pitch_rad: float
    base_yaw_rad: float
    segments_m: tuple[float, ...]
    rest_rad: tuple[float, ...]
    stiffness_nm_per_rad: tuple[float, ...]
    flex_sign: int = 1
    friction: tuple[float, float, float] | None = None

    @property
    def n_joints(self) -> int:
        return len(self.segments_m)


def _default_fingers() -> tuple[FingerParams, ...]:
    return (
        FingerParams(
            name="thumb", base_m=(0.0396, 0.0, -0.0296), base_pitch_rad=70 * DEG, base_yaw_rad=0.0,
            segments_m=(0.032, 0.030), rest_rad=(0.0, 55 * DEG),
            # The thumb base sits low enough (tool z -29.6 mm) to meet a sphere rolling back at
            # its flank; stiff enough to hold it through the lift (BENCHMARKS.md, "Twin outcomes":
            # found by the low-pad-friction search, row 1, rounded).
            stiffness_nm_per_rad=(0.44, 0.22), flex_sign=-1),
        FingerParams(
            name="index", base_m=(0.090, 0.018, -0.010), base_pitch_rad=0.0, base_yaw_rad=0.0,
            segments_m=(0.040, 0.035, 0.028), rest_rad=(0.0, 65 * DEG, 60 * DEG),
            # ×1.3 of the earlier (0.315, 0.15, 0.075) since 2026-12-24 (afternoon), the middle
            # finger's too: with stiffer fingers a recovery shift applied to a grasp that was
            # going to succeed often spoils it, as on the real hand (the blind shift spoils about
            # half the would-be successes), while the gated one still rescues most index traps
            # and leaves the other failure modes, grouped, as they were (BENCHMARKS.md, "The
            # twin of 2026-12-24 (afternoon)").
            stiffness_nm_per_rad=(0.41, 0.195, 0.0975), friction=(0.22, 0.005, 0.0002)),
        FingerParams(
            name="middle", base_m=(0.090, -0.018, -0.010), base_pitch_rad=0.0, base_yaw_rad=0.0,
            segments_m=(0.040, 0.035, 0.028), rest_rad=(0.0, 65 * DEG, 60 * DEG),
            stiffness_nm_per_rad=(0.41, 0.195, 0.0975), friction=(0.22, 0.005, 0.0002)),
    )


@dataclass(frozen=True)
class HandParams:
    """The passive hand. Every number that shapes a grasp is here.

    ``fingers``: thumb, index, middle (this order; receptor channels follow it).
    ``finger_radius_m``: capsule radius of every finger segment (skin included).
    ``palm_half_m``: half extents of the palm box (x, y, z); the palm spans tool x from 0 to
        2·hx, its underside (the palmar surface) at tool z = -2·hz.
    ``damping_nms_per_rad``: joint damping (N·m·s/rad), the tendon/ligament losses.
    ``armature_kgm2``: joint armature, keeps the light finger links well conditioned.
    ``joint_range_rad``: allowed joint angle range (extension limit, flexion limit).
    ``rest_jitter_rad``: half width of the uniform per-trial offset added to every rest angle
        (joint and tendon friction make the real hand's starting posture vary; paper, Methods).
        1° since 2026-12-24 (2° before): with ±2° the taught pose's own unperturbed replay failed
        77 % of the time, the posture alone moving the fingertips' landing by up to ~3.4 mm
        across the narrow S1 strip (BENCHMARKS.md, "The twin of 2026-12-24 (morning)").
    ``stiffness_jitter_frac``: half width of the uniform per-trial relative change of every
        finger joint's stiffness (0.2: each joint ×U(0.8, 1.2)). Unlike a rest-angle offset it
        leaves the unloaded posture, and so the first contact's place, as it is, and changes only
        how the fingers yield under load (issue 10, item 4). 0 = off; 0.05 since 2026-12-24,
        together with the 1° rest-angle variation.
    ``friction_jitter_frac``: the same for each finger's sliding friction (the silicone's
        grip varies with dust and wear). 0 = off.
    ``segment_density_kg_m3``: density of the finger capsules (bone + silicone).
    ``palm_mass_kg``: palm (and mounting hardware) mass; gravity is compensated anyway.
    ``friction``: skin friction (sliding, torsional, rolling) for condim 6 contacts.
    ``solref``, ``solimp``: skin contact softness (MuJoCo solver reference / impedance).
    """

    fingers: tuple[FingerParams, ...] = field(default_factory=_default_fingers)
    finger_radius_m: float = 0.008
    palm_half_m: tuple[float, float, float] = (0.045, 0.040, 0.010)
    damping_nms_per_rad: float = 0.004
    armature_kgm2: float = 2e-6
    joint_range_rad: tuple[float, float] = (-30 * DEG, 120 * DEG)
    rest_jitter_rad: float = 1.0 * DEG
    stiffness_jitter_frac: float = 0.05
    friction_jitter_frac: float = 0.0
    segment_density_kg_m3: float = 1100.0
    palm_mass_kg: float = 0.15
    friction: tuple[float, float, float] = (0.5, 0.005, 0.0002)
    solref: tuple[float, float] = (0.008, 1.0)
    solimp: tuple[float, float, float] = (0.9, 0.97, 0.002)
    nail: tuple[float, float, float, float] | None = None
    """Fingernails on the index and middle (paper: modelled nails on the distal phalanges):
    (friction, radius as a share of the finger radius, dorsal offset and end offset as shares of
    the finger radius) of a hard capsule along the end of the distal segment's dorsal side, or
    None for none. A nail is smooth: it slides where the silicone pad grips."""

    def without_variation(self) -> "HandParams":
        """The same hand with no per-trial variation (rest angles, stiffness, friction): the
        nominal hand every trial, for band maps and sweeps that ask where a pose itself lands."""
        return replace(self, rest_jitter_rad=0.0, stiffness_jitter_frac=0.0,
                       friction_jitter_frac=0.0)

    def finger(self, name: str) -> FingerParams:
        for f in self.fingers:
            if f.name == name:
                return f
        raise KeyError(name)

    def summary(self) -> dict:
        """A compact, JSON-friendly description for session metadata."""
        return {
            "fingers": {
                f.name: {
                    "segments_mm": [round(s * 1000, 2) for s in f.segments_m],
                    "rest_deg": [round(a / DEG, 2) for a in f.rest_rad],
                    "stiffness_nm_per_rad": list(f.stiffness_nm_per_rad),
                    "base_mm": [round(v * 1000, 2) for v in f.base_m],
                    "base_pitch_deg": round(f.base_pitch_rad / DEG, 2),
                }
                for f in self.fingers
            },
            "finger_radius_mm": self.finger_radius_m * 1000,
            "damping_nms_per_rad": self.damping_nms_per_rad,
            "rest_jitter_deg": round(self.rest_jitter_rad / DEG, 3),
            **({"stiffness_jitter_frac": self.stiffness_jitter_frac}
               if self.stiffness_jitter_frac else {}),
            **({"friction_jitter_frac": self.friction_jitter_frac}
               if self.friction_jitter_frac else {}),
            "friction": list(self.friction),
        }


@dataclass(frozen=True)
class SceneParams:
    """Table, plate, recess, dowel and the physics options.

    ``timestep_s``: physics step (2 ms gave the same outcomes as 1 ms in the feasibility study at
        twice the speed). ``integrator``: MuJoCo integrator name. ``impratio``: ratio of
        frictional to normal constraint impedance (higher = less creep in a held grasp);
        ``noslip_iterations``: MuJoCo's no-slip post-solver passes (0 = off).
    ``plate_half_m``: half extents of the plate on the table (x, y, z); plate top at 2·hz.
    ``recess_ring_radius_m``, ``recess_tube_radius_m``, ``recess_segments``: the shallow recess
        is a ring of capsules lying on the plate around the rest position; the object sits on the
        ring, a few mm proud of the plate, and has to climb ~1 mm to roll out (the 60 mm sphere
        on the 8 mm ring; it re-centres).
    ``dowel_pos_m``: (x, y) of the vertical release dowel on the plate; ``dowel_radius_m``;
        ``dowel_top_m``: height of its top above the table (kept below the palm during release).
    ``object_friction``: friction of the object surface; ``static_friction``: plate/table/dowel.
    ``wrist_kp``: position gains (slides N/m, hinges N·m/rad); ``wrist_kv``: velocity gains
        (N·s/m, N·m·s/rad). ``wrist_home_m``: default wrist position when nothing is commanded.
    """

    timestep_s: float = 0.002
    integrator: str = "implicitfast"
    impratio: float = 3.0
    noslip_iterations: int = 2
    plate_half_m: tuple[float, float, float] = (0.15, 0.15, 0.004)
    recess_ring_radius_m: float = 0.008
    recess_tube_radius_m: float = 0.0025
    recess_segments: int = 6
    dowel_pos_m: tuple[float, float] = (0.0, 0.055)
    dowel_radius_m: float = 0.006
    dowel_top_m: float = 0.085
    object_friction: tuple[float, float, float] = (0.2, 0.005, 0.0002)
    static_friction: tuple[float, float, float] = (0.8, 0.005, 0.0002)
    wrist_kp: tuple[float, float] = (3e4, 300.0)
    wrist_kv: tuple[float, float] = (600.0, 6.0)
    wrist_home_m: tuple[float, float, float] = (-0.10, 0.0, 0.20)

    @property
    def plate_top_m(self) -> float:
        return 2 * self.plate_half_m[2]


DEFAULT_HAND = HandParams()
DEFAULT_SCENE = SceneParams()

#: Geom groups used by the contact bookkeeping (geom names start with these prefixes).
STATIC_BODIES = ("plate", "dowel")
WRIST_JOINTS = ("wrist_x", "wrist_y", "wrist_z", "wrist_yaw", "wrist_pitch", "wrist_roll")


def _f(*v: float) -> str:
    return " ".join(f"{x:.10g}" for x in v)


def object_rest_z(obj: ObjectSpec, scene: SceneParams = DEFAULT_SCENE) -> float:
    """Height (m) of the object's centre when it rests in the recess (on the capsule ring)."""
    top = scene.plate_top_m
    ring_c = top + scene.recess_tube_radius_m
    rho = scene.recess_ring_radius_m
    rt = scene.recess_tube_radius_m
    if obj.shape == "sphere":
        r = obj.radius_m
        return ring_c + math.sqrt((r + rt) ** 2 - rho ** 2)
    # Flat-bottomed objects stand on the ring tops.
    return top + 2 * rt + obj.height_m / 2


def _object_xml(obj: ObjectSpec, scene: SceneParams) -> str:
    z = object_rest_z(obj, scene)
    fr = _f(*scene.object_friction)
    if obj.shape == "sphere":
        g = f'<geom name="obj" type="sphere" size="{obj.radius_m:.10g}"'
    elif obj.shape == "box":
        w, d, h = obj.size_m
        g = f'<geom name="obj" type="box" size="{_f(w / 2, d / 2, h / 2)}"'
    elif obj.shape == "cylinder":
        dia, h = obj.size_m
        g = f'<geom name="obj" type="cylinder" size="{_f(dia / 2, h / 2)}"'
    else:  # ObjectSpec.parse only produces the three shapes
        raise ValueError(f"unknown object shape {obj.shape!r}")
    return (
        f'<body name="object" pos="0 0 {z:.10g}"><freejoint name="object"/>'
        f'{g} mass="{obj.mass_kg:.10g}" friction="{fr}" condim="6" contype="4" conaffinity="3"'
        f'/></body>'
    )


def receptor_layout(hand: HandParams = DEFAULT_HAND) -> list[dict]:
    """The 32 receptor sites in ``teachtool.types.CHANNEL_MAP`` order.

    Each entry: ``name`` (channel name), ``body`` (MJCF body holding the site), ``pos`` (site
    position in that body, m, on the skin surface), ``size`` (drawing radius, m), ``sigma_m``
    (width of the receptive field: a contact at distance d from the site reaches it with weight
    exp(-d²/2σ²), see ``TwinSim.receptor_force``), ``joint`` (name of the joint whose bending the
    receptor feels, or None), ``bend_sign`` (+1: the receptor reports flexion from rest as
    positive bending; -1 for the dorsal receptors, stretched rather than squeezed).

    The real receptors are air chambers in a continuous silicone skin (paper, Figure 3): a press
    anywhere near a chamber squeezes it, more the closer it is. So the four fingertip receptors
    are spread around the fingertip cap like the paper's four short tip chambers: tip0 the palmar
    pad, tip1 the end of the tip, tip2 and tip3 the two sides; with σ ≈ 5 mm they overlap, and
    where on the cap a contact lands shows in their ratios. Then the joint receptors (longer,
    deeper chambers, σ 7 mm), palmar and dorsal at each joint of the index and middle (MCP, PIP,
    DIP), and palmar, dorsal and lateral at each of the thumb's two joints; they also feel their
    joint's bending. Palm: between thumb and index, and beneath the thumb (σ 10 mm).
    """
    r = hand.finger_radius_m
    out: list[dict] = []
    for f in hand.fingers:
        n = f.n_joints
        last = f"{f.name}{n - 1}"
        L = f.segments_m[-1]
        # Flexion curls a finger about its local y, moving the tip towards local -z·flex_sign:
        # that is the palmar side.
        pz = -r * f.flex_sign
        c45 = math.cos(math.pi / 4)
        tips = [
            (0.80 * L, 0.0, pz),                       # palmar pad
            # end of the tip, on the finger's axis: where the first contacts land (the cap's
            # end); 45° round towards the pad it was 7-8.5 mm from them and felt little
            (L + r, 0.0, 0.0),
            (0.85 * L + 0.3 * r, r * c45, pz * c45 * 0.6),    # side towards +y
            (0.85 * L + 0.3 * r, -r * c45, pz * c45 * 0.6),   # side towards -y
        ]
        for i, p in enumerate(tips):
            out.append({"name": f"{f.name}.tip{i}", "body": last, "pos": p, "size": 0.25 * r,
                        "sigma_m": 0.005, "joint": None, "bend_sign": 1})
        joint_sites: list[tuple[int, tuple[float, float, float], int]] = []
        if n == 3:
            for j in range(3):
                Lj = f.segments_m[j]
                joint_sites.append((j, (0.15 * Lj, 0.0, pz), 1))
                joint_sites.append((j, (0.15 * Lj, 0.0, -pz), -1))
        else:
            for j in range(n):
                Lj = f.segments_m[j]
                joint_sites.append((j, (0.2 * Lj, 0.0, pz), 1))
                joint_sites.append((j, (0.2 * Lj, 0.0, -pz), -1))
                joint_sites.append((j, (0.2 * Lj, r, 0.0), 1))
        for k, (j, p, sign) in enumerate(joint_sites[:6]):
            out.append({"name": f"{f.name}.joint{k}", "body": f"{f.name}{j}", "pos": p,
                        "size": 0.3 * r, "sigma_m": 0.007, "joint": f"{f.name}_j{j}",
                        "bend_sign": sign})
    hx, hy, hz = hand.palm_half_m
    under = -2 * hz
    th = hand.finger("thumb").base_m
    ix = hand.finger("index").base_m
    out.append({"name": "palm.thumb_index", "body": "hand",
                "pos": ((th[0] + ix[0]) / 2, (th[1] + ix[1]) / 2, under), "size": 0.004,
                "sigma_m": 0.010, "joint": None, "bend_sign": 1})
    out.append({"name": "palm.under_thumb", "body": "hand",
                "pos": (max(th[0] - 0.012, 0.006), th[1], under), "size": 0.004,
                "sigma_m": 0.010, "joint": None, "bend_sign": 1})
    return out


def _nail_xml(f: FingerParams, hand: HandParams, j: int) -> str:
    if hand.nail is None or f.name == "thumb" or j != f.n_joints - 1:
        return ""
    fr, rad, dors, end = hand.nail
    r = hand.finger_radius_m
    L = f.segments_m[-1]
    z = -f.flex_sign * -1 * dors * r  # dorsal = away from the palmar side
    return (f'<geom name="{f.name}_nail" type="capsule"'
            f' fromto="{_f(0.5 * L, 0, z, L + end * r, 0, z)}"'
            f' size="{rad * r:.10g}" mass="0" class="skin" friction="{_f(fr, 0.005, 0.0002)}"'
            f' rgba=".9 .85 .8 1"/>')


def _finger_xml(f: FingerParams, hand: HandParams, sites: dict[str, list[dict]]) -> str:
    r = hand.finger_radius_m
    lo, hi = hand.joint_range_rad
    # Base orientation: yaw about z then pitch about y (positive pitch points the finger down).
    cy, sy = math.cos(f.base_yaw_rad / 2), math.sin(f.base_yaw_rad / 2)
    cp, sp = math.cos(f.base_pitch_rad / 2), math.sin(f.base_pitch_rad / 2)
    # q = qz(yaw) * qy(pitch)
    q = (cy * cp, -sy * sp, cy * sp, sy * cp)
    axis = f"0 {f.flex_sign} 0"
    fr = f' friction="{_f(*f.friction)}"' if f.friction is not None else ""
    parts = []
    closes = []
    for j, L in enumerate(f.segments_m):
        name = f"{f.name}{j}"
        pos = _f(*f.base_m) if j == 0 else _f(f.segments_m[j - 1], 0, 0)
        quat = f' quat="{_f(*q)}"' if j == 0 else ""
        # Positive flexion about "axis" must curl the finger; for the fingers (flex_sign +1)
        # rotation about +y takes +x towards -z (the palm side).
        site_xml = "".join(
            f'<site name="rx_{s["name"]}" pos="{_f(*s["pos"])}" size="{s["size"]:.10g}"'
            f' rgba="1 .3 .3 .3"/>'
            for s in sites.get(name, [])
        )
        parts.append(
            f'<body name="{name}" pos="{pos}"{quat} gravcomp="1">'
            f'<joint name="{f.name}_j{j}" type="hinge" axis="{axis}"'
            f' stiffness="{f.stiffness_nm_per_rad[j]:.10g}" springref="{f.rest_rad[j]:.10g}"'
            f' damping="{hand.damping_nms_per_rad:.10g}" armature="{hand.armature_kgm2:.10g}"'
            f' range="{lo:.10g} {hi:.10g}" limited="true"/>'
            f'<geom name="{name}" type="capsule" fromto="0 0 0 {L:.10g} 0 0" size="{r:.10g}"'
            f' density="{hand.segment_density_kg_m3:.10g}" class="skin"{fr}/>'
            f'{_nail_xml(f, hand, j)}'
            f'{site_xml}'
        )
        closes.append("</body>")
    return "".join(parts) + "".join(closes)


def build_mjcf(obj: ObjectSpec = DEFAULT_OBJECT, hand: HandParams = DEFAULT_HAND,
               scene: SceneParams = DEFAULT_SCENE) -> str:
    """The whole scene as MJCF text (compile with ``mujoco.MjModel.from_xml_string``)."""
    sites: dict[str, list[dict]] = {}
    for s in receptor_layout(hand):
        sites.setdefault(s["body"], []).append(s)
    hx, hy, hz = hand.palm_half_m
    px, py, pz = scene.plate_half_m
    top = scene.plate_top_m
    rt = scene.recess_tube_radius_m
    rho = scene.recess_ring_radius_m
    ring = []
    nseg = scene.recess_segments
    for k in range(nseg):
        a0 = 2 * math.pi * k / nseg
        a1 = 2 * math.pi * (k + 1) / nseg
        ends = _f(rho * math.cos(a0), rho * math.sin(a0), top + rt,
                  rho * math.cos(a1), rho * math.sin(a1), top + rt)
        ring.append(
            f'<geom name="recess{k}" type="capsule" size="{rt:.10g}" fromto="{ends}"'
            f' class="static"/>'
        )
    dx, dy = scene.dowel_pos_m
    dh = (scene.dowel_top_m - top) / 2
    kp_s, kp_r = scene.wrist_kp
    kv_s, kv_r = scene.wrist_kv
    wj = []
    for name, typ, ax in zip(WRIST_JOINTS, ["slide"] * 3 + ["hinge"] * 3,
                             ["1 0 0", "0 1 0", "0 0 1", "0 0 1", "0 1 0", "1 0 0"]):
        wj.append(f'<joint name="{name}" type="{typ}" axis="{ax}" damping="0" armature="0.01"/>')
    acts = []
    for i, name in enumerate(WRIST_JOINTS):
        kp = kp_s if i < 3 else kp_r
        kv = kv_s if i < 3 else kv_r
        # Position servo whose target is the actuator's activation, integrating the commanded
        # velocity (ctrl): force = kp (act - q). A linear wrist segment is then computed inside
        # MuJoCo and the physics can run many steps per Python call.
        acts.append(f'<general name="p_{name}" joint="{name}" dyntype="integrator" actearly="true"'
                    f' gainprm="{kp:.10g}" biastype="affine" biasprm="0 {-kp:.10g} 0"'
                    f' ctrllimited="false" actlimited="false"/>')
    for i, name in enumerate(WRIST_JOINTS):
        kv = kv_s if i < 3 else kv_r
        # Velocity servo, fed the same commanded velocity: force = kv (ctrl - qdot).
        acts.append(f'<general name="v_{name}" joint="{name}" gainprm="{kv:.10g}"'
                    f' biastype="affine" biasprm="0 0 {-kv:.10g}" ctrllimited="false"/>')
    # No touch sensors: receptor forces come from the individual contacts, spread over the
    # receptive fields, computed only at the skin's 10 Hz frame rate (TwinSim.receptor_force).
    sensors = []
    # Object contact sensors (C-side, cheap): net force and whether touching, per partner.
    partners = {"table": 'body2="world"', "plate": 'body2="plate"', "dowel": 'body2="dowel"',
                "thumb": 'subtree2="thumb0"', "index": 'subtree2="index0"',
                "middle": 'subtree2="middle0"', "palm": 'body2="hand"'}
    for k, sel in partners.items():
        sensors.append(f'<contact name="oc_{k}" body1="object" {sel} data="found force"'
                       f' reduce="netforce" num="1"/>')
    fr = _f(*hand.friction)
    sfr = _f(*scene.static_friction)
    return f"""<mujoco model="teachtool_twin">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{scene.timestep_s:.10g}" integrator="{scene.integrator}" cone="elliptic"
          impratio="{scene.impratio:.10g}" noslip_iterations="{scene.noslip_iterations}"/>
  <size memory="8M"/>
  <default>
    <default class="skin">
      <geom condim="6" friction="{fr}" solref="{_f(*hand.solref)}" solimp="{_f(*hand.solimp)}"
            contype="2" conaffinity="1"/>
    </default>
    <default class="static">
      <geom condim="6" friction="{sfr}" contype="1" conaffinity="0" rgba=".7 .7 .75 1"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 1" dir="0 0 -1"/>
    <geom name="table" type="plane" size="0.6 0.6 0.01" class="static" rgba=".5 .45 .4 1"/>
    <body name="plate" pos="0 0 0">
      <geom name="plate" type="box" size="{_f(px, py, pz)}" pos="0 0 {pz:.10g}" class="static"/>
      {''.join(ring)}
    </body>
    <body name="dowel" pos="{_f(dx, dy, 0)}">
      <geom name="dowel" type="cylinder" size="{scene.dowel_radius_m:.10g} {dh:.10g}"
            pos="0 0 {top + dh:.10g}" class="static" rgba=".6 .4 .2 1"/>
    </body>
    {_object_xml(obj, scene)}
    <body name="hand" pos="0 0 0" gravcomp="1">
      {''.join(wj)}
      <inertial pos="{hx:.10g} 0 {-hz:.10g}" mass="{hand.palm_mass_kg:.10g}"
                diaginertia="2e-4 2e-4 3e-4"/>
      <geom name="palm" type="box" size="{_f(hx, hy, hz)}" pos="{_f(hx, 0, -hz)}" class="skin"
            mass="0"/>
      {''.join(f'<site name="rx_{s["name"]}" pos="{_f(*s["pos"])}" size="{s["size"]:.10g}"'
               ' rgba="1 .3 .3 .3"/>' for s in sites.get("hand", []))}
      {''.join(_finger_xml(f, hand, sites) for f in hand.fingers)}
    </body>
  </worldbody>
  <actuator>
    {''.join(acts)}
  </actuator>
  <sensor>
    {''.join(sensors)}
  </sensor>
</mujoco>
"""


def params_dict(hand: HandParams = DEFAULT_HAND, scene: SceneParams = DEFAULT_SCENE) -> dict:
    """All parameters as plain data (for reports and debugging)."""
    return {"hand": asdict(hand), "scene": asdict(scene)}
