"""Shared cases of the planner tests (test_planner.py, test_planner_clearance.py): the robot, one
jitted ``evaluate_full``, a one-segment problem with a moving and a static obstacle, and numpy
capsule-sphere distances to check the clearance against."""

import jax
import numpy as np

import jaxplan
from jaxplan import planner as pl
from jaxplan.envelope import Obstacles
from jaxplan.robot import dh_frames_numpy

ROBOT = jaxplan.irb120()
EV_FULL = jax.jit(pl.evaluate_full)


def np_capsule_point(a, b, r, c):
    ab = b - a
    denom = ab @ ab
    u = 0.0 if denom == 0 else np.clip((c - a) @ ab / denom, 0.0, 1.0)
    return np.linalg.norm(a + u * ab - c) - r


def np_clearance(q, spheres):
    """Min over the envelope's capsules of the distance to spheres [(centre, radius)], numpy."""
    frames = dh_frames_numpy(*(np.asarray(getattr(ROBOT, n)) for n in
                               ("dh_d", "dh_a", "dh_alpha", "theta_offset")), q)
    best = np.inf
    for k, f in enumerate(ROBOT.capsule_frame):
        R, p = frames[f][:3, :3], frames[f][:3, 3]
        a = R @ np.asarray(ROBOT.capsule_a[k]) + p
        b = R @ np.asarray(ROBOT.capsule_b[k]) + p
        for c, rs in spheres:
            best = min(best, np_capsule_point(a, b, float(ROBOT.capsule_radius[k]), c) - rs)
    return best


C0, V_OBS = np.array([0.45, -0.25, 0.45]), np.array([-0.05, 0.1, 0.0])  # moving, linear
SIGMA_AXES = np.array([0.01, 0.03, 0.02])  # std per axis -> sigma = 0.03 (the largest)
STATIC_C, STATIC_R, MOVING_R = np.array([0.2, 0.35, 0.25]), 0.06, 0.04


def one_segment_problem(q0, qg, **kwargs):
    """K = 1 with a moving obstacle (13-point forecast with covariances) and a static sphere."""
    times = np.linspace(0.0, 6.0, 13)
    covs = np.broadcast_to(np.diag(SIGMA_AXES**2), (13, 3, 3))
    fc = pl.make_forecast(times, C0 + times[:, None] * V_OBS, MOVING_R, covs=covs)
    static = Obstacles.spheres(STATIC_C[None], np.array([STATIC_R]))
    return pl.make_problem(ROBOT, q0, qg, num_segments=1, t_max=10.0, forecast=fc, static=static,
                           **kwargs)


def np_pair_clearances(q, spheres):
    """(C, len(spheres)): every envelope capsule at q against every sphere (centre, radius), numpy."""
    frames = dh_frames_numpy(*(np.asarray(getattr(ROBOT, n)) for n in
                               ("dh_d", "dh_a", "dh_alpha", "theta_offset")), q)
    out = np.empty((len(ROBOT.capsule_frame), len(spheres)))
    for k, f in enumerate(ROBOT.capsule_frame):
        R, p = frames[f][:3, :3], frames[f][:3, 3]
        a, b = R @ np.asarray(ROBOT.capsule_a[k]) + p, R @ np.asarray(ROBOT.capsule_b[k]) + p
        for j, (c, rs) in enumerate(spheres):
            out[k, j] = np_capsule_point(a, b, float(ROBOT.capsule_radius[k]), c) - rs
    return out



def np_ssm_clearance(q, qd, spheres, tau, h=1e-6):
    """min over capsule-sphere pairs of d - tau max(closing, 0), closing by a numpy central
    difference of the pair's distance along qd (the spheres held still)."""
    frames = [dh_frames_numpy(*(np.asarray(getattr(ROBOT, n)) for n in
                                ("dh_d", "dh_a", "dh_alpha", "theta_offset")), qq) for qq in (q, q + h * qd, q - h * qd)]
    best = np.inf
    for k, f in enumerate(ROBOT.capsule_frame):
        ends = [(fr[f][:3, :3] @ np.asarray(ROBOT.capsule_a[k]) + fr[f][:3, 3],
                 fr[f][:3, :3] @ np.asarray(ROBOT.capsule_b[k]) + fr[f][:3, 3]) for fr in frames]
        rk = float(ROBOT.capsule_radius[k])
        for c, rs in spheres:
            d0, dp, dm = (np_capsule_point(a, b, rk, c) - rs for a, b in ends)
            closing = -(dp - dm) / (2 * h)
            best = min(best, d0 - tau * max(closing, 0.0))
    return best

