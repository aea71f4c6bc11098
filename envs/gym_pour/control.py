"""Operational-space control at the physics rate (500 Hz), waypoint splines, the arm's Cartesian
motion limits, minimum-jerk timing.

OSC (Khatib): Lambda = (J M^-1 J^T)^-1, tau = J^T Lambda (a_ff + Kp e + Kd (v_des - v)) + bias
+ N^T tau_posture, with the dynamically consistent null-space projector N^T = I - J^T Lambda J M^-1.
Gains Kp = 400 (position) / 300 (orientation) 1/s^2, critical damping: the oracle pour is
tracked within about 1 mm on average (docs/gym_pour.md, Tracking).
The thesis executes on a Cartesian impedance controller (section 4.9); this is the simulated
counterpart.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation, Slerp


class OperationalSpaceController:
    """Tracks a site pose with torques on the first `n_arm` dofs (the arm comes first)."""

    def __init__(self, model: mujoco.MjModel, site_name: str, n_arm: int, torque_limits_nm,
                 kp_pos: float = 400.0, kp_rot: float = 300.0, kp_null: float = 20.0, joint_speed_limits=None):
        self.m = model
        self.site = model.site(site_name).id
        self.n = n_arm
        self.kp = np.array([kp_pos] * 3 + [kp_rot] * 3)
        self.kd = 2.0 * np.sqrt(self.kp)
        self.kp_null = kp_null
        self.kd_null = 2.0 * np.sqrt(kp_null)
        self.tau_max = np.asarray(torque_limits_nm, dtype=float)
        # joint speeds (rad/s) the torques must not drive the arm beyond (None: no limit)
        self.qd_max = None if joint_speed_limits is None else np.asarray(joint_speed_limits, dtype=float)
        self.joint_limited = False  # the last torque() call held a joint to its speed limit
        self.joint_speed_ratio = 0.0  # the last reference twist's joint speeds / their limits (max)
        self._dls_damping = self.JOINT_SPEED_DLS_DAMPING ** 2 * np.eye(6)
        nv = model.nv
        self._jac = np.zeros((6, nv))
        self._minv_jt = np.zeros((6, nv))
        self._quat = np.zeros(4)
        self._quat_t = np.zeros(4)
        self._err_rot = np.zeros(3)
        self._vec = np.zeros(nv)
        self._res = np.zeros(nv)

    def torque(self, d: mujoco.MjData, p_target, R_target, v_target=None, w_target=None,
               q_posture=None, a_target=None, alpha_target=None) -> np.ndarray:
        """Joint torques (Nm, clipped to the limits). Call after mj_step1 (kinematics,
        factorised inertia and bias forces are current)."""
        m, n = self.m, self.n
        mujoco.mj_jacSite(m, d, self._jac[:3], self._jac[3:], self.site)
        mujoco.mj_solveM(m, d, self._minv_jt, self._jac)
        J = self._jac[:, :n]
        JMinv = self._minv_jt[:, :n]  # = (M^-1 J^T)^T on the arm block (M is block diagonal)
        lam_inv = J @ JMinv.T
        lam = np.linalg.inv(lam_inv + 1e-6 * np.eye(6))
        p = d.site_xpos[self.site]
        mujoco.mju_mat2Quat(self._quat, d.site_xmat[self.site])
        mujoco.mju_mat2Quat(self._quat_t, np.ascontiguousarray(R_target).reshape(9))
        mujoco.mju_subQuat(self._err_rot, self._quat_t, self._quat)  # in the site frame
        R = d.site_xmat[self.site].reshape(3, 3)
        err = np.concatenate([np.asarray(p_target) - p, R @ self._err_rot])
        qd = d.qvel[:n]
        v = J @ qd
        v_des = np.zeros(6)
        if v_target is not None:
            v_des[:3] = v_target
        if w_target is not None:
            v_des[3:] = w_target
        a_ff = np.zeros(6)
        if a_target is not None:
            a_ff[:3] = a_target
        if alpha_target is not None:
            a_ff[3:] = alpha_target
        F = lam @ (a_ff + self.kp * err + self.kd * (v_des - v))
        tau = J.T @ F + d.qfrc_bias[:n]
        if q_posture is not None:
            self._vec[:] = 0.0
            self._vec[:n] = self.kp_null * (np.asarray(q_posture) - d.qpos[:n]) - self.kd_null * qd
            mujoco.mj_mulM(m, d, self._res, self._vec)
            tau_null = self._res[:n]
            tau += tau_null - J.T @ (lam @ (JMinv @ tau_null))
        self.joint_limited = False
        if self.qd_max is not None:
            self.joint_speed_ratio = self._joint_speed_ratio(J, v_des)
            tau = self._hold_joint_speeds(d, tau, qd)
        return np.clip(tau, -self.tau_max, self.tau_max)

    JOINT_SPEED_MARGIN = 0.8  # the reference asks at most 80 % of a joint speed limit: headroom for the feedback
    JOINT_SPEED_DLS_DAMPING = 0.01  # damped least squares: bounded joint speeds next to singularities

    def _joint_speed_ratio(self, J, twist) -> float:
        """max_i |qd_i| / qd_max_i for the joint speeds qd that move the site at `twist` (linear,
        angular; damped least squares): > 1 when the reference asks more than the joints give."""
        if not twist.any():
            return 0.0
        qd = J.T @ np.linalg.solve(J @ J.T + self._dls_damping, twist)
        return float(np.max(np.abs(qd) / (self.JOINT_SPEED_MARGIN * self.qd_max)))

    def _hold_joint_speeds(self, d: mujoco.MjData, tau, qd):
        """tau changed so that no joint's speed after this physics step exceeds qd_max, as far as
        the joint-space dynamics without contacts predict it (qdd = M^-1 (tau - bias)); joints
        within their limits are not touched and tau is returned unchanged when none would
        exceed them."""
        m, n, dt = self.m, self.n, self.m.opt.timestep
        self._vec[:] = 0.0
        self._vec[:n] = tau - d.qfrc_bias[:n]
        mujoco.mj_solveM(m, d, self._res[None], self._vec[None])
        qd_next = qd + dt * self._res[:n]
        held = np.clip(qd_next, -self.qd_max, self.qd_max)
        if np.array_equal(held, qd_next):
            return tau
        self.joint_limited = True
        self._vec[:] = 0.0
        self._vec[:n] = (held - qd_next) / dt
        mujoco.mj_mulM(m, d, self._res, self._vec)
        return tau + self._res[:n]


# --------------------------------------------------------------------------- splines
def min_jerk(tau):
    """Minimum-jerk time scaling s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, tau clipped to [0, 1]."""
    t = np.clip(tau, 0.0, 1.0)
    return t ** 3 * (10 - 15 * t + 6 * t * t)


def hermite(p0, v0, p1, v1, T: float, t, with_acceleration: bool = False):
    """Cubic Hermite position and velocity (and acceleration) at time t in [0, T]."""
    s = np.clip(t / T, 0.0, 1.0)
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    p = h00 * p0 + h10 * T * v0 + h01 * p1 + h11 * T * v1
    v = (d00 * p0 + d10 * T * v0 + d01 * p1 + d11 * T * v1) / T
    if not with_acceleration:
        return p, v
    a00, a10, a01, a11 = 12 * s - 6, 6 * s - 4, -12 * s + 6, 6 * s - 2
    a = (a00 * p0 + a10 * T * v0 + a01 * p1 + a11 * T * v1) / (T * T)
    return p, v, a


class SegmentInterpolator:
    """Between two consecutive action targets (one control period apart) the reference is a
    C1 cubic Hermite, in position and in the rotation vector relative to the previous
    target: the end velocity is the finite difference of the last two targets and the start
    velocity the previous end velocity, so the splined path has no velocity jumps. Velocity
    and acceleration of the spline are fed forward to the controller."""

    def __init__(self, p0, R0):
        self.p_new = np.asarray(p0, dtype=float).copy()
        self.R_new = np.asarray(R0, dtype=float).copy()
        self.v_new = np.zeros(3)
        self.w_new = np.zeros(3)
        self._p = self.p_new[None]
        self._v = self._a = self._w = self._alpha = np.zeros((1, 3))
        self._R = self.R_new[None]
        self._dt = 1.0

    def set_target(self, p_new, R_new, T: float, n_samples: int):
        """New target reached T seconds from now; the reference is precomputed at
        n_samples + 1 evenly spaced times (the physics steps of one control period)."""
        p_prev, v_prev, R_prev, w_prev = self.p_new, self.v_new, self.R_new, self.w_new
        self.p_new = np.asarray(p_new, dtype=float).copy()
        self.R_new = np.asarray(R_new, dtype=float).copy()
        self.v_new = (self.p_new - p_prev) / T
        rv = Rotation.from_matrix(self.R_new @ R_prev.T).as_rotvec()
        self.w_new = rv / T
        ts = np.linspace(0.0, T, n_samples + 1)[:, None]
        self._dt = T / n_samples
        self._p, self._v, self._a = hermite(p_prev, v_prev, self.p_new, self.v_new, T, ts, True)
        r, self._w, self._alpha = hermite(np.zeros(3), w_prev, rv, self.w_new, T, ts, True)
        self._R = (Rotation.from_rotvec(r) * Rotation.from_matrix(R_prev)).as_matrix()

    def at(self, t: float):
        """(p, v, a, R, w, alpha) at time t since set_target (held after the end)."""
        i = int(round(t / self._dt))
        if i >= len(self._p) - 1:
            z = np.zeros(3)
            return self._p[-1], self._v[-1], z, self._R[-1], self._w[-1], z
        return self._p[i], self._v[i], self._a[i], self._R[i], self._w[i], self._alpha[i]


def min_jerk_pose_path(key_poses, durations_s, dt_s: float):
    """Robot-style waypoint path: straight segments between key poses (position + slerp)
    with minimum-jerk timing (`min_jerk`, the human demonstrator's formula too; zero velocity at
    every key pose). key_poses: list of (p, R).
    Returns (T, 3) positions and (T, 3, 3) rotations sampled every dt_s."""
    ps, Rs = [key_poses[0][0][None]], [key_poses[0][1][None]]
    for (p0, R0), (p1, R1), dur in zip(key_poses[:-1], key_poses[1:], durations_s):
        n = max(int(round(dur / dt_s)), 1)
        tau = np.arange(1, n + 1) / n
        s = min_jerk(tau)
        ps.append(p0[None] + s[:, None] * (p1 - p0)[None])
        sl = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([R0, R1])))
        Rs.append(sl(s).as_matrix())
    return np.concatenate(ps), np.concatenate(Rs)


# --------------------------------------------------------------------------- motion limits
class MotionLimiter:
    """Holds the reference the OSC tracks to the arm's Cartesian limits: the norms of the
    TCP's linear velocity (v_max, m/s) and acceleration (a_max, m/s^2), angular velocity
    (w_max, rad/s) and angular acceleration (alpha_max, rad/s^2), as the arm's own motion
    generator does (libfranka's rate limiter; Kinova's Cartesian speed limit).

    A reference sample within the limits, with the limiter on the reference, passes unchanged
    (bit for bit). Otherwise the limited reference chases the spline as fast as the limits
    allow: a closing speed of sqrt(2 * 0.9 a_max * distance) (braking at 90 % of a_max), capped
    at v_max, on top of the spline's own velocity; it rejoins the spline once within
    SYNC_* of it. The target itself is never changed: a fast command arrives late."""

    SYNC_POS_M = 1e-5
    SYNC_VEL_M_S = 1e-4
    SYNC_ROT_RAD = 1e-4
    SYNC_W_RAD_S = 1e-3
    BRAKE_MARGIN = 0.9

    def __init__(self, v_max: float, a_max: float, w_max: float, alpha_max: float, dt_s: float):
        self.v_max, self.a_max, self.w_max, self.alpha_max, self.dt = v_max, a_max, w_max, alpha_max, dt_s
        self._sq = (v_max * v_max, a_max * a_max, w_max * w_max, alpha_max * alpha_max)
        self._q = np.zeros((2, 4))
        self._e = np.zeros(3)
        self.reset(np.zeros(3), np.eye(3))

    def reset(self, p, R):
        """At rest at (p m, R) and on the reference."""
        self.p = np.asarray(p, dtype=float).copy()
        self.R = np.asarray(R, dtype=float).copy()
        self.v = np.zeros(3)
        self.w = np.zeros(3)
        self.synced = True
        self.v_cap, self.w_cap = self.v_max, self.w_max  # this step's speed caps (slow_for_joints)

    STEP_TOLERANCE = 1.05  # a sample's step from the last one may exceed max speed x dt by 5 % (spline curvature)

    def within(self, p, v, a, R, w, al) -> bool:
        """The sample's velocities and accelerations are within the limits, and so is its step
        from the last reference (p m, R)."""
        sv, sa, sw, sal = self._sq
        if not (v @ v <= sv and a @ a <= sa and w @ w <= sw and al @ al <= sal):
            return False
        dp = p - self.p
        step = self.STEP_TOLERANCE * self.dt
        if dp @ dp > sv * step * step:
            return False
        cos_angle = 0.5 * (float(np.sum(R * self.R)) - 1.0)  # trace(R R_last^T)
        return cos_angle >= math.cos(min(self.w_max * step, math.pi))

    def _chase(self, e, v, v_d, v_max, a_max):
        """(velocity, acceleration) after one step chasing the error e (moving at v_d) from velocity v."""
        dt = self.dt
        n = math.sqrt(e @ e)
        goal = v_d.copy()
        if n > 0:
            goal += e * (min(math.sqrt(2.0 * self.BRAKE_MARGIN * a_max * n), n / dt) / n)
        g = math.sqrt(goal @ goal)
        if g > v_max:
            goal *= v_max / g
        dv = goal - v
        m = math.sqrt(dv @ dv)
        if m > a_max * dt:
            dv *= a_max * dt / m
        return v + dv, dv / dt

    def _rotation_to(self, R_to, R_from):
        """World-frame rotation vector (rad) turning R_from into R_to (any angle up to pi)."""
        q_to, q_from, e = self._q[0], self._q[1], self._e
        mujoco.mju_mat2Quat(q_to, np.ascontiguousarray(R_to).reshape(9))
        mujoco.mju_mat2Quat(q_from, np.ascontiguousarray(R_from).reshape(9))
        mujoco.mju_subQuat(e, q_to, q_from)  # q_from * exp(e) = q_to: e in R_from's frame
        return R_from @ e

    def _turn(self, R, w, dt):
        """exp(w dt) R: R turned at the world-frame angular velocity w (rad/s) for dt."""
        q, out = self._q[0], np.empty(9)
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).reshape(9))
        mujoco.mju_quatIntegrate(q, R.T @ w, dt)
        mujoco.mju_quat2Mat(out, q)
        return out.reshape(3, 3)

    def slow_for_joints(self, ratio: float):
        """The joints need `ratio` times their speed limits for the current reference twist
        (OperationalSpaceController.joint_speed_ratio): above 1, the next steps' speed caps
        are the current speeds / ratio (the reference slows down along its path, as far as
        the acceleration limits let it); at most 1, the caps are the arm's limits again."""
        if ratio > 1.0:
            self.v_cap = min(self.v_max, float(np.linalg.norm(self.v)) / ratio)
            self.w_cap = min(self.w_max, float(np.linalg.norm(self.w)) / ratio)
        else:
            self.v_cap, self.w_cap = self.v_max, self.w_max

    def filter(self, p_d, v_d, a_d, R_d, w_d, al_d):
        """The reference for this physics step: (p, v, a, R, w, alpha, limited) from the spline
        sample (p_d m, v_d m/s, a_d m/s^2, R_d, w_d rad/s, al_d rad/s^2)."""
        capped = self.v_cap < self.v_max or self.w_cap < self.w_max
        if self.synced and not capped and self.within(p_d, v_d, a_d, R_d, w_d, al_d):
            self.p, self.v, self.R, self.w = p_d, v_d, R_d, w_d
            return p_d, v_d, a_d, R_d, w_d, al_d, False
        self.synced = False
        v, a = self._chase(p_d - self.p, self.v, v_d, self.v_cap, self.a_max)
        p = self.p + v * self.dt
        w, al = self._chase(self._rotation_to(R_d, self.R), self.w, w_d, self.w_cap, self.alpha_max)
        R = self._turn(self.R, w, self.dt)
        self.p, self.v, self.R, self.w = p, v, R, w

        def small(x, tol):
            return x @ x < tol * tol

        self.synced = bool(small(p - p_d, self.SYNC_POS_M) and small(v - v_d, self.SYNC_VEL_M_S)
                           and small(self._rotation_to(R_d, R), self.SYNC_ROT_RAD)
                           and small(w - w_d, self.SYNC_W_RAD_S))
        return p, v, a, R, w, al, True
