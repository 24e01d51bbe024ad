"""Who moves where: the ego vehicle's drive around a block and the cars, cyclists and pedestrians around it.

Everything is placed along the ego's loop so that moving objects are in view in most scans: cars ahead of and
behind the ego in its lane (the one behind waits with the ego at the stop line), oncoming cars and cyclists in
the other lane, cyclists the ego overtakes, walkers on both sidewalks (walking, slow at ~0.5 m/s, stop-and-go,
standing) and pedestrians crossing in front of the ego, timed so that no actor ever occupies the ego's lane when
a car of the ego's lane arrives.
"""

from __future__ import annotations

import math

import numpy as np

from .actors import SHAPES, Actor
from .town import CURB, LANE_OFFSET, SIDEWALK_OFFSET
from .trajectories import Path, SpeedProfile, Trajectory, drive_profile, keyframe_profile, lane

# The ego's block loop, counter-clockwise, as street-centreline waypoints (starts on a straight).
LOOP = np.array([[35.0, 0.0], [70.0, 0.0], [70.0, 70.0], [0.0, 70.0], [0.0, 0.0]])
LOOP_CW = np.array([[35.0, 0.0], [0.0, 0.0], [0.0, 70.0], [70.0, 70.0], [70.0, 0.0]])
TURN_RADIUS = 9.0
DT = 0.04


def _profile_time(profile: SpeedProfile, s_target: float) -> float:
    """First tabulated time at which the profile reaches arc length ``s_target`` (inf if never)."""
    idx = np.searchsorted(profile.s, s_target)  # s is non-decreasing
    return float(idx * profile.dt) if idx < len(profile.s) else math.inf


def build_traffic(
    seed_seq: np.random.SeedSequence, horizon: float, next_instance: list[int]
) -> tuple[Trajectory, list[Actor], dict]:
    """(ego trajectory, actors, facts for the scene description) for trajectories tabulated up to ``horizon``."""
    g_ego, g_on, g_cyc, g_walk, g_cross = (np.random.default_rng(s) for s in seed_seq.spawn(5))
    actors: list[Actor] = []

    def add(kind: str, traj: Trajectory, motion: str, rng: np.random.Generator) -> None:
        semantic, make = SHAPES[kind]
        inst = next_instance[0]
        next_instance[0] += 1
        actors.append(Actor(kind, semantic, inst, make(rng, inst, len(actors)), traj, motion))

    centre = Path(LOOP, TURN_RADIUS, closed=True)
    ego_lane = lane(LOOP, LANE_OFFSET, TURN_RADIUS, closed=True)
    stop_line = (float(g_ego.uniform(9.0, 13.0)), float(g_ego.uniform(1.5, 2.5)))
    lead2 = drive_profile(ego_lane, s0=g_ego.uniform(48, 60), v0=7.0, cruise=g_ego.uniform(8.0, 9.5),
                          duration=horizon, stops=(stop_line,), dt=DT)  # fmt: skip
    lead1 = drive_profile(ego_lane, s0=g_ego.uniform(18, 26), v0=7.0, cruise=g_ego.uniform(8.5, 10.0),
                          duration=horizon, stops=(stop_line,), leader=lead2, dt=DT)  # fmt: skip
    ego_p = drive_profile(ego_lane, s0=0.0, v0=7.0, cruise=g_ego.uniform(9.0, 11.0), duration=horizon,
                          stops=(stop_line,), leader=lead1, dt=DT)  # fmt: skip
    follow = drive_profile(ego_lane, s0=-g_ego.uniform(13, 18), v0=7.0, cruise=11.0, duration=horizon,
                           stops=(stop_line,), leader=ego_p, dt=DT)  # fmt: skip
    chain = [lead2, lead1, ego_p, follow]
    for prof, motion in ((lead2, "ahead"), (lead1, "ahead"), (follow, "stop-and-go")):
        add("car", Trajectory(ego_lane, prof), motion, g_ego)
    ego = Trajectory(ego_lane, ego_p)

    # oncoming cars, a chain around the whole loop; some halt at a stop line of their own
    on_lane = lane(LOOP_CW, LANE_OFFSET, TURN_RADIUS, closed=True)
    n_on = 6
    on_stop = (float(g_on.uniform(0.0, on_lane.length)), float(g_on.uniform(1.5, 4.0)))
    prev = None
    for k in range(n_on):
        s0 = on_lane.length * (0.35 + k / n_on) + g_on.uniform(-4, 4)
        stops = (on_stop,) if g_on.random() < 0.5 else ()
        prof = drive_profile(on_lane, s0=-s0, v0=7.0, cruise=g_on.uniform(7.0, 10.0), duration=horizon,
                             stops=stops, leader=prev, dt=DT)  # fmt: skip
        add("car", Trajectory(on_lane, prof), "oncoming", g_on)
        prev = prof

    # cyclists: two the ego overtakes (one stop-and-go), two oncoming (one slow)
    for k, (path_pts, ahead) in enumerate(((LOOP, 38.0), (LOOP, 85.0), (LOOP_CW, 120.0), (LOOP_CW, 200.0))):
        path = lane(path_pts, 3.0, TURN_RADIUS, closed=True)
        v = g_cyc.uniform(4.0, 5.5) if k != 3 else g_cyc.uniform(1.8, 2.4)
        s0 = ahead + g_cyc.uniform(-5, 5)
        s0 = s0 if path_pts is LOOP else -s0
        if k == 1:
            t_stop = g_cyc.uniform(2.0, 6.0)
            prof = keyframe_profile([0, t_stop, t_stop + 1.5, t_stop + 4.0, t_stop + 6.0], [v, v, 0, 0, v], s0, horizon)
            motion = "stop-and-go"
        else:
            prof = keyframe_profile([0.0], [v], s0, horizon)
            motion = "slow" if k == 3 else ("oncoming" if path_pts is LOOP_CW else "straight")
        add("cyclist", Trajectory(path, prof), motion, g_cyc)

    # walkers on both sidewalks all around the loop
    kinds = ["walk", "slow", "stop-and-go", "walk", "slow", "standing", "walk", "stop-and-go"]
    pos, k = -8.0, 0
    while pos < centre.length - 12.0:
        g = np.random.default_rng(g_walk.integers(2**63))
        inner = g.random() < 0.5
        backwards = g.random() < 0.5
        off = SIDEWALK_OFFSET + g.uniform(-0.9, 0.9)
        side = -off if inner else off
        path = (
            lane(LOOP_CW, -side, TURN_RADIUS, closed=True) if backwards else lane(LOOP, side, TURN_RADIUS, closed=True)
        )
        xy, _ = centre.evaluate(pos)
        s0 = path.locate(xy)
        kind = kinds[k % len(kinds)]
        v = {"walk": g.uniform(1.0, 1.6), "slow": g.uniform(0.4, 0.6), "stop-and-go": 1.2, "standing": 0.0}[kind]
        if kind == "stop-and-go":
            t1 = g.uniform(0.5, 4.0)
            prof = keyframe_profile([0, t1, t1 + 0.5, t1 + 3.5, t1 + 4.0], [v, v, 0, 0, v], s0, horizon)
        else:
            prof = keyframe_profile([0.0], [v], s0, horizon)
        add("pedestrian", Trajectory(path, prof, z=CURB), kind, g)
        pos += g.uniform(9.0, 16.0)
        k += 1

    # pedestrians crossing the street in front of the ego, before (or after) the cars of its lane pass
    crossings = 0
    for t_c in np.arange(3.0, horizon - 20.0, 10.0):
        g = np.random.default_rng([int(g_cross.integers(2**63)), int(t_c)])
        s_lane = float(ego_p.at(t_c + 4.0))
        xy, _heading = ego_lane.evaluate(s_lane)
        s_c = centre.locate(xy)
        if np.any(np.abs((centre.turn_centres() - s_c + centre.length / 2) % centre.length - centre.length / 2) < 20):
            continue  # not in a turn
        c, h = centre.evaluate(np.asarray([s_c - 3.0, s_c, s_c + 4.0]))
        n_right = np.stack([np.sin(h), -np.cos(h)], axis=1)
        o = SIDEWALK_OFFSET
        pts = np.array([c[0] + o * n_right[0], c[1] + o * n_right[1], c[1] - o * n_right[1], c[2] - o * n_right[2]])
        path = Path(pts, 0.8, closed=False)
        v = g.uniform(1.1, 1.5)
        s_foot = ego_lane.locate(c[1])
        arrive = min(_profile_time(p, s_foot - 4.5) for p in chain)
        leave = max(_profile_time(p, s_foot + 4.5) for p in chain)
        exit_len, enter_len = 3.0 + o + 0.6, 3.0 + (o - 2 * LANE_OFFSET) - 0.6
        t_start = arrive - 1.0 - exit_len / v - 0.25
        if t_start < 0.5:
            t_start = leave + 0.5 - enter_len / v
            if not math.isfinite(t_start) or t_start < 0.0:
                continue
        prof = keyframe_profile([0.0, t_start, t_start + 0.5], [0.0, 0.0, v], 0.0, horizon)
        add("pedestrian", Trajectory(path, prof, z=0.0), "crossing", g)
        crossings += 1

    facts = {"stop_line_s": stop_line[0], "stop_dwell_s": stop_line[1], "crossings": crossings}
    return ego, actors, facts
