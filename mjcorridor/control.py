"""Flight controller of physics mode's quadrotors (``PhysicsConfig(body="quadrotor")``).

Vectorised over any leading axes (worlds, UAVs). Run at every MuJoCo substep, it turns the
commanded acceleration of the env step (``kinematics.commanded_acceleration``: the speed
limit folded in, exactly as kinematic mode moves the point mass) into four rotor thrusts:

1. Reference. Within an env step that starts at (p0, v0) with command a, the kinematic
   model flies p0 + v0 t + a t^2 / 2 with velocity v0 + a t. The desired acceleration is
   a + k_v (v_ref - v) + k_p (p_ref - p): feed-forward plus a PD on the kinematic path,
   which starts from the quadrotor's own state at every env step (so nothing is tracked
   across steps: errors left at the end of a step are the divergence from kinematic mode).
2. Thrust vector f = m (a_des + g e_z), with the thrust and tilt limits: the vertical
   component kept in [MIN_LIFT, MAX_COLLECTIVE] x 4 T_max, then the horizontal one cut to
   f_z tan(max_tilt), so the desired body z axis is never tilted more than max_tilt.
3. Attitude: the geometric tracking controller on SO(3) of Lee, Leok and McClamroch (2010)
   with the heading held along world x: desired axes b3 = f / |f|, b2 = b3 x e_x / |.|,
   b1 = b2 x b3; collective thrust T = f . R e_z; attitude error
   e_R = vee(R_d^T R - R^T R_d) / 2; body torque tau = J (-w_n^2 e_R - 2 zeta w_n omega)
   + omega x J omega (desired rate neglected: the command changes only at env steps).
4. Mixer: the four rotor thrusts of the X frame (``ROTOR_XY``, ``ROTOR_SPIN``) that give
   (T, tau), with thrust priority when a rotor would leave [0, T_max]: T is kept
   (clipped to [0, 4 T_max]), the roll/pitch torque is scaled down until every rotor fits,
   then the yaw torque within what is left (``mix``).

The airframe (``Airframe``) is a Crazyflie 2 class quadrotor reading the paper's units as
metres and seconds; see ``Airframe.crazyflie``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .config import GRAVITY
from .geometry import FloatArray

CF2_MASS = 0.027
"""kg: the Crazyflie 2 of MuJoCo Menagerie (bitcraze_crazyflie_2/cf2.xml; Bitcraze: 27 g)."""
CF2_INERTIA = (2.3951e-5, 2.3951e-5, 3.2347e-5)
"""kg m^2, diagonal, of the same model (also gym-pybullet-drones' cf2p.urdf)."""
CF2_ARM = 0.0397
"""m, centre to rotor axis: gym-pybullet-drones' cf2x.urdf ``arm`` (X frame, 79 mm from
rotor to rotor across the diagonal, about 10 cm across with the propellers)."""
CF2_PROP_RADIUS = 0.0231
"""m, propeller radius: cf2x.urdf ``prop_radius`` 2.31348e-2 (drawn, not simulated)."""
CF2_TORQUE_COEFFICIENT = 7.94e-12 / 3.16e-10
"""m: rotor drag torque per newton of thrust, km / kf of cf2x.urdf (0.0251 m)."""
CF2_THRUST_TO_WEIGHT = 2.25
"""cf2x.urdf ``thrust2weight``; Menagerie's single body-z motor (ctrlrange [0, 0.35] N,
hover 0.26487 N) allows 1.32, too little to tilt and climb at once."""
CF2_MOTOR_LAG = 0.02
"""s, first-order time constant of rotor thrust (a modelling choice: no value in the sources
above; small brushed motors spin up in tens of milliseconds)."""

ROTOR_XY = np.array([[1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0], [1.0, 1.0]]) / math.sqrt(2.0)
"""Unit-arm (x, y) of rotors 0..3 in the body frame (X frame, body x forward): front
right, back right, back left, front left; multiply by the arm length."""
ROTOR_SPIN = np.array([1.0, -1.0, 1.0, -1.0])
"""Sign of each rotor's drag torque about body z per unit thrust (diagonal rotors alike)."""

MIN_LIFT = 0.1
"""Lower limit of the desired vertical thrust, in units of 4 T_max: the desired body z
axis always points up (a quadrotor that falls is still commanded upright)."""
MAX_COLLECTIVE = 0.85
"""Upper limit of the desired thrust vector's length, in units of 4 T_max: 15% of the
rotors' range is left to the torques (the mixer keeps thrust priority beyond that)."""


@dataclasses.dataclass(frozen=True)
class Gains:
    """Controller gains (for the Crazyflie airframe at a substep of up to 0.05 s with RK4).

    position (k_p, 1/s^2) and velocity (k_v, 1/s): PD on the kinematic reference path,
    critically damped (k_v^2 = 4 k_p), 4 times slower than the attitude loop.
    attitude (w_n, rad/s) and damping (zeta): natural frequency and damping of the
    attitude loop, per axis (the torques are scaled by the inertia). zeta = 1.3 rather than
    1: with the motor lag, zeta = 1 overshoots a saturated tilt by 3% (measured), 1.3 not.
    """

    position: float = 4.0
    velocity: float = 4.0
    attitude: float = 16.0
    damping: float = 1.3


@dataclasses.dataclass(frozen=True)
class Airframe:
    """A quadrotor: mass (kg), diagonal inertia (kg m^2), arm (m, centre to rotor axis),
    torque_coefficient (m, yaw torque per newton of rotor thrust), max_thrust (N, per
    rotor), max_tilt (rad, of the desired body z axis from vertical), gravity (m/s^2)."""

    mass: float = CF2_MASS
    inertia: tuple[float, float, float] = CF2_INERTIA
    arm: float = CF2_ARM
    torque_coefficient: float = CF2_TORQUE_COEFFICIENT
    max_thrust: float = CF2_THRUST_TO_WEIGHT * CF2_MASS * GRAVITY / 4
    max_tilt: float = math.radians(30.0)
    gravity: float = GRAVITY

    @classmethod
    def crazyflie(cls, mass: float = CF2_MASS, max_thrust: float | None = None,
                  max_tilt: float = math.radians(30.0)) -> Airframe:
        """The Crazyflie 2 class airframe of the constants above, scaled to `mass` (the
        inertia in proportion, so the rotational time scales stay those of the
        Crazyflie); max_thrust per rotor defaults to a thrust-to-weight ratio of 2.25."""
        scale = mass / CF2_MASS
        if max_thrust is None:
            max_thrust = CF2_THRUST_TO_WEIGHT * mass * GRAVITY / 4
        return cls(mass=mass, inertia=tuple(scale * i for i in CF2_INERTIA),
                   max_thrust=max_thrust, max_tilt=max_tilt)

    @property
    def thrust_to_weight(self) -> float:
        return 4 * self.max_thrust / (self.mass * self.gravity)

    @property
    def hover_thrust(self) -> float:
        """Per-rotor thrust that holds the quadrotor level in still air."""
        return self.mass * self.gravity / 4

    def allocation(self) -> FloatArray:
        """(4, 4) matrix A with (T, tau_x, tau_y, tau_z) = A @ rotor thrusts."""
        x, y = (self.arm * ROTOR_XY).T
        return np.stack([np.ones(4), y, -x, self.torque_coefficient * ROTOR_SPIN])


def quat_to_matrix(quat: FloatArray) -> FloatArray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) in MuJoCo's (w, x, y, z)."""
    w, x, y, z = np.moveaxis(quat, -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    rows = [1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)]
    return np.stack(rows, axis=-1).reshape(np.shape(quat)[:-1] + (3, 3))


def tilt(quat: FloatArray) -> FloatArray:
    """Angle (rad) between the body z axis and world z of unit quaternions (..., 4)."""
    w, x, y, _ = np.moveaxis(quat, -1, 0)
    return np.arccos(np.clip(1 - 2 * (x * x + y * y), -1.0, 1.0))


class FlightController:
    """The controller of the module docstring for one airframe; stateless.

    Written component by component on flat arrays (a few hundred UAVs per call, so the
    cost is the number of NumPy calls, about 120 per substep, not the arithmetic).
    """

    def __init__(self, airframe: Airframe, gains: Gains | None = None):
        self.airframe, self.gains = airframe, gains or Gains()
        a, g = airframe, self.gains
        self._inertia = np.asarray(a.inertia, dtype=float)
        self._allocation = a.allocation()
        self._mix = np.linalg.inv(self._allocation)            # (4, 4): thrusts = M @ wrench
        self._tan_tilt = math.tan(a.max_tilt)
        full = 4 * a.max_thrust
        self._lift = (MIN_LIFT * full, MAX_COLLECTIVE * full)
        # tau = kr * e_R + kw * omega + omega x J omega, per axis
        self._kr = -(g.attitude ** 2) * self._inertia
        self._kw = -2.0 * g.damping * g.attitude * self._inertia

    # ------------------------------------------------------------------ the stages
    def thrust_vector(self, accel: FloatArray) -> FloatArray:
        """Desired thrust vectors (..., 3) in N for desired accelerations (..., 3) (world
        frame), within the thrust and tilt limits (module docstring, stage 2)."""
        return np.stack(self._thrust_vector(*_components(accel)), axis=-1)

    def attitude(self, thrust: FloatArray) -> FloatArray:
        """Desired rotations (..., 3, 3), columns b1, b2, b3: body z along the thrust,
        heading along world x (module docstring, stage 3)."""
        b1, b2, b3 = self._attitude(*_components(thrust))
        return np.stack([np.stack(b, axis=-1) for b in (b1, b2, b3)], axis=-1)

    def torque(self, rotation: FloatArray, omega: FloatArray, desired: FloatArray
               ) -> FloatArray:
        """Body torques (..., 3) from rotations R (..., 3, 3), body rates omega (..., 3) and
        desired rotations (..., 3, 3)."""
        columns = [_components(np.asarray(rotation)[..., :, j]) for j in range(3)]
        wanted = [_components(np.asarray(desired)[..., :, j]) for j in range(3)]
        return np.stack(self._torque(columns, _components(omega), wanted), axis=-1)

    def mix(self, thrust: FloatArray, torque: FloatArray) -> FloatArray:
        """Rotor thrusts (..., 4) in [0, max_thrust] for collective thrusts (...) and body
        torques (..., 3).

        Unsaturated, A @ result = (thrust, torque) exactly (A = ``Airframe.allocation``).
        Otherwise thrust priority: the collective thrust is clipped to [0, 4 max_thrust]
        and kept; the roll/pitch part of the torque is scaled by the largest factor in
        [0, 1] that keeps every rotor in range, then the yaw part the same way within what
        remains. So the thrust, then roll and pitch, then yaw are honoured in that order,
        and each torque part keeps its direction.
        """
        thrust = np.asarray(thrust, dtype=float)
        torque = np.broadcast_to(np.asarray(torque, dtype=float), thrust.shape + (3,))
        return np.moveaxis(self._mix_rotors(thrust, *_components(torque)), 0, -1)

    def __call__(self, position: FloatArray, velocity: FloatArray, quat: FloatArray,
                 omega: FloatArray, accel: FloatArray, ref_position: FloatArray,
                 ref_velocity: FloatArray) -> FloatArray:
        """Rotor thrusts (..., 4) for the states (positions, velocities, quaternions
        (w, x, y, z), body rates, each (..., 3) or (..., 4)) given the commanded
        accelerations and the reference path point (position, velocity)."""
        g = self.gains
        desired = accel + g.velocity * (ref_velocity - velocity)
        desired += g.position * (ref_position - position)
        f = self._thrust_vector(*_components(desired))
        columns = _quat_columns(*_components(quat))
        collective = f[0] * columns[2][0] + f[1] * columns[2][1] + f[2] * columns[2][2]
        tau = self._torque(columns, _components(omega), self._attitude(*f))
        return np.moveaxis(self._mix_rotors(collective, *tau), 0, -1)

    # ------------------------------------------------------------------ on components
    def _thrust_vector(self, ax, ay, az):
        a = self.airframe
        low, high = self._lift
        fz = np.clip(a.mass * (az + a.gravity), low, high)
        fx, fy = a.mass * ax, a.mass * ay
        horizontal = np.hypot(fx, fy)
        cap = np.minimum(fz * self._tan_tilt, np.sqrt(np.maximum(high * high - fz * fz, 0.0)))
        over = horizontal > cap
        if over.any():
            scale = np.where(over, cap / np.maximum(horizontal, 1e-300), 1.0)
            fx, fy = fx * scale, fy * scale
        return fx, fy, fz

    @staticmethod
    def _attitude(fx, fy, fz):
        norm = np.sqrt(fx * fx + fy * fy + fz * fz)
        b3 = (fx / norm, fy / norm, fz / norm)
        side = np.hypot(b3[1], b3[2])                 # b2 = b3 x e_x / |.|, b1 = b2 x b3
        b2 = (np.zeros_like(side), b3[2] / side, -b3[1] / side)
        b1 = (side, b2[2] * b3[0], -b2[1] * b3[0])    # (b2y b3z - b2z b3y, b2z b3x, -b2y b3x)
        return b1, b2, b3

    def _torque(self, r, omega, d):
        """r, d: columns (r1, r2, r3) of R and R_d, each a triple of components."""
        def dot(u, v):
            return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
        # e_R = vee(R_d^T R - R^T R_d) / 2, with (R_d^T R)_ij = d_i . r_j
        e = (0.5 * (dot(d[2], r[1]) - dot(d[1], r[2])),
             0.5 * (dot(d[0], r[2]) - dot(d[2], r[0])),
             0.5 * (dot(d[1], r[0]) - dot(d[0], r[1])))
        j, kr, kw = self._inertia, self._kr, self._kw
        wx, wy, wz = omega
        jx, jy, jz = j[0] * wx, j[1] * wy, j[2] * wz          # omega x J omega
        return (kr[0] * e[0] + kw[0] * wx + (wy * jz - wz * jy),
                kr[1] * e[1] + kw[1] * wy + (wz * jx - wx * jz),
                kr[2] * e[2] + kw[2] * wz + (wx * jy - wy * jx))

    def _mix_rotors(self, thrust, tx, ty, tz):
        """(4, ...) rotor thrusts (see ``mix``)."""
        top = self.airframe.max_thrust
        m = self._mix
        base = np.clip(0.25 * np.asarray(thrust, dtype=float), 0.0, top)[None]
        shape = (4,) + base.shape[1:]
        roll_pitch = (m[:, 1].reshape(shape[:1] + (1,) * (len(shape) - 1)) * tx
                      + m[:, 2].reshape(shape[:1] + (1,) * (len(shape) - 1)) * ty)
        rotors = base + _fit(base, roll_pitch, top) * roll_pitch
        yaw = m[:, 3].reshape(shape[:1] + (1,) * (len(shape) - 1)) * tz
        rotors = rotors + _fit(rotors, yaw, top) * yaw
        return np.clip(rotors, 0.0, top, out=rotors)


def _components(x):
    """The last-axis components of x as a tuple of views."""
    x = np.asarray(x, dtype=float)
    return tuple(x[..., i] for i in range(x.shape[-1]))


def _quat_columns(w, x, y, z):
    """Columns (r1, r2, r3) of the rotation matrix of unit quaternions, as components."""
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    return ((1 - 2 * (yy + zz), 2 * (xy + wz), 2 * (xz - wy)),
            (2 * (xy - wz), 1 - 2 * (xx + zz), 2 * (yz + wx)),
            (2 * (xz + wy), 2 * (yz - wx), 1 - 2 * (xx + yy)))


def _fit(base: FloatArray, delta: FloatArray, top: float) -> FloatArray:
    """Largest s in [0, 1] (1, ...) with 0 <= base + s delta <= top for all 4 rotors (axis 0),
    base in range."""
    room = np.where(delta > 0, top - base, -base)
    scale = np.full(np.broadcast_shapes(room.shape, delta.shape), np.inf)
    np.divide(room, delta, out=scale, where=delta != 0)
    return np.clip(scale.min(axis=0, keepdims=True), 0.0, 1.0)
