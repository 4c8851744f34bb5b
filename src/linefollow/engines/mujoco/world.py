"""The original Gazebo world of the three_pi robot as a MuJoCo model, built at run time.

Every number that linefollow's config holds (wheel radius and separation, camera optics and
clip range, motor torque and plugin rate, robot mass, camera rate) is read from the config;
what only the Gazebo world gives (link offsets, inertias, caster, contact values) is declared
once below, citing ``shared/reference/seed-system.md`` section 1a ("1a").

The floor is one plane carrying the track's own floor texture (``track.Floor``: the texels the
core camera samples), drawn unlit so that the renderer returns the texture's grey values.
"""

from __future__ import annotations

import math

import numpy as np

from linefollow.config import CameraConfig, MujocoConfig, SimConfig
from linefollow.engines.mujoco.gl import mujoco_module
from linefollow.world.track import BEYOND_ROAD, Track

# -- the Gazebo world (seed-system.md 1a) ----------------------------------------------------------
# base_link -> chassis_link: fixed joint at z 0.02 (1a "links").
CHASSIS_ABOVE_BASE = 0.02
# Chassis: 8 kg, diagonal inertia, inertial origin z 0.01 in the chassis frame (1a "chassis").
CHASSIS_MASS = 8.0
CHASSIS_INERTIA = (0.014637420416, 0.021980346124, 0.036084431721)
CHASSIS_COM_Z = 0.01
# Chassis shape: a 0.20 m disc with flats at y = +-0.0866, occupying z 0.04-0.06 (1a "chassis").
CHASSIS_RADIUS = 0.10
CHASSIS_FLAT_Y = 0.0866
CHASSIS_Z = (0.04, 0.06)
# Caster: sphere r 0.02 at (-0.08, 0, 0.025) in the chassis frame, frictionless (1a "caster").
CASTER_RADIUS = 0.02
CASTER_POS = (-0.08, 0.0, 0.025)
# Wheels: 1 kg, diagonal inertia, inertial origin x -0.00097124, 0.008 m wide (1a "wheels").
WHEEL_MASS = 1.0
WHEEL_INERTIA = (0.00032551617371, 0.00076656293161, 0.00044492054604)
WHEEL_COM_X = -0.00097124
WHEEL_WIDTH = 0.008
# Wheel joints at z 0.05 in the chassis frame, axis (0 1 0) (1a "wheel joints").
AXLE_Z = 0.05
# Camera fixed to the chassis at (0.08, 0, 0.15), pitched pi/7 (1a "camera"). The config's
# camera pitch / height / forward offset are the core's *effective* values (mount plus the rest
# tilt); a change of them from their defaults is added to this mount.
CAMERA_POS = (0.08, 0.0, 0.15)
CAMERA_PITCH = math.pi / 7
# Ground contact mu 1 / mu2 1 (1a "ground contact"); ODE, 1 ms step, gravity -9.8 (1a "physics").
GROUND_MU = 1.0
TIMESTEP = 0.001
GRAVITY = 9.8


# solimp's midpoint and power: MuJoCo's defaults (the sigmoid between dmin and dmax).
SOLIMP_MIDPOINT, SOLIMP_POWER = 0.5, 2.0
# Friction of torsion and rolling at the wheels (MuJoCo's defaults; the original has none).
TORSION_FRICTION, ROLLING_FRICTION = 0.005, 0.0001


def camera_fovy_deg(cam: CameraConfig) -> float:
    """MuJoCo's vertical field of view [deg] giving ``cam.hfov`` across ``cam.width`` pixels
    (MuJoCo derives the horizontal view from fovy and the image's aspect ratio)."""
    half_h = math.tan(cam.hfov / 2) * cam.height / cam.width
    return math.degrees(2 * math.atan(half_h))


def camera_mount(cam: CameraConfig) -> tuple[tuple[float, float, float], float]:
    """The camera's position in the chassis frame and its pitch (1a), shifted by any change
    of the config's effective camera pose from its defaults."""
    d = CameraConfig()
    x, y, z = CAMERA_POS
    return ((x + cam.forward_of_axle - d.forward_of_axle, y,
             z + cam.height_above_ground - d.height_above_ground),
            CAMERA_PITCH + cam.pitch - d.pitch)


def _chassis_vertices(n: int = 48) -> np.ndarray:
    """Vertices of the disc with its flats (a prism): the circle's points inside the flats
    and the flats' corners, at the bottom and the top of the chassis plate."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([CHASSIS_RADIUS * np.cos(a), CHASSIS_RADIUS * np.sin(a)], axis=1)
    ring = ring[np.abs(ring[:, 1]) < CHASSIS_FLAT_Y]
    cx = math.sqrt(CHASSIS_RADIUS**2 - CHASSIS_FLAT_Y**2)
    corners = np.array([[sx * cx, sy * CHASSIS_FLAT_Y] for sx in (-1, 1) for sy in (-1, 1)])
    outline = np.concatenate([ring, corners])
    return np.concatenate([np.c_[outline, np.full(len(outline), z)] for z in CHASSIS_Z])


def _f(*v: float) -> str:
    return " ".join(f"{x:.12g}" for x in v)


def _floor_xml(track: Track) -> tuple[str, str]:
    """The floor texture, material and plane: the plane spans the texture's extent exactly
    (texrepeat 1 1, not uniform), so texel (row, col) covers the world square ``Floor`` says."""
    fl = track.floor
    h, w = fl.image.shape
    x0, x1, y0, y1 = fl.extent
    asset = (f'<texture name="floor" type="2d" builtin="flat" width="{w}" height="{h}" '
             f'rgb1="0 0 0"/>'
             # Unlit: emission 1 and no light anywhere, so a pixel's colour is the texel's.
             '<material name="floor" texture="floor" texrepeat="1 1" texuniform="false" '
             'emission="1" specular="0" shininess="0" reflectance="0" rgba="1 1 1 1"/>')
    geom = (f'<geom name="floor" type="plane" pos="{_f((x0 + x1) / 2, (y0 + y1) / 2, 0)}" '
            f'size="{_f((x1 - x0) / 2, (y1 - y0) / 2, 0.1)}" material="floor" '
            'contype="0" conaffinity="0"/>')
    return asset, geom


def _wheel_xml(side: str, y: float, r: float, tune: MujocoConfig) -> str:
    """A wheel link on its hinge: a contact geom (sphere or cylinder) and, for the sphere, a
    cylinder of the wheel's true shape that only the renderer sees."""
    half = WHEEL_WIDTH / 2
    cyl = f'type="cylinder" size="{_f(r, half)}" euler="{_f(math.pi / 2, 0, 0)}"'
    if tune.wheel_contact == "sphere":
        contact = (f'<geom name="wheel_{side}" type="sphere" size="{_f(r)}" rgba="0 0 0 0" '
                   'contype="0" conaffinity="0"/>'
                   f'<geom {cyl} material="body" contype="0" conaffinity="0"/>')
    else:
        contact = f'<geom name="wheel_{side}" {cyl} material="body" contype="0" conaffinity="0"/>'
    return (f'<body name="wheel_{side}" pos="{_f(0, y, AXLE_Z)}">'
            f'<joint name="{side}" type="hinge" axis="0 1 0" armature="{_f(tune.armature)}" '
            f'damping="{_f(tune.wheel_damping)}"/>'
            f'<inertial pos="{_f(WHEEL_COM_X, 0, 0)}" mass="{_f(WHEEL_MASS)}" '
            f'diaginertia="{_f(*WHEEL_INERTIA)}"/>{contact}</body>')


def _robot_xml(cfg: SimConfig, tune: MujocoConfig) -> str:
    rc, cam = cfg.robot, cfg.camera
    # The chassis takes what the config's robot mass leaves after the two wheels; its inertia
    # scales with it (1a's inertia is that of 8 kg).
    mass = cfg.physics.mass - 2 * WHEEL_MASS
    if mass <= 0:
        raise ValueError(f"robot mass {cfg.physics.mass} kg leaves no mass for the chassis")
    inertia = [i * mass / CHASSIS_MASS for i in CHASSIS_INERTIA]
    (cx, cy, cz), pitch = camera_mount(cam)
    sp, cp = math.sin(pitch), math.cos(pitch)
    b = rc.wheel_separation / 2
    # Image x = the robot's right (pixel column 0 is its left), image y = up across the view.
    eye = (f'<camera name="eye" pos="{_f(cx, cy, cz)}" xyaxes="{_f(0, -1, 0, sp, 0, cp)}" '
           f'fovy="{_f(camera_fovy_deg(cam))}"/>')
    # Dropped from 1 mm above the floor (the engine settles it once: its rest pose).
    z0 = rc.wheel_radius - AXLE_Z + 0.001
    return (f'<body name="chassis" pos="{_f(0, 0, z0)}"><freejoint name="root"/>'
            f'<inertial pos="{_f(0, 0, CHASSIS_COM_Z)}" mass="{_f(mass)}" '
            f'diaginertia="{_f(*inertia)}"/>'
            '<geom name="chassis" type="mesh" mesh="chassis" material="body" '
            'contype="0" conaffinity="0"/>'
            f'<geom name="caster" type="sphere" size="{_f(CASTER_RADIUS)}" '
            f'pos="{_f(*CASTER_POS)}" material="body" contype="0" conaffinity="0"/>'
            f'{eye}{_wheel_xml("right", -b, rc.wheel_radius, tune)}'
            f'{_wheel_xml("left", b, rc.wheel_radius, tune)}</body>')


def _contacts_xml(tune: MujocoConfig) -> str:
    """Explicit floor pairs (every geom's own collision is off: robots never touch each
    other, and the pairs set each contact's values exactly): wheels with friction, the
    caster frictionless (condim 1), the chassis plate with friction should it ever touch."""
    soft = (f'solref="{_f(tune.contact_time_constant, tune.contact_damping_ratio)}" '
            f'solimp="{_f(tune.contact_dmin, tune.contact_dmax, tune.contact_width, SOLIMP_MIDPOINT, SOLIMP_POWER)}"')
    mu = tune.friction
    grip = f'condim="3" friction="{_f(mu, mu, TORSION_FRICTION, ROLLING_FRICTION, ROLLING_FRICTION)}" {soft}'
    return ('<contact>'
            f'<pair geom1="floor" geom2="wheel_right" {grip}/>'
            f'<pair geom1="floor" geom2="wheel_left" {grip}/>'
            f'<pair geom1="floor" geom2="caster" condim="1" {soft}/>'
            f'<pair geom1="floor" geom2="chassis" condim="3" '
            f'friction="{_f(GROUND_MU, GROUND_MU, TORSION_FRICTION, ROLLING_FRICTION, ROLLING_FRICTION)}" {soft}/>'
            '</contact>')


def _actuators_xml(cfg: SimConfig, tune: MujocoConfig) -> str:
    """The motor plugin's joint motors as velocity servos under its torque limit."""
    tq = cfg.physics.motor_torque
    limit = f'forcerange="{_f(-tq, tq)}"' if tq > 0 else 'forcelimited="false"'
    return '<actuator>' + ''.join(
        f'<velocity name="{s}" joint="{s}" kv="{_f(tune.servo_gain)}" {limit}/>'
        for s in ("right", "left")) + '</actuator>'


def world_xml(track: Track, cfg: SimConfig, tune: MujocoConfig | None = None) -> str:
    """The MJCF of one robot on ``track`` (the texture's texels are filled in by ``build``)."""
    tune = tune or MujocoConfig()
    cam = cfg.camera
    # MuJoCo truncates a builtin texture's colour to a byte: aim at the middle of grey 178.
    beyond = _f(*((BEYOND_ROAD + 0.5) / 255.0,) * 3)
    floor_asset, floor_geom = _floor_xml(track)
    verts = _f(*_chassis_vertices().ravel())
    return (
        '<mujoco model="three_pi">'
        '<compiler angle="radian" autolimits="true"/>'
        f'<option timestep="{_f(TIMESTEP)}" gravity="{_f(0, 0, -GRAVITY)}" cone="elliptic" '
        f'impratio="{_f(tune.impratio)}" integrator="{tune.integrator}"/>'
        # extent 1: the clip planes below are in metres (MuJoCo scales them by the extent).
        '<statistic extent="1" center="0 0 0"/>'
        '<visual>'
        f'<global offwidth="{max(cam.width, 64)}" offheight="{max(cam.height, 64)}"/>'
        # One sample per pixel: a pixel shows the floor at its centre, as the core's ray does.
        '<quality offsamples="0" shadowsize="0"/>'
        '<headlight active="0" ambient="0 0 0" diffuse="0 0 0" specular="0 0 0"/>'
        f'<map znear="{_f(cam.clip_near)}" zfar="{_f(cam.clip_far)}" haze="0"/>'
        '</visual>'
        '<asset>'
        f'{floor_asset}'
        # Where a ray meets nothing (beyond the floor or the clip range): grey 178.
        f'<texture name="sky" type="skybox" builtin="flat" rgb1="{beyond}" rgb2="{beyond}" '
        'width="8" height="8"/>'
        '<material name="body" rgba="0.2 0.2 0.8 1" emission="1"/>'
        f'<mesh name="chassis" vertex="{verts}"/>'
        '</asset>'
        f'<worldbody>{floor_geom}{_robot_xml(cfg, tune)}</worldbody>'
        f'{_contacts_xml(tune)}{_actuators_xml(cfg, tune)}'
        '</mujoco>')


def _fill_floor(model, track: Track) -> None:
    """The floor's texels into the compiled texture (grey to RGB). Row 0 of a plane's texture
    is drawn at its +y edge, as the floor image's row 0 lies (checked from above)."""
    mujoco = mujoco_module()
    tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, "floor")
    h, w = track.floor.image.shape
    adr, nch = int(model.tex_adr[tid]), int(model.tex_nchannel[tid])
    grey = track.floor.image
    view = model.tex_data[adr:adr + h * w * nch].reshape(h, w, nch)
    view[..., :3] = grey[..., None]
    if nch == 4:
        view[..., 3] = 255


def build(track: Track, cfg: SimConfig, tune: MujocoConfig | None = None) -> object:
    """The compiled model of one robot on ``track``, its floor texture filled in."""
    model = mujoco_module().MjModel.from_xml_string(world_xml(track, cfg, tune))
    _fill_floor(model, track)
    return model


# Compiled models by (track, config, tuning); the track by identity (a mutable dataclass).
_MODELS: dict[tuple[int, SimConfig, MujocoConfig], tuple[Track, object]] = {}
_MAX_MODELS = 8


def cached_model(track: Track, cfg: SimConfig, tune: MujocoConfig | None = None):
    """``build``, cached (compiling a large floor texture takes a while; callers only read
    the model)."""
    tune = tune or MujocoConfig()
    key = (id(track), cfg, tune)
    hit = _MODELS.get(key)
    if hit is not None and hit[0] is track:
        return hit[1]
    if len(_MODELS) >= _MAX_MODELS:
        _MODELS.clear()
    model = build(track, cfg, tune)
    _MODELS[key] = (track, model)
    return model
