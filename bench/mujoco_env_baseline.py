#!/usr/bin/env python3
"""MuJoCo baseline for `actor bench`: the same Aliengo URDF, settings and PD workload.

Per physics step (dt 1 ms): a numpy PD law on the 12 joints,
tau = tau_ff + 100 (q_d - q) + 4 (qd_d - qd), clipped to the effort limit, written to
qfrc_applied. A new random target every 10 steps, a reset to the standing pose every 1500.
Prints one JSON line.
"""
import argparse
import json
import pathlib
import time

import mujoco
import numpy as np

DT, GRAVITY, FRICTION = 0.001, 9.81, 0.8
KP, KD = 100.0, 4.0
SUBSTEPS, EPISODE_STEPS = 10, 1500
STANCE = np.tile([0.0, 0.80, -1.60], 4)  # hip, thigh, calf of FR, FL, RR, RL
TAU_MAX = np.tile([35.278, 35.278, 44.4], 4)
QD_MAX = np.tile([20.0, 20.0, 15.89], 4)
QD_SCALE = 0.25  # qd_d = a * QD_MAX * QD_SCALE, as ours (`stance` mapping, s_v)
REPO = pathlib.Path(__file__).resolve().parent.parent


def build_model(urdf, builtin=False):
    """URDF + free root joint + floor plane; the robot's geoms meet only the floor, as ours.
    `builtin`: a position actuator on each joint (K_p, K_d, force range = the effort limit),
    MuJoCo's own PD, as a MuJoCo user drives a PD-controlled robot."""
    spec = mujoco.MjSpec.from_file(str(urdf))
    if builtin:
        for j, tau in zip([j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_HINGE], TAU_MAX):
            act = spec.add_actuator()
            act.target, act.trntype = j.name, mujoco.mjtTrn.mjTRN_JOINT
            act.gaintype, act.biastype = mujoco.mjtGain.mjGAIN_FIXED, mujoco.mjtBias.mjBIAS_AFFINE
            act.gainprm[0] = KP
            act.biasprm[0:3] = [0.0, -KP, -KD]
            act.forcelimited, act.forcerange = True, [-tau, tau]
    spec.option.timestep = DT
    spec.option.gravity = [0, 0, -GRAVITY]
    spec.body("trunk").add_freejoint()
    for g in spec.geoms:
        g.contype, g.conaffinity = 2, 1
        g.friction = [FRICTION, 0.005, 0.0001]
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1],
                            contype=1, conaffinity=2, friction=[FRICTION, 0.005, 0.0001])
    return spec.compile()


def stance_qpos(model, data):
    """Standing pose: trunk level, joints at STANCE, lowest foot sphere touching z = 0."""
    data.qpos[:] = 0
    data.qpos[3] = 1.0  # identity quaternion
    data.qpos[7:] = STANCE
    mujoco.mj_kinematics(model, data)
    feet = [i for i in range(model.ngeom) if model.geom_type[i] == mujoco.mjtGeom.mjGEOM_SPHERE]
    data.qpos[2] = -min(data.geom_xpos[i][2] - model.geom_size[i][0] for i in feet)
    return data.qpos.copy()


def reset(model, data, qpos0):
    mujoco.mj_resetData(model, data)
    data.qpos[:] = qpos0
    mujoco.mj_forward(model, data)


def run(model, rng, random_scale, seconds=np.inf, max_steps=np.inf):
    """PD-controlled stepping until `seconds` of wall time or `max_steps` steps have passed."""
    data = mujoco.MjData(model)
    qpos0 = stance_qpos(model, data)
    lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]  # joint 0 is the free joint
    reset(model, data, qpos0)
    steps, start = 0, time.perf_counter()
    while steps < max_steps:
        if steps % EPISODE_STEPS == 0 and steps:
            reset(model, data, qpos0)
        if steps % SUBSTEPS == 0:  # a control step: new target; the clock is read here, as ours
            if time.perf_counter() - start >= seconds:
                break
            a = random_scale * rng.uniform(-1.0, 1.0, 12)
            q_d, qd_d, tau_ff = np.clip(STANCE + a, lo, hi), a * QD_MAX * QD_SCALE, a * TAU_MAX
        tau = tau_ff + KP * (q_d - data.qpos[7:]) + KD * (qd_d - data.qvel[6:])
        data.qfrc_applied[6:] = np.clip(tau, -TAU_MAX, TAU_MAX)
        mujoco.mj_step(model, data)
        steps += 1
    return steps, time.perf_counter() - start, data


def run_builtin(model, rng, seconds):
    """The built-in actuators: a new position target each control step, then SUBSTEPS
    physics steps in one call (no Python in between)."""
    data = mujoco.MjData(model)
    qpos0 = stance_qpos(model, data)
    lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
    reset(model, data, qpos0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        if steps % EPISODE_STEPS == 0 and steps:
            reset(model, data, qpos0)
        data.ctrl[:] = np.clip(STANCE + rng.uniform(-1.0, 1.0, 12), lo, hi)
        mujoco.mj_step(model, data, nstep=SUBSTEPS)
        steps += SUBSTEPS
    return steps, time.perf_counter() - start


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--urdf", default="assets/aliengo.urdf", help="relative paths: to the repo root")
    p.add_argument("--seconds", type=float, default=5.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--builtin", action="store_true", help="MuJoCo's position actuators instead of the PD law in Python")
    args = p.parse_args()
    if args.builtin:
        model = build_model(REPO / args.urdf, builtin=True)
        steps, secs = run_builtin(model, np.random.default_rng(args.seed), args.seconds)
        print(json.dumps({"engine": "mujoco", "actuators": "builtin", "version": mujoco.__version__,
                          "physics_steps_per_s": steps / secs, "seconds": secs}))
        return
    model = build_model(REPO / args.urdf)
    # Sanity check: hold the stance (no random part) for 1 s of simulated time.
    _, _, held = run(model, np.random.default_rng(args.seed), 0.0, max_steps=1000)
    steps, secs, _ = run(model, np.random.default_rng(args.seed), 1.0, seconds=args.seconds)
    print(json.dumps({"engine": "mujoco", "version": mujoco.__version__,
                      "physics_steps_per_s": steps / secs, "seconds": secs,
                      "trunk_z_after_1s_standing": float(held.xipos[model.body("trunk").id][2])}))


if __name__ == "__main__":
    main()
