"""The fast paths of a step give bit-identical results to the plain building blocks they replace.

* the batched step (``fused.batch_step``, one compiled call) against the staged step (the public building
  blocks one by one, :class:`Staged`, this file's oracle);
* ``fused.sense_route_observe`` against ``ir_readings`` + ``compute_network`` + ``fill_comm_features`` +
  ``neighbour_lists``; the IR kernel's shortcuts against a ray-by-ray evaluation;
* ``fused.prepare_actions`` against numpy's astype/clip/multiply, ``physics.numpy_block_sum`` against
  ``np.sum``; rewards against ``rewards.step_rewards``;
* ``physics._step_kernel`` (pymunk's C calls made from compiled code) against the Python calls;
* an invalid action raises and changes nothing.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarm_relay_env import FLAG_NAMES, swarm_relay_v0
from swarm_relay_env.comms import NetworkState, compute_network, connectivity_progress, neighbour_lists
from swarm_relay_env.fused import int_buffer_size, prepare_actions, sense_route_observe
from swarm_relay_env.observations import fill_comm_features
from swarm_relay_env.physics import ArenaPhysics, make_physics, numpy_block_sum
from swarm_relay_env.rewards import step_rewards
from swarm_relay_env.sensors import SensorGeometry, _ray_hit_rel, ir_readings

CONFIGS = [
    {},
    {"arena": "2x5", "n_robots": 10, "wall_contact": "reference"},
    {"routing": "exact", "observation_mode": "ir"},
    {"routing": "sequential", "ir_detects_robots": True, "n_robots": 12},
    # the compiled kinematics: the fused table kernel against its staged stages
    {"physics": "kinematic", "n_robots": 20},
    {"physics": "kinematic", "arena": "2x5", "n_robots": 7, "wall_contact": "reference", "routing": "exact"},
    {"physics": "kinematic", "n_robots": 1, "observation_mode": "ir"},
]


def _actions(env, rng, k):
    kind = (k // 40) % 3
    if kind == 0:
        return {a: rng.uniform(-1.5, 1.5, 2).astype(np.float32) for a in env.agents}
    if kind == 1:
        return {a: rng.uniform(-1, 1, 2) for a in env.agents}
    return {a: [int(v) for v in rng.integers(-1, 2, 2)] for a in env.agents}


def _record(out, env):
    obs, rew, term, trunc, infos = out
    return (
        [(a, o.dtype.str, o.tobytes()) for a, o in obs.items()],
        repr([(a, type(r), r) for a, r in rew.items()]), repr(term), repr(trunc), repr(infos),
        env.poses.tobytes(), repr(env.metrics), env.state().tobytes(), env.ray_distances.tobytes(),
    )


class Staged:
    """The test oracle of ``fused.batch_step``: a step stage by stage from the public building blocks (the
    physics' ``step``, ``ir_readings`` and its noise, ``compute_network``, ``fill_comm_features``,
    ``neighbour_lists``, ``rewards.step_rewards``), numpy for the actions, the delay queue and the noise.

    Starts from the env's poses right after ``env.reset(seed=seed)``, with the env's generators (spawned alike).
    """

    def __init__(self, env, seed):
        cfg = self.cfg = env.config
        n = self.n = cfg.n_robots
        _place, motor, irn, chan = np.random.SeedSequence(seed).spawn(4)
        self.rng_motor, self.rng_ir, self.rng_chan = (np.random.default_rng(s) for s in (motor, irn, chan))
        self.phys = make_physics(cfg, env.poses)
        self.geom = SensorGeometry(cfg)
        self.net = NetworkState.empty(n)
        self.queue = np.zeros((cfg.actuation_delay_steps, n, 2))
        self.qpos = 0
        self.step_no = 0
        self.first = None
        self.collisions = 0
        self._sense(np.zeros((2, n), np.bool_))
        self.phi = connectivity_progress(self.net.closest_to_sink_m, cfg.home_sink_distance_m, cfg.comm_range_m)

    def _sense(self, contacts):
        cfg, n = self.cfg, self.n
        self.rays = np.empty((n, 7, cfg.ir_rays_per_sensor))
        ir = ir_readings(self.phys.poses, self.geom, rays_out=self.rays)
        if cfg.ir_noise_sd > 0.0:
            ir *= 1.0 + cfg.ir_noise_sd * self.rng_ir.standard_normal(ir.shape)
            np.clip(ir, 0.0, 1.0, out=ir)
        self.net = compute_network(self.phys.poses, cfg.home_xy, cfg.sink_xy, cfg.comm_range_m, cfg.optimal_range_m,
                                   cfg.routing, previous=self.net)
        net = self.net
        d = 7 if cfg.observation_mode == "ir" else 17
        self.obs = np.zeros((n, d), np.float32)
        self.obs[:, :7] = ir
        if d > 7:
            fill_comm_features(self.obs, 7, net.in_range, net.length, net.adj, net.on_longest, net.in_optimal_range)
        self.collided = contacts[0] | contacts[1]
        self.flags = np.stack([net.in_range[0], net.in_range[1], net.on_longest[0], net.on_longest[1],
                               net.in_optimal_range, self.collided, net.length[0] >= 0, net.length[1] >= 0])

    def step(self, actions):
        cfg = self.cfg
        frac = np.clip(np.array([actions[f"thymio_{i}"] for i in range(self.n)], dtype=np.float64), -1.0, 1.0)
        if cfg.actuation_delay_steps:
            frac, self.queue[self.qpos] = self.queue[self.qpos].copy(), frac
            self.qpos = (self.qpos + 1) % cfg.actuation_delay_steps
        wheels = frac * cfg.max_wheel_speed_mps
        if cfg.motor_noise_sd > 0.0:
            wheels *= 1.0 + cfg.motor_noise_sd * self.rng_motor.standard_normal(wheels.shape)
            np.clip(wheels, -cfg.max_wheel_speed_mps, cfg.max_wheel_speed_mps, out=wheels)
        self.phys.step(wheels)
        self._sense(self.phys.contacts)
        self.step_no += 1
        first = self.net.connected and self.first is None
        if first:
            self.first = self.step_no
        self.collisions += int(self.collided.sum())
        phi = connectivity_progress(self.net.closest_to_sink_m, cfg.home_sink_distance_m, cfg.comm_range_m)
        rewards = step_rewards(cfg, self.phi, phi, first, self.collided)
        self.phi = phi
        term = cfg.terminate_on_connection and self.net.connected
        trunc = not term and self.step_no >= cfg.max_cycles
        return rewards, term, trunc

    def metrics(self):
        return {"step": self.step_no, "connected": self.net.connected, "first_connection_step": self.first,
                "distance_m": float(self.phys.distance.sum()), "collisions": self.collisions}

    def infos_facts(self):
        ptr, idx, dist = neighbour_lists(self.net.adj, self.net.dist)
        return [(tuple(idx[ptr[i]:ptr[i + 1]].tolist()), tuple(dist[ptr[i]:ptr[i + 1]].tolist()),
                 self.net.home_route(i), self.net.sink_route(i)) for i in range(self.n)]


STAGED_CONFIGS = [*CONFIGS, {"motor_noise_sd": 0.05, "ir_noise_sd": 0.05, "n_robots": 9},
                  {"physics": "kinematic", "actuation_delay_steps": 2, "motor_noise_sd": 0.1, "n_robots": 6},
                  {"actuation_delay_steps": 1, "routing": "exact", "n_robots": 8}]


@pytest.mark.parametrize("kwargs", STAGED_CONFIGS)
def test_batched_step_equals_staged_step(kwargs):
    """The env's one compiled step against the stages it fuses, every step of a 300-step episode."""
    env = swarm_relay_v0.parallel_env(terminate_on_connection=False, max_cycles=300, **kwargs)
    rng = np.random.default_rng(3)
    obs, infos = env.reset(seed=5)
    ref = Staged(env, 5)
    k = 0
    while env.agents:
        assert np.stack(list(obs.values())).tobytes() == ref.obs.tobytes()
        facts = [(i["neighbours"], i["neighbour_distances"], i["home_route"], i["sink_route"]) for i in infos.values()]
        assert facts == ref.infos_facts()
        acts = _actions(env, rng, k)
        obs, rew, term, trunc, infos = env.step(acts)
        want_rew, want_term, want_trunc = ref.step(acts)
        assert np.array(list(rew.values())).tobytes() == want_rew.tobytes()
        assert set(term.values()) == {want_term} and set(trunc.values()) == {want_trunc}
        assert env.poses.tobytes() == ref.phys.poses.tobytes()
        assert env.ray_distances.tobytes() == ref.rays.tobytes()
        assert env.metrics == ref.metrics()
        flags = np.array([[i[f] for i in infos.values()] for f in FLAG_NAMES[:6]])
        assert np.array_equal(flags, ref.flags[:6])
        k += 1


@pytest.mark.parametrize("physics", ["pymunk", "kinematic"])
def test_invalid_action_raises_and_changes_nothing(physics):
    envs = [swarm_relay_v0.parallel_env(n_robots=6, terminate_on_connection=False, physics=physics)
            for _ in range(2)]
    for env in envs:
        env.reset(seed=2)
    rng = np.random.default_rng(0)
    for k in range(60):
        acts = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in envs[0].agents}
        if k % 10 == 3:
            bad = dict(acts)
            bad["thymio_4"] = np.array([np.nan, 0.0], np.float32)
            with pytest.raises(ValueError, match=r"finite: NaN or inf for \['thymio_4'\]"):
                envs[0].step(bad)
            with pytest.raises(ValueError, match=r"finite: NaN or inf for \['thymio_4'\]"):
                envs[0].step_arrays(np.stack([bad[a] for a in envs[0].agents]))
        a, b = envs[0].step(acts), envs[1].step(acts)
        assert _record(a, envs[0]) == _record(b, envs[1])


def test_prepare_actions_equals_numpy():
    rng = np.random.default_rng(1)
    special = np.array([0.0, -0.0, 1.0, -1.0, 1.0000001, -1.0000001, 1e30, -1e30, 1e-45, 0.5, -0.25])
    for dtype in (np.float32, np.float64):
        for speed in (0.2, 0.137, 3.0):
            arr = np.concatenate([special, rng.normal(0, 2, 29)]).reshape(20, 2).astype(dtype)
            want = np.clip(arr.astype(np.float64), -1.0, 1.0) * speed
            got = np.empty((20, 2))
            assert prepare_actions(arr, speed, got)
            assert got.tobytes() == want.tobytes()
            for bad in (np.nan, np.inf, -np.inf):
                arr2 = arr.copy()
                arr2[7, 1] = bad
                assert not prepare_actions(arr2, speed, got)


@pytest.mark.parametrize("reward_collision", [0.01, -0.5, 0.0, 2])
def test_rewards_equal_step_rewards(reward_collision):
    env = swarm_relay_v0.parallel_env(n_robots=8, terminate_on_connection=False, reward_collision=reward_collision,
                                      reward_time=0.003)
    env.reset(seed=4)
    seen_hits = False
    for k in range(150):
        phi_prev = env._phi
        first_before = env.metrics["first_connection_step"]
        acts = {a: np.array([1.0, 0.9 if k % 30 < 20 else -1.0], np.float32) for a in env.agents}
        _, rew, _, _, infos = env.step(acts)
        collided = np.array([infos[a]["collided"] for a in env.agents])
        first = first_before is None and env.metrics["first_connection_step"] is not None
        want = step_rewards(env.config, phi_prev, env._phi, first, collided).tolist()
        got = list(rew.values())
        assert [type(r) for r in got] == [float] * len(got)
        assert np.array(got).tobytes() == np.array(want).tobytes()
        seen_hits |= bool(collided.any())
    assert seen_hits


def _random_poses(rng, n, hw, hh, r):
    # many robots near walls and corners, some touching each other
    x = rng.uniform(-hw + r, hw - r, n)
    y = rng.uniform(-hh + r, hh - r, n)
    near = rng.random(n) < 0.6
    x[near] = np.sign(x[near]) * (hw - r - rng.uniform(0, 0.3, near.sum()))
    return np.stack([x, y, rng.uniform(-np.pi, np.pi, n)], axis=1)


@pytest.mark.parametrize("detect_robots", [False, True])
def test_ir_kernel_equals_ray_by_ray(detect_robots):
    env = swarm_relay_v0.parallel_env(n_robots=12, ir_detects_robots=detect_robots)
    cfg = env.config
    geom = SensorGeometry(cfg)
    rng = np.random.default_rng(8)
    for _ in range(20):
        poses = _random_poses(rng, 12, geom.half_w, geom.half_h, geom.radius)
        rays = np.empty((12, 7, cfg.ir_rays_per_sensor))
        ir = ir_readings(poses, geom, rays_out=rays)
        for i in range(12):
            ch, sh = np.cos(poses[i, 2]), np.sin(poses[i, 2])
            for s in range(7):
                mc = geom.mount_cs[s, 0] * ch - geom.mount_cs[s, 1] * sh
                ms = geom.mount_cs[s, 1] * ch + geom.mount_cs[s, 0] * sh
                ox, oy = poses[i, 0] + geom.radius * mc, poses[i, 1] + geom.radius * ms
                vals = []
                for k in range(cfg.ir_rays_per_sensor):
                    dx = geom.ray_cs[s, k, 0] * ch - geom.ray_cs[s, k, 1] * sh
                    dy = geom.ray_cs[s, k, 1] * ch + geom.ray_cs[s, k, 0] * sh
                    others = [j for j in range(12) if j != i and detect_robots]
                    cx, cy = poses[others, 0] - ox, poses[others, 1] - oy
                    rel = np.array([cx, cy, cx * cx + cy * cy]).reshape(3, len(others))  # every other robot
                    d = _ray_hit_rel(ox, oy, dx, dy, geom.half_w, geom.half_h, True, rel, len(others),
                                     geom.radius, geom.range)
                    assert rays[i, s, k] == d
                    vals.append((geom.range - d) / geom.range if d < geom.range else 0.0)
                top = sorted(vals, reverse=True)[: geom.top_k]
                acc = 0.0
                for v in top:
                    acc += v
                assert ir[i, s] == acc / geom.top_k


@pytest.mark.parametrize("routing", ["propagate", "sequential", "exact"])
@pytest.mark.parametrize("mode", ["ir+comm", "ir"])
def test_sense_route_observe_equals_building_blocks(routing, mode):
    n = 15
    env = swarm_relay_v0.parallel_env(n_robots=n, routing=routing, observation_mode=mode)
    cfg, geom = env.config, SensorGeometry(env.config)
    station = np.array([cfg.home_xy, cfg.sink_xy])
    code = {"propagate": 0, "sequential": 1, "exact": 2}[routing]
    rng = np.random.default_rng(11)
    prev_a, prev_b = NetworkState.empty(n), NetworkState.empty(n)
    for step in range(25):
        # a chain from Home towards Sink with jitter, so that routes of every length occur
        t = np.linspace(0, 1, n) + rng.normal(0, 0.03, n)
        poses = np.stack([-1.9 + 3.8 * t + rng.normal(0, 0.05, n), -1.9 + 3.8 * t + rng.normal(0, 0.05, n),
                          rng.uniform(-np.pi, np.pi, n)], axis=1)
        poses[:, :2] = np.clip(poses[:, :2], -1.9, 1.9)
        ir_a = ir_readings(poses, geom)
        net_a = compute_network(poses, cfg.home_xy, cfg.sink_xy, cfg.comm_range_m, cfg.optimal_range_m, routing,
                                previous=prev_a)
        obs_a = np.empty((n, env.layout.size), np.float32)
        obs_a[:, :7] = ir_a
        if env.layout.size > 7:
            fill_comm_features(obs_a, 7, net_a.in_range, net_a.length, net_a.adj, net_a.on_longest,
                               net_a.in_optimal_range)
        ptr, idx, dist = neighbour_lists(net_a.adj, net_a.dist)

        ir_b, rays_b = np.empty((n, 7)), np.empty((n, 7, cfg.ir_rays_per_sensor))
        net_b = NetworkState.empty(n)
        contacts = rng.random((2, n)) < 0.2
        flags = np.empty((6, n), np.bool_)
        ibuf, dbuf = np.empty(int_buffer_size(n), np.int64), np.empty(n * (n - 1))
        obs_b = np.empty((n, env.layout.size), np.float32)
        connected, closest, n_coll, n_nb, n_ints = sense_route_observe(
            poses, geom.mount_cs, geom.ray_cs, geom.radius, geom.range, geom.top_k, geom.half_w, geom.half_h,
            geom.detect_robots, True, ir_b, rays_b, station, float(cfg.comm_range_m), float(cfg.optimal_range_m),
            code, prev_b.route, prev_b.length, net_b.route, net_b.length, net_b.adj, net_b.dist, net_b.in_range,
            net_b.on_longest, net_b.in_optimal_range, net_b.home_component, contacts, True, flags, ibuf, dbuf,
            obs_b, np.empty(0), np.empty(0), np.empty((0, 0), np.bool_), geom.segs, geom.segs,
        )
        assert ir_b.tobytes() == ir_a.tobytes() and obs_b.tobytes() == obs_a.tobytes()
        assert (bool(connected), float(closest)) == (net_a.connected, net_a.closest_to_sink_m)
        for f in ("adj", "dist", "in_range", "length", "on_longest", "in_optimal_range", "home_component"):
            assert getattr(net_b, f).tobytes() == getattr(net_a, f).tobytes(), f
        for s in range(2):
            for i in range(n):
                ln = net_a.length[s, i]
                assert net_b.route[s, i, :max(ln, 0)].tolist() == net_a.route[s, i, :max(ln, 0)].tolist()
        coll = contacts[0] | contacts[1]
        assert n_coll == int(coll.sum())
        want_flags = np.stack([net_a.in_range[0], net_a.in_range[1], net_a.on_longest[0], net_a.on_longest[1],
                               net_a.in_optimal_range, coll])
        assert np.array_equal(flags, want_flags)
        ints = ibuf[:n_ints].tolist()
        assert n_nb == len(idx) and ints[:n_nb] == idx.tolist()
        assert dbuf[:n_nb].tobytes() == dist.tobytes()
        assert ints[n_ints - 3 * n - 2:n_ints - 2 * n - 1] == ptr.tolist()
        rp = ints[n_ints - 2 * n - 1:]
        for i in range(n):
            assert tuple(ints[rp[2 * i]:rp[2 * i + 1]]) == net_a.home_route(i)
            assert tuple(ints[rp[2 * i + 1]:rp[2 * i + 2]]) == net_a.sink_route(i)
        prev_a, prev_b = net_a, net_b


@pytest.mark.parametrize("wall_contact", ["slide", "reference"])
def test_physics_kernel_equals_python_calls(wall_contact):
    env = swarm_relay_v0.parallel_env(arena="2x5", n_robots=15, wall_contact=wall_contact)
    env.reset(seed=9)
    start = env.poses
    a, b = ArenaPhysics(env.config, start), ArenaPhysics(env.config, start)
    assert a.kernel_args is not None
    b.kernel_args = None  # the Python path: _pre_step, pymunk calls from Python, _post_step
    rng = np.random.default_rng(2)
    for k in range(300):
        wheels = rng.choice([-0.2, 0.2, 0.13], (15, 2)) if k % 50 < 40 else np.full((15, 2), 0.2)
        a.step(wheels)
        b.step(wheels)
        assert a.poses.tobytes() == b.poses.tobytes()
        assert a.contacts.tobytes() == b.contacts.tobytes()
        assert a.distance.tobytes() == b.distance.tobytes()
    assert a.max_wall_penetration == b.max_wall_penetration and a.clamped_total == b.clamped_total


def test_numpy_block_sum_equals_numpy():
    rng = np.random.default_rng(6)
    for n in list(range(1, 129)) * 4:
        a = rng.random(n) * rng.choice([1e-6, 1e-3, 1.0, 1e3], n)
        assert numpy_block_sum(a, n) == a.sum()


@pytest.mark.parametrize("n", [7, 20, 130])
def test_distance_metric_is_numpy_sum(n):
    env = swarm_relay_v0.parallel_env(n_robots=n, terminate_on_connection=False)
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(30):
        env.step({a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})
        assert env.metrics["distance_m"] == float(env._physics.distance.sum())
