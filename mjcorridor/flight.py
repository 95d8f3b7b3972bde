"""Compiled quadrotor flight for physics mode's numba backend (docs/design.md section 6).

``control.FlightController`` (numpy, the reference) runs between MuJoCo steps, so the numpy
path makes one ``mujoco.rollout`` call per substep. Here the controller is one compiled
function per UAV (``_rotor_thrusts``: the reference's arithmetic operation for operation,
no fused multiply-adds, so the same bits) and ``fly_worlds`` runs every substep of a range of
worlds through MuJoCo's C API (mj_setState, mj_step, mj_getState through ctypes, the GIL
released): the MuJoCo calls of ``mujoco.rollout``'s loop with the controller between them.
A thread per range of worlds flies the env step in one dispatch; worlds never share data,
so the result is the same whatever the thread count.

Imported only when a numba backend flies quadrotors (importing numba costs about half a
second); the kernels are compiled with ``cache=True`` into ``__pycache__``.
"""

from __future__ import annotations

import ctypes
import glob
import math
import os

import mujoco
import numpy as np
from numba import njit

from .control import FlightController
from .geometry import FloatArray

_jit = njit(cache=True, nogil=True)

LIBRARY_PATTERNS = ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll")
"""MuJoCo's C library in the mujoco package's folder (Linux, macOS, Windows)."""


def constants(controller: FlightController) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The controller as arrays for the kernels: scalars (mass, gravity, lowest and highest
    vertical thrust, tan(max_tilt), max_thrust, k_p, k_v), per-axis (3, 3) rows k_R, k_omega
    and the inertia, and the (4, 4) mixer (rotor thrusts = mix @ (T, tau))."""
    a, g = controller.airframe, controller.gains
    low, high = controller._lift
    scalars = np.array([a.mass, a.gravity, low, high, controller._tan_tilt, a.max_thrust,
                        g.position, g.velocity])
    axes = np.stack([controller._kr, controller._kw, controller._inertia])
    return scalars, axes, np.ascontiguousarray(controller._mix)


@_jit
def _fit(base, delta, top):
    """Largest s in [0, 1] with 0 <= base + s delta <= top for the 4 rotors (control._fit)."""
    scale = np.inf
    for r in range(4):
        if delta[r] != 0:
            room = top - base[r] if delta[r] > 0 else -base[r]
            scale = min(scale, room / delta[r])
    return min(max(scale, 0.0), 1.0)


@_jit
def _rotor_thrusts(controller, p, v, q, w, a, ref_p, ref_v, out, work):
    """Rotor thrusts (4,) into `out` of one UAV: FlightController.__call__ on components
    (work: (2, 4) scratch)."""
    scalars, axes, mix = controller
    mass, gravity, low, high = scalars[0], scalars[1], scalars[2], scalars[3]
    tan_tilt, top, kp, kv = scalars[4], scalars[5], scalars[6], scalars[7]
    # desired acceleration, then the thrust vector within the tilt and thrust limits
    dx = a[0] + kv * (ref_v[0] - v[0]) + kp * (ref_p[0] - p[0])
    dy = a[1] + kv * (ref_v[1] - v[1]) + kp * (ref_p[1] - p[1])
    dz = a[2] + kv * (ref_v[2] - v[2]) + kp * (ref_p[2] - p[2])
    fz = min(max(mass * (dz + gravity), low), high)
    fx, fy = mass * dx, mass * dy
    horizontal = math.hypot(fx, fy)
    cap = min(fz * tan_tilt, math.sqrt(max(high * high - fz * fz, 0.0)))
    if horizontal > cap:
        scale = cap / max(horizontal, 1e-300)
        fx, fy = fx * scale, fy * scale
    # desired axes: b3 along the thrust, b2 = b3 x e_x / |.|, b1 = b2 x b3
    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    b3x, b3y, b3z = fx / norm, fy / norm, fz / norm
    side = math.hypot(b3y, b3z)
    b2y, b2z = b3z / side, -b3y / side
    b1x, b1y, b1z = side, b2z * b3x, -b2y * b3x
    # columns of R (control._quat_columns)
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz, wx, wy, wz = qx * qy, qx * qz, qy * qz, qw * qx, qw * qy, qw * qz
    r1x, r1y, r1z = 1 - 2 * (yy + zz), 2 * (xy + wz), 2 * (xz - wy)
    r2x, r2y, r2z = 2 * (xy - wz), 1 - 2 * (xx + zz), 2 * (yz + wx)
    r3x, r3y, r3z = 2 * (xz + wy), 2 * (yz - wx), 1 - 2 * (xx + yy)
    collective = fx * r3x + fy * r3y + fz * r3z
    # e_R = vee(R_d^T R - R^T R_d) / 2 (b2's x component, 0, enters as in the reference)
    e0 = 0.5 * ((b3x * r2x + b3y * r2y + b3z * r2z) - (0.0 * r3x + b2y * r3y + b2z * r3z))
    e1 = 0.5 * ((b1x * r3x + b1y * r3y + b1z * r3z) - (b3x * r1x + b3y * r1y + b3z * r1z))
    e2 = 0.5 * ((0.0 * r1x + b2y * r1y + b2z * r1z) - (b1x * r2x + b1y * r2y + b1z * r2z))
    kr, kw, inertia = axes[0], axes[1], axes[2]
    ox, oy, oz = w[0], w[1], w[2]
    jx, jy, jz = inertia[0] * ox, inertia[1] * oy, inertia[2] * oz
    tx = kr[0] * e0 + kw[0] * ox + (oy * jz - oz * jy)
    ty = kr[1] * e1 + kw[1] * oy + (oz * jx - ox * jz)
    tz = kr[2] * e2 + kw[2] * oz + (ox * jy - oy * jx)
    # mixer with thrust priority, then roll/pitch, then yaw (control._mix_rotors)
    base = min(max(0.25 * collective, 0.0), top)
    rotors, delta = work[0], work[1]
    for r in range(4):
        rotors[r] = base
        delta[r] = mix[r, 1] * tx + mix[r, 2] * ty
    s = _fit(rotors, delta, top)
    for r in range(4):
        rotors[r] = base + s * delta[r]
        delta[r] = mix[r, 3] * tz
    s = _fit(rotors, delta, top)
    for r in range(4):
        out[r] = min(max(rotors[r] + s * delta[r], 0.0), top)


@_jit
def _air_force(q, v, air, drag, applied, i):
    """The force on UAV i's translational dofs in applied (qfrc_applied), ``physics.air_force``
    of its orientation q (4,), velocity v (3,) and air (3,), drag = (body_drag + rotor_drag,
    rotor_drag)."""
    k, rotor = drag[0], drag[1]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    b3x, b3y, b3z = 2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)
    rx, ry, rz = v[0] - air[0], v[1] - air[1], v[2] - air[2]
    along = rotor * (b3x * rx + b3y * ry + b3z * rz)
    applied[6 * i] = k * air[0] + along * b3x
    applied[6 * i + 1] = k * air[1] + along * b3y
    applied[6 * i + 2] = k * air[2] + along * b3z


@_jit
def rotor_thrusts(controller, position, velocity, quat, omega, accel, ref_position,
                  ref_velocity):
    """(M, 4) rotor thrusts of M UAVs (controller: ``constants``; the states (M, 3), quat
    (M, 4)): FlightController.__call__ on flat arrays."""
    out = np.empty((position.shape[0], 4))
    work = np.empty((2, 4))
    for u in range(position.shape[0]):
        _rotor_thrusts(controller, position[u], velocity[u], quat[u], omega[u], accel[u],
                       ref_position[u], ref_velocity[u], out[u], work)
    return out


@_jit
def fly_worlds(mujoco_c, model, data, views, spec, state0, accel, obstacle_path, air, drag,
               columns, controller, timestep, trajectory, sensors, thrusts, first, last):
    """Fly worlds first..last-1 through all S substeps of an env step on one MjData.

    mujoco_c: ``mujoco_functions()``; model, data: MjModel and MjData addresses; views: that
    MjData's ctrl, mocap_pos, sensordata, qacc_warmstart, warning.number and qfrc_applied
    arrays;
    spec: the mjtState of the states, state0 (B, nstate); accel (B, N, 3) commands;
    obstacle_path (S+1, B, M, 3); air (B, S, N, 3) the air at each UAV and substep
    (``physics.air_force``; (B, S, N, 0) without drag), drag (body_drag + rotor_drag,
    rotor_drag); columns: the state
    columns of the UAVs' positions, velocities, quaternions and body rates, (N, 3), (N, 3),
    (N, 4), (N, 3); controller:
    ``constants``. Writes trajectory (B, S, nstate), sensors (B, S, nsensordata) and the
    last substep's thrusts (B, N, 4). Per substep it does what a ``mujoco.rollout`` call of
    one step does: clear the warning counters and the warm start, set the controls (the
    flight controller's, from the state at the start of the substep and the kinematic
    path of the command from the env step's start), with drag the air's force
    (``physics.air_force`` of the air and the state at the substep's start) and the obstacle
    positions, mj_step, read the state and the sensors.
    """
    mj_step, mj_set_state, mj_get_state = mujoco_c
    ctrl, mocap_pos, sensordata, warmstart, warnings, applied = views
    pos_cols, vel_cols, quat_cols, omega_cols = columns
    n, s = accel.shape[1], trajectory.shape[1]
    ref_p, ref_v, work = np.empty(3), np.empty(3), np.empty((2, 4))
    p, v, q, w = np.empty(3), np.empty(3), np.empty(4), np.empty(3)
    for world in range(first, last):
        mj_set_state(model, data, state0[world].ctypes.data, spec)
        for k in range(s):
            row = state0[world] if k == 0 else trajectory[world, k - 1]
            t = k * timestep
            for i in range(n):
                a = accel[world, i]
                for c in range(3):
                    p0, v0 = state0[world, pos_cols[i, c]], state0[world, vel_cols[i, c]]
                    ref_p[c] = p0 + t * v0 + (0.5 * t * t) * a[c]
                    ref_v[c] = v0 + t * a[c]
                    p[c] = row[pos_cols[i, c]]
                    v[c] = row[vel_cols[i, c]]
                    w[c] = row[omega_cols[i, c]]
                for c in range(4):
                    q[c] = row[quat_cols[i, c]]
                _rotor_thrusts(controller, p, v, q, w, a, ref_p, ref_v, thrusts[world, i], work)
                for r in range(4):
                    ctrl[4 * i + r] = thrusts[world, i, r]
                if air.shape[3]:
                    _air_force(q, v, air[world, k, i], drag, applied, i)
            for j in range(mocap_pos.shape[0]):
                for c in range(3):
                    mocap_pos[j, c] = obstacle_path[k, world, j, c]
            warnings[:] = 0
            warmstart[:] = 0.0
            mj_step(model, data)
            mj_get_state(model, data, trajectory[world, k].ctypes.data, spec)
            sensors[world, k] = sensordata


def _library_path() -> str:
    folder = os.path.dirname(mujoco.__file__)
    for pattern in LIBRARY_PATTERNS:
        found = sorted(glob.glob(os.path.join(folder, pattern)))
        if found:
            return found[0]
    raise ValueError(f"backend 'numba' with quadrotors needs MuJoCo's C library, not found "
                     f"in {folder}; use backend='numpy'")


def mujoco_functions() -> tuple:
    """(mj_step, mj_setState, mj_getState) of the MuJoCo library the bindings loaded, as
    ctypes functions; ValueError (one line) if it is not there or not the same version."""
    library = ctypes.CDLL(_library_path())
    version = library.mj_versionString
    version.restype, version.argtypes = ctypes.c_char_p, []
    if version().decode() != mujoco.mj_versionString():
        raise ValueError(f"MuJoCo's C library is version {version().decode()}, the bindings "
                         f"{mujoco.mj_versionString()}; use backend='numpy'")
    pointer = ctypes.c_void_p
    step = library.mj_step
    step.restype, step.argtypes = None, [pointer, pointer]
    functions = [step]
    for name in ("mj_setState", "mj_getState"):
        function = getattr(library, name)
        function.restype, function.argtypes = None, [pointer, pointer, pointer, ctypes.c_int]
        functions.append(function)
    return tuple(functions)
