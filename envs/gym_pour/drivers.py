"""Agent drivers: what moves the held bottle in a PourEnv. `ArmDriver` (PourFranka-v0,
PourKinova-v0): the bottle in a robot hand, IK to the grasped start pose, operational-space
control toward each action's target, feasibility reported by a FeasibilityMonitor.
`HumanDriver` (PourHuman-v0): a mocap hand welded to the free bottle, moved along a scripted
demonstration (human.py); the action is ignored.

A driver contributes its part of the MJCF, binds to the built model (`bind`), places the
agent at reset, applies its control in every physics step and adds its entries to the
observation ("agent_pos") and to the info.
"""

from __future__ import annotations

import functools
import math

import mujoco
import numpy as np

from . import grading, robots, scene
from .control import MotionLimiter, OperationalSpaceController, SegmentInterpolator
from .errors import PourEnvError
from .feasibility import FeasibilityMonitor, limit_margin_rad
from .human import StreamWatch, plan_around_obstacle, plan_human_demo
from .transforms import inv_T, make_T, mat_to_quat, quat_to_mat

# Start posture: IK from the home posture, then from random seeds (a fixed generator: the
# start posture must not depend on the episode's seed); the best solution keeps joint-limit
# margin (counted up to a cap: more margin than that buys nothing) and a high elbow (away
# from the table).
START_IK_RANDOM_SEEDS = 40
START_IK_SEED_RNG = 12345
START_IK_ITERS = 200
START_MARGIN_CAP_RAD = 0.6
START_ELBOW_WEIGHT_PER_M = 2.0  # score per metre of elbow (link 4) height
# the human's grip: solref 0.01 s, as a weld as stiff as the contacts (0.004 s) stalls CG and
# pushes grains through the bottle wall
HAND_WELD = ('<equality><weld name="grip" body1="hand" body2="bottle" relpose="0 0 0 1 0 0 0" '
             'solref="0.01 1" solimp="0.95 0.99 0.001 0.5 2"/></equality>')


def nearest_winding(q, limits) -> np.ndarray:
    """Joint angles (rad) with every joint whose range spans more than a turn (the UR's +-2 pi)
    moved by whole turns to the winding nearest the middle of its range: the same pose, with
    room to turn both ways (an IK solution at -315 deg has 45 deg left toward its limit, the
    same pose at +45 deg has 405). Joints with narrower or no limits are kept."""
    q = np.array(q, dtype=np.float64)
    lo, hi = limits[:, 0], limits[:, 1]
    wide = np.isfinite(lo) & np.isfinite(hi) & (hi - lo > 2 * math.pi)
    mid = 0.5 * (lo[wide] + hi[wide])  # only where both limits are finite: inf + -inf is nan
    q[wide] -= 2 * math.pi * np.round((q[wide] - mid) / (2 * math.pi))
    return q


# the held bottle touches the wrist it hangs from (link 7, flange); link 1 turns on the table
# top at the base (the Kinova's link 1 housing reaches into it)
def arm_contact_excludes(n_joints: int) -> str:
    """The bottle may touch the last link and the flange it hangs from; link 1 the table top."""
    return (f'<contact><exclude body1="bottle" body2="link{n_joints}"/><exclude body1="bottle" body2="flange"/>'
            '<exclude body1="world" body2="link1"/></contact>')


def grasp_tcp_in_bottle(spec: robots.RobotSpec, configuration, bottle) -> np.ndarray:
    """T_bottle_tcp: the TCP on the bottle axis at its grasp height; approach direction (TCP z)
    horizontal: a side grasp (Franka) from the side away from the cup (thesis 5.2), the others
    from behind (from the robot base, +x). The lifted protocol's grasp, and the oracle's."""
    left = configuration.grasp_side == "left"
    if spec.grasp == "side":
        approach = np.array([0.0, -1.0, 0.0]) if left else np.array([0.0, 1.0, 0.0])
    else:
        approach = np.array([1.0, 0.0, 0.0])
    # the hand's x axis points down the bottle for a left grasp and up for a right grasp
    # (mirror images: the Panda's asymmetric wrist (joint 7) keeps room for the pour)
    roll = 1.0 if spec.grasp != "side" or left else -1.0
    x_axis = np.array([0.0, 0.0, -1.0]) * roll
    y_axis = np.cross(approach, x_axis)
    R = np.stack([x_axis, y_axis, approach], axis=1)
    return make_T(R, [0.0, 0.0, bottle.grasp_height_m])


class AgentDriver:
    """Interface of the agent drivers (see the module docstring); times in seconds."""

    hand_label = scene.LABELS["robot"]  # segmentation label of the geoms of the body "hand"
    spec: robots.RobotSpec | None = None  # the arm's; None for the human demonstrator
    # the amount asked (the env's pour_amount option): the human tilts back once this many grains have
    # left the bottle; None: it pours all it can. The arms ignore it (their policy is asked instead)
    pour_out_grains: float | None = None

    def scene_parts(self, bottle: scene.BottleSpec) -> dict:
        """Keyword arguments of scene.scene_xml for the agent and the bottle it holds."""
        raise NotImplementedError

    def bind(self, sim):
        """Look up the agent's ids in a newly built model (sim: sim.Simulation)."""
        raise NotImplementedError

    def check_start_lift(self, lift_m: float):
        """Raise PourEnvError if the agent cannot start with the bottle lift_m above the table."""

    def reset(self, sim, T_world_bottle0, configuration, rng) -> dict:
        """Place the agent holding the bottle at T_world_bottle0; returns reset-only info entries."""
        raise NotImplementedError

    def command(self, pos, quat, clipped: bool, step: int):
        """A new action: the bottle's target position (m) and quaternion wxyz, world frame."""

    def physics_step(self, time_s: float, t_in_period_s: float, hold: bool):
        """One physics step with the agent's control; hold: keep the start pose (settling)."""
        raise NotImplementedError

    def end_of_period(self, step: int):
        """After the physics steps of one action (not after a simulation fault)."""

    def finished(self, time_s: float) -> bool:
        """True when the agent's episode is over (terminated)."""
        return False

    def agent_pose(self):
        """(position (3,) m, quaternion wxyz (4,), joint angles (n,) rad) for "agent_pos"."""
        raise NotImplementedError

    def info(self, time_s: float) -> dict:
        """The agent's entries of every step's info."""
        raise NotImplementedError


class HumanDriver(AgentDriver):
    """Scripted human demonstrator: a mocap hand welded to the free bottle."""

    hand_label = scene.LABELS["hand"]

    def __init__(self, control_hz: float):
        self.control_hz = control_hz

    def scene_parts(self, bottle):
        r, h = bottle.body_outer_radius_m + 0.012, bottle.grasp_height_m
        hand = ('<body name="hand" mocap="true" pos="0.3 0 0.0005">'
                f'<geom name="hand_visual" type="capsule" fromto="0 {r:.4f} {h - 0.03:.4f} 0 {r:.4f} {h + 0.03:.4f}" '
                'size="0.014" rgba="0.9 0.7 0.6 1" class="visual"/></body>')
        return {"bottle_body": scene.bottle_body_xml(bottle, "0.3 0 0.0005", free=True),
                "extra_worldbody": hand, "extra": HAND_WELD}

    def bind(self, sim):
        m = self.model = sim.model
        self.sim = sim
        self.data = sim.data
        self.mocap = m.body_mocapid[m.body("hand").id]
        self.bottle_qadr = m.jnt_qposadr[m.joint("bottle").id]

    def check_start_lift(self, lift_m):
        if lift_m > 0:
            raise PourEnvError("start_lift_m is for the robot envs; the human demonstrator always starts "
                               "with the bottle on the table (its pick phase lifts it)")

    def reset(self, sim, T_world_bottle0, configuration, rng):
        self._clock_s = 0.0  # where in its demonstration the human is (s): behind the episode's time by its holds
        self._clock_rate = 1.0  # +1: on along the demonstration, 0: held still, -1: turning back along it
        self.watch = None if self.pour_out_grains is None else StreamWatch(self.pour_out_grains, sim.n_grains, scene.TIMESTEP_S)
        plan = plan_human_demo if sim.obstacle is None else functools.partial(plan_around_obstacle, sim.obstacle)
        self.demo = plan(T_world_bottle0[:3, 3], sim.T_world_cup[:3, 3], sim.bottle_spec, sim.cup_spec,
                         rng, dt_s=scene.TIMESTEP_S, part=self.pour_out_grains is not None)
        d, a = self.data, self.bottle_qadr
        d.qpos[a:a + 3] = T_world_bottle0[:3, 3]
        d.qpos[a + 3:a + 7] = [1, 0, 0, 0]
        d.mocap_pos[self.mocap] = T_world_bottle0[:3, 3]
        d.mocap_quat[self.mocap] = [1, 0, 0, 0]
        hz = self.control_hz
        self.phase_boundaries = {k: (int(round(t0 * hz)), int(round(t1 * hz))) for k, (t0, t1) in self.demo.phase_times_s.items()}
        return {"phase_boundaries": dict(self.phase_boundaries), "demo_params": dict(self.demo.params)}

    def physics_step(self, time_s, t_in_period_s, hold):
        d = self.data
        if not hold and self.watch is not None and self.demo.can_stop_pouring(self._clock_s):
            rate = self.watch.look(time_s, self._grains_out, self._clock_s, self.demo.pour_window_s[1])
            if rate is None:  # the amount is out: tilt back
                self.demo, rate = self.demo.stop_pouring(self._clock_s), 1.0
            self._clock_rate = rate
        elif self._clock_rate != 1.0:
            self._clock_rate = 1.0
        if not hold:
            p, q = self.demo.pose_at(self._clock_s)
            d.mocap_pos[self.mocap] = p
            d.mocap_quat[self.mocap] = q
        mujoco.mj_step(self.model, d)
        if not hold:
            self._clock_s = max(self._clock_s + self._clock_rate * scene.TIMESTEP_S, 0.0)

    def _grains_out(self) -> int:
        """The grains out of the bottle (in the cup, in flight or spilled): what a person sees leave it."""
        sim = self.sim
        return sim.n_grains - int(grading.in_bottle_mask(sim.grain_positions(), sim.T_world_bottle(), sim.bottle_spec).sum())

    def finished(self, time_s):
        return self._clock_s >= self.demo.duration_s

    def agent_pose(self):
        return self.data.mocap_pos[self.mocap], self.data.mocap_quat[self.mocap], np.zeros(7)

    def info(self, time_s):
        d = self.data
        return {"phase": self.demo.phase_at(max(self._clock_s - 1e-9, 0.0)),
                "T_world_hand": make_T(quat_to_mat(d.mocap_quat[self.mocap]), d.mocap_pos[self.mocap])}


class ArmDriver(AgentDriver):
    """An arm (robots.RobotSpec, n joints) holding the bottle as a child body of its hand; each
    action's TCP target is splined over the control period and tracked by OSC at 500 Hz."""

    probe_bottle = True  # the self-collision check probes the held bottle against the arm's links

    def __init__(self, spec: robots.RobotSpec, control_hz: float, n_substeps: int):
        self.spec, self.control_hz, self.n_substeps = spec, control_hz, n_substeps
        self.n = spec.n_joints

    def scene_parts(self, bottle):
        body = scene.bottle_body_xml(bottle, "0 0 0.2", free=False)
        defaults, arm, actuators = robots.arm_mjcf_parts(self.spec, body, bottle.body_outer_radius_m)
        return {"bottle_body": "", "robot_xml": arm, "extra": actuators + arm_contact_excludes(self.n),
                "robot_defaults": defaults}

    def bind(self, sim):
        m = self.model = sim.model
        self.data, self.scratch, self.bottle_body = sim.data, sim.scratch, sim.bottle_body
        self.osc = OperationalSpaceController(m, "tcp", self.n, self.spec.torque_limits_nm,
                                              joint_speed_limits=self.spec.joint_speed_limits_rad_s)
        lim = self.spec.motion_limits
        self.limiter = MotionLimiter(lim.v_m_s, lim.a_m_s2, lim.w_rad_s, lim.alpha_rad_s2, scene.TIMESTEP_S)
        self.tcp_site = m.site("tcp").id
        self.limits = robots.limits_array(self.spec)
        self.feasibility = FeasibilityMonitor(m, sim.scratch, self.spec, self.tcp_site, self.limits,
                                              sim.bottle_body if self.probe_bottle else -1, sim.geom_label,
                                              self.control_hz)

    def T_world_tcp(self) -> np.ndarray:
        d = self.data
        return make_T(d.site_xmat[self.tcp_site].reshape(3, 3), d.site_xpos[self.tcp_site])

    def grasp_tcp_in_bottle(self, configuration, bottle) -> np.ndarray:
        """T_bottle_tcp of the lifted protocol (:func:`grasp_tcp_in_bottle`)."""
        return grasp_tcp_in_bottle(self.spec, configuration, bottle)

    def _start_posture(self, T_world_tcp):
        """Joint angles (rad) reaching T_world_tcp, the best of several IK seeds; None if none does."""
        m, scratch, spec = self.model, self.scratch, self.spec
        seeds = [np.array(spec.home_rad)]
        rng = np.random.default_rng(START_IK_SEED_RNG)
        lim = np.where(np.isfinite(self.limits), self.limits, np.array([-math.pi, math.pi]))
        seeds += [rng.uniform(lim[:, 0], lim[:, 1]) for _ in range(START_IK_RANDOM_SEEDS)]
        best = None
        for s in seeds:
            q, ok, pe, re = robots.solve_ik(m, scratch, self.tcp_site, self.n, T_world_tcp[:3, 3], T_world_tcp[:3, :3], s,
                                            self.limits, iters=START_IK_ITERS)
            if ok:
                q = nearest_winding(q, self.limits)
                scratch.qpos[:self.n] = q
                mujoco.mj_kinematics(m, scratch)
                elbow_z = scratch.xpos[m.body(spec.elbow_body).id][2]
                score = min(limit_margin_rad(q, self.limits), START_MARGIN_CAP_RAD) + START_ELBOW_WEIGHT_PER_M * elbow_z
                if best is None or score > best[1]:
                    best = (q, score)
        return None if best is None else best[0]

    def reset(self, sim, T_world_bottle0, configuration, rng):
        m, d = self.model, self.data
        self.feasibility.reset()
        self.T_bottle_tcp = self.grasp_tcp_in_bottle(configuration, sim.bottle_spec)
        # the bottle is a child body of the hand: hand -> tcp -> bottle
        T_hand_bottle = make_T(np.eye(3), [0, 0, self.spec.tcp_offset_m]) @ inv_T(self.T_bottle_tcp)
        m.body_pos[self.bottle_body] = T_hand_bottle[:3, 3]
        m.body_quat[self.bottle_body] = mat_to_quat(T_hand_bottle[:3, :3])
        T_world_tcp = T_world_bottle0 @ self.T_bottle_tcp
        q = self._start_posture(T_world_tcp)
        d.qpos[:self.n] = self.spec.home_rad if q is None else q
        self.q_posture = np.array(self.spec.home_rad) if q is None else q.copy()
        self.feasibility.ik_q = d.qpos[:self.n].copy() if q is None else q.copy()
        mujoco.mj_forward(m, d)
        T_ref = self.T_world_tcp() if q is None else T_world_tcp
        self._interp = SegmentInterpolator(T_ref[:3, 3], T_ref[:3, :3])
        self.limiter.reset(T_ref[:3, 3], T_ref[:3, :3])
        self.limited_now = self.joint_limited_now = self._counted = False
        self.limited_steps = 0
        if q is None:
            self.feasibility.flag("start_pose_unreachable", 0)
        return {"motion_limits": self.spec.motion_limits.as_dict()}

    def command(self, pos, quat, clipped, step):
        if clipped:
            self.feasibility.flag("out_of_workspace", step)
        T_target = make_T(quat_to_mat(quat), pos) @ self.T_bottle_tcp
        self._pending = self.feasibility.predict(self.data, T_target)
        self._interp.set_target(T_target[:3, 3], T_target[:3, :3], 1.0 / self.control_hz, self.n_substeps)
        self.limited_now = self.joint_limited_now = False
        self._counted = False

    def physics_step(self, time_s, t_in_period_s, hold):
        m, d = self.model, self.data
        mujoco.mj_step1(m, d)
        if hold:
            z = np.zeros(3)
            p, v, a, R, w, al = self._interp.p_new, z, z, self._interp.R_new, z, z
        else:
            p, v, a, R, w, al, limited = self.limiter.filter(*self._interp.at(t_in_period_s))
            self.limited_now |= limited
        d.ctrl[:self.n] = self.osc.torque(d, p, R, v, w, self.q_posture, a, al)
        if not hold:
            self.limiter.slow_for_joints(self.osc.joint_speed_ratio)
            self.joint_limited_now |= self.osc.joint_limited
            if (self.limited_now or self.joint_limited_now) and not self._counted:
                self._counted = True
                self.limited_steps += 1
        mujoco.mj_step2(m, d)
        self._last_ref = (p, R)

    def end_of_period(self, step):
        f = self.feasibility
        f.end_of_period(self.data, self.T_world_tcp(), *self._last_ref, step)
        if self._pending:
            f.confirm(self._pending, self.data, self.T_world_tcp(), self._interp.p_new, self._interp.R_new, step)

    def follows(self, poses, margin_rad: float) -> bool:
        """Whether the arm's IK follows TCP poses (4, 4) from its joints now, each solution warm-started
        from the last (the nearest solution, as the controller's null space takes it), every joint
        ``margin_rad`` from its limits (kinematics only, on the scratch data; nothing moves)."""
        from .feasibility import PREDICT_IK_ITERS, PREDICT_IK_TOL_POS_M, PREDICT_IK_TOL_ROT_RAD, joints_near_limit

        q = self.data.qpos[:self.n].copy()
        for T in poses:
            q, ok, _, _ = robots.solve_ik(self.model, self.scratch, self.tcp_site, self.n, T[:3, 3], T[:3, :3], q,
                                          self.limits, iters=PREDICT_IK_ITERS, tol_pos_m=PREDICT_IK_TOL_POS_M,
                                          tol_rot_rad=PREDICT_IK_TOL_ROT_RAD)
            if not ok or joints_near_limit(q, self.limits, margin_rad).any():
                return False
        return True

    def agent_pose(self):
        d = self.data
        q = d.qpos[:self.n].copy()
        cont = ~np.isfinite(self.limits[:, 0])
        q[cont] = (q[cont] + math.pi) % (2 * math.pi) - math.pi  # continuous joints wrapped to [-pi, pi)
        return d.site_xpos[self.tcp_site], mat_to_quat(d.site_xmat[self.tcp_site].reshape(3, 3)), q

    def info(self, time_s):
        f = self.feasibility
        return {"infeasible": f.infeasible, "infeasible_step": f.infeasible_step, "feasible": not f.infeasible,
                "collision": f.collision, "T_world_tcp": self.T_world_tcp(), "q": self.data.qpos[:self.n].copy(),
                "speed_limited": bool(self.limited_now), "joint_speed_limited": bool(self.joint_limited_now),
                "speed_limited_steps": int(self.limited_steps)}


#: gripper command (0 open .. 1 closed) at and above which the hand counts as closing on the bottle
GRIPPER_CLOSED_COMMAND = 0.5


class GraspingArmDriver(ArmDriver):
    """The full task (PourFrankaFull-v0, ...): the arm starts at its home posture with the gripper
    open, the bottle stands free on the table; each action is the TCP's target pose and the
    gripper command (0 open .. 1 closed), the fingers are a force-limited position servo
    (robots.GripperSpec) and the bottle is held by contact and friction alone."""

    free_bottle = True  # the bottle is no part of the arm (perturbations: its slip is physical)

    def scene_parts(self, bottle):
        defaults, arm, actuators = robots.gripper_mjcf_parts(self.spec)
        return {"bottle_body": scene.bottle_body_xml(bottle, "0.3 0 0.0005", free=True), "robot_xml": arm,
                "extra": actuators + '<contact><exclude body1="world" body2="link1"/></contact>',
                "robot_defaults": defaults, "cone": scene.GRASP_CONE, "impratio": scene.GRASP_IMPRATIO}

    # no bottle probes in the self-collision check: the free bottle is not where the IK puts the hand
    probe_bottle = False

    def bind(self, sim):
        super().bind(sim)
        m = self.model
        self.gripper_actuator = m.actuator("gripper").id
        self.finger_qadr = np.array([m.jnt_qposadr[m.joint(f).id] for f in ("finger_left", "finger_right")])
        self.pad_geoms = (m.geom("finger_left").id, m.geom("finger_right").id)
        self.bottle_qadr = m.jnt_qposadr[m.joint("bottle").id]
        self.T_bottle_tcp = None  # no grasp is assumed: the agent chooses it

    def check_start_lift(self, lift_m):
        if lift_m > 0:
            raise PourEnvError(f"start_lift_m={lift_m}: in the full task the bottle stands on the table and the arm "
                               f"grasps it; a bottle that starts in the hand is the lifted protocol "
                               f"(gym_pour/PourFranka-v0, ... or protocol='lifted')")

    def reset(self, sim, T_world_bottle0, configuration, rng):
        m, d = self.model, self.data
        self.feasibility.reset()
        g = self.spec.gripper
        q = np.array(self.spec.home_rad)
        d.qpos[:self.n] = q
        d.qpos[self.finger_qadr] = g.stroke_m
        a = self.bottle_qadr
        d.qpos[a:a + 3] = T_world_bottle0[:3, 3]
        d.qpos[a + 3:a + 7] = mat_to_quat(T_world_bottle0[:3, :3])
        m.geom_friction[list(self.pad_geoms), 0] = g.pad_friction  # a grasp_slip of the last episode made them slippery
        self.gripper_command = 0.0
        self.gripper_ctrl = g.stroke_m
        d.ctrl[self.gripper_actuator] = g.stroke_m
        self.q_posture = q.copy()
        self.feasibility.ik_q = q.copy()
        mujoco.mj_forward(m, d)
        T_ref = self.T_world_tcp()
        self._interp = SegmentInterpolator(T_ref[:3, 3], T_ref[:3, :3])
        self.limiter.reset(T_ref[:3, 3], T_ref[:3, :3])
        self.limited_now = self.joint_limited_now = self._counted = False
        self.limited_steps = 0
        return {"motion_limits": self.spec.motion_limits.as_dict(), "gripper": g.as_dict()}

    def command(self, pos, quat, clipped, step, gripper: float = 0.0):
        """A new action: the TCP's target (position m, quaternion wxyz, world) and the gripper
        command (0 open .. 1 closed)."""
        if clipped:
            self.feasibility.flag("out_of_workspace", step)
        self.gripper_command = float(gripper)
        T_target = make_T(quat_to_mat(quat), pos)
        self._pending = self.feasibility.predict(self.data, T_target)
        self.q_posture = self.posture_for(T_target)
        self._interp.set_target(T_target[:3, 3], T_target[:3, :3], 1.0 / self.control_hz, self.n_substeps)
        self.limited_now = self.joint_limited_now = False
        self._counted = False

    def posture_for(self, T_world_tcp) -> np.ndarray:
        """The null space's posture for a TCP target: the target's IK solution nearest the arm (the
        feasibility check's, warm-started from the joints), the joint path a planner's IK along the
        commanded poses predicts; the last posture when that IK fails. Measured against the
        alternatives on the particle policy's failed full-task trials (docs/gym_pour.md): home's
        posture fights such a path far from home, and pulling the solution toward home along the
        self-motion leaves it."""
        q = self.feasibility.ik_q
        return self.q_posture if self._pending or q is None else np.array(q, dtype=float)

    def physics_step(self, time_s, t_in_period_s, hold):
        g = self.spec.gripper
        target = g.stroke_m * (1.0 - self.gripper_command)
        step = g.speed_m_s * scene.TIMESTEP_S
        if target > self.gripper_ctrl:  # opening starts from where the fingers are, not from the squeeze's set point
            self.gripper_ctrl = max(self.gripper_ctrl, min(self.gripper_opening_m(), target))
        self.gripper_ctrl += float(np.clip(target - self.gripper_ctrl, -step, step))
        self.data.ctrl[self.gripper_actuator] = self.gripper_ctrl
        super().physics_step(time_s, t_in_period_s, hold)

    def gripper_opening_m(self) -> float:
        """The mean finger opening (m): 0 closed, the stroke fully open."""
        return float(np.mean(self.data.qpos[self.finger_qadr]))

    def pads_touching_bottle(self) -> tuple[bool, bool]:
        """Whether the left and the right pad touch the bottle now."""
        d, touching = self.data, [False, False]
        bottle = self.bottle_body
        body = self.model.geom_bodyid
        for i in range(d.ncon):
            c = d.contact[i]
            for k, pad in enumerate(self.pad_geoms):
                if (c.geom1 == pad and body[c.geom2] == bottle) or (c.geom2 == pad and body[c.geom1] == bottle):
                    touching[k] = True
        return touching[0], touching[1]

    def agent_pose(self):
        p, qt, q = super().agent_pose()
        return p, qt, np.append(q, self.gripper_opening_m())

    def info(self, time_s):
        out = super().info(time_s)
        left, right = self.pads_touching_bottle()
        out.update(gripper_command=self.gripper_command, gripper_opening_m=self.gripper_opening_m(),
                   pads_touching=[bool(left), bool(right)])
        return out


def make_driver(robot: str | None, control_hz: float, n_substeps: int, protocol: str = "lifted") -> AgentDriver:
    """The driver of an env: None -> HumanDriver, an arm of robots.ROBOTS -> ArmDriver (the
    lifted protocol: the bottle in the hand) or GraspingArmDriver (the full task)."""
    if robot is None:
        return HumanDriver(control_hz)
    cls = GraspingArmDriver if protocol == "full" else ArmDriver
    return cls(robots.ROBOTS[robot], control_hz, n_substeps)
