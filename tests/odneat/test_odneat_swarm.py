"""OdneatSwarm: bit-identical to driving the learners one by one; determinism; invariants over long runs; the
read-only arrays, the per-robot views, copies and errors."""

from __future__ import annotations

import copy
import pickle
from typing import Any

import numpy as np
import pytest

import odneat
from odneat import GenomeMessage, OdneatConfig, OdneatLearner, OdneatSwarm, spawn_generators
from odneat.innovation import MAX_ROBOT_ID, max_initial_id, robot_of

CFG = OdneatConfig(
    maturation_cycles=25, broadcast_period=3, pop_max=6, p_add_node=0.3, p_add_link=0.3, p_crossover=0.5
)
N, I, O = 6, 3, 2


def task(steps: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r = np.random.default_rng(seed)
    x = r.random((steps, N, I))
    u = r.random((steps, N))
    values = np.where(u < 0.05, 1.0, np.where(u > 0.97, 0.0, -0.004))
    return x, values, (u >= 0.05) & (u <= 0.97)


def all_to_all(sent: list[GenomeMessage | None]) -> list[list[GenomeMessage]]:
    msgs = [m for m in sent if m is not None]
    return [[m for m in msgs if m.sender_id != i] for i in range(N)]


def observable(m: GenomeMessage | None) -> object:
    return None if m is None else (m.sender_id, m.genome, m.fitness, m.updates_count, m.energy, m.sent_cycle)


def learners_of(swarm: OdneatSwarm) -> list[OdneatLearner]:
    return [OdneatLearner.view(swarm, r) for r in range(swarm.n_robots)]


def run_swarm(cfg: OdneatConfig, seed: int, steps: int) -> tuple[OdneatSwarm, list[Any]]:
    x, values, is_delta = task(steps, 1)
    swarm = OdneatSwarm(N, I, O, cfg, seed=seed)
    trace: list[Any] = []
    inboxes = None
    for t in range(steps):
        out = swarm.act_all(x[t])
        sent = swarm.end_step_all(values[t], inboxes, is_delta=is_delta[t])
        inboxes = all_to_all(sent)
        trace.append((out, [observable(m) for m in sent]))
    return swarm, trace


def test_swarm_is_bit_identical_to_the_learners_one_by_one() -> None:
    steps = 500
    x, values, is_delta = task(steps, 1)
    swarm, trace = run_swarm(CFG, 7, steps)
    learners = [OdneatLearner(i, I, O, CFG, g) for i, g in enumerate(spawn_generators(N, 7))]
    inboxes: list[list[GenomeMessage]] = [[] for _ in range(N)]
    for t in range(steps):
        out = np.array([le.act(x[t, i]) for i, le in enumerate(learners)])
        sent = []
        for i, le in enumerate(learners):
            if is_delta[t, i]:
                le.update_energy(delta=values[t, i])
            else:
                le.update_energy(energy=values[t, i])
            sent.append(le.end_step(inboxes[i]))
        inboxes = all_to_all(sent)
        assert np.array_equal(out, trace[t][0]), t
        assert [observable(m) for m in sent] == trace[t][1], t
    assert swarm.stats() == [le.stats for le in learners]
    for a, b in zip(learners_of(swarm), learners):
        assert [(r.genome, r.fitness, r.updates_count, r.energy) for r in a.population] == [
            (r.genome, r.fitness, r.updates_count, r.energy) for r in b.population
        ]
    totals = {
        k: sum(s[k] for s in swarm.stats())
        for k in (
            "replacements",
            "genomes_accepted",
            "genomes_known",
            "genomes_rejected_tabu",
            "hidden_nodes",
        )
    }
    assert all(v > 0 for v in totals.values()), totals  # every event kind happened


def test_same_seed_same_run_different_seed_differs() -> None:
    _, a = run_swarm(CFG, 3, 300)
    _, b = run_swarm(CFG, 3, 300)
    _, c = run_swarm(CFG, 4, 300)
    same = all(np.array_equal(p[0], q[0]) and p[1] == q[1] for p, q in zip(a, b))
    differ = any(not np.array_equal(p[0], q[0]) for p, q in zip(a, c))
    assert same and differ


def test_active_genome_is_never_evicted_and_ids_stay_robot_local() -> None:
    cfg = OdneatConfig(
        maturation_cycles=10,
        broadcast_period=1,
        pop_max=3,
        p_add_node=0.5,
        p_add_link=0.5,
        jbot_eviction_order=True,
    )
    x, values, is_delta = task(400, 2)
    swarm = OdneatSwarm(N, I, O, cfg, seed=11)
    inboxes = None
    for t in range(400):
        swarm.act_all(x[t])
        inboxes = all_to_all(swarm.end_step_all(values[t], inboxes, is_delta=is_delta[t]))
        for le in learners_of(swarm):
            assert le.active_genome.genome_id in le.population
            assert len(le.population) <= 3
    ids = set()
    for le in learners_of(swarm):
        for rec in le.population:
            ids |= set(rec.genome.hidden_ids)
            ids |= {lk.innovation for lk in rec.genome.links if lk.innovation > max_initial_id(I, O)}
    assert ids and all(i > MAX_ROBOT_ID and robot_of(i) in range(N) for i in ids)


def test_act_all_and_end_step_all_validate_their_inputs() -> None:
    swarm = OdneatSwarm(N, I, O, OdneatConfig(), seed=0)
    assert swarm.act_all(np.zeros((N, I))).shape == (N, O)
    with pytest.raises(ValueError, match=r"inputs must have shape \(6, 3\)"):
        swarm.act_all(np.zeros((N, I + 1)))
    with pytest.raises(ValueError, match="one entry per robot"):
        swarm.end_step_all(None, [[]])
    with pytest.raises(ValueError, match="NaN"):
        swarm.end_step_all(np.full(N, np.nan))
    with pytest.raises(TypeError, match="seed must be"):
        OdneatSwarm(N, I, O, OdneatConfig(), seed=None)  # type: ignore[arg-type]


def test_energy_set_add_and_mixed() -> None:
    swarm = OdneatSwarm(3, I, O, OdneatConfig(), seed=0)
    swarm.update_energies([1.0, 2.0, 3.0])
    swarm.update_energies([0.5, 0.5, -10.0], is_delta=True)
    np.testing.assert_array_equal(swarm.energies, [1.5, 2.5, 1e-5])
    swarm.update_energies([7.0, 0.5, 0.5], is_delta=[False, True, True])
    np.testing.assert_array_equal(swarm.energies, [7.0, 3.0, 0.50001])
    assert [le.energy for le in learners_of(swarm)] == swarm.energies.tolist()


def test_learner_act_inside_a_swarm_steps_its_own_row() -> None:
    a = OdneatSwarm(2, I, O, OdneatConfig(), seed=5)
    b = OdneatSwarm(2, I, O, OdneatConfig(), seed=5)
    x = np.random.default_rng(0).random((2, I))
    together = a.act_all(x)
    alone = np.array([le.act(x[i]) for i, le in enumerate(learners_of(b))])
    assert np.array_equal(together, alone)


def test_a_pickled_swarm_carries_on_identically() -> None:
    x, values, is_delta = task(200, 3)
    swarm = OdneatSwarm(N, I, O, CFG, seed=2)
    inboxes = None
    for t in range(100):
        swarm.act_all(x[t])
        inboxes = all_to_all(swarm.end_step_all(values[t], inboxes, is_delta=is_delta[t]))
    twin = pickle.loads(pickle.dumps(swarm))
    twin_inboxes = inboxes
    for t in range(100, 200):
        a = swarm.act_all(x[t])
        b = twin.act_all(x[t])
        assert np.array_equal(a, b)
        sa = swarm.end_step_all(values[t], inboxes, is_delta=is_delta[t])
        sb = twin.end_step_all(values[t], twin_inboxes, is_delta=is_delta[t])
        assert [observable(m) for m in sa] == [observable(m) for m in sb]
        inboxes, twin_inboxes = all_to_all(sa), all_to_all(sb)
    assert swarm.stats() == twin.stats()
    assert [le.energy for le in learners_of(twin)] == twin.energies.tolist()


BIG = OdneatConfig(maturation_cycles=40, pop_max=8, tabu_capacity=4, tabu_expiry=15, p_add_node=0.5,
                   p_add_link=0.9, compat_threshold=1.0, add_node_style="neat")


def run_for(swarm: OdneatSwarm, steps: int, seed: int) -> None:
    x, values, is_delta = task(steps, seed)
    inboxes = None
    for t in range(steps):
        swarm.act_all(x[t])
        inboxes = all_to_all(swarm.end_step_all(values[t], inboxes, is_delta=is_delta[t]))


def test_link_room_grows_with_the_genomes() -> None:
    swarm = OdneatSwarm(N, I, O, BIG, seed=1)
    start = swarm.arrays.n_links
    run_for(swarm, 1500, 2)
    longest = max(g.link_matrix().shape[0] for r in range(N) for g in swarm.population_genomes(r))
    a = swarm.arrays
    assert longest > start and a.n_links >= longest and a.tb_links.shape[2] == a.plinks.shape[2]


def test_copies_carry_on_identically() -> None:
    swarm = OdneatSwarm(N, I, O, CFG, seed=4)
    run_for(swarm, 150, 5)
    twins = [pickle.loads(pickle.dumps(swarm)), copy.deepcopy(swarm)]
    x, values, is_delta = task(100, 6)
    runs = []
    for s in (swarm, *twins):
        inboxes = None
        trace = []
        for t in range(100):
            out = s.act_all(x[t])
            sent = s.end_step_all(values[t], inboxes, is_delta=is_delta[t])
            inboxes = all_to_all(sent)
            trace.append((out.tobytes(), [observable(m) for m in sent]))
        runs.append((trace, s.stats()))
    assert runs[0] == runs[1] == runs[2]


def test_the_arrays_are_read_only_views_of_the_live_state() -> None:
    swarm = OdneatSwarm(N, I, O, CFG, seed=0)
    a = swarm.arrays
    for name in ("pid", "sp_mem", "plinks", "act", "energy", "ctr"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(a, name)[...] = 10**9
    swarm.update_energies(np.full(N, 0.5))
    assert a.energy.tolist() == [0.5] * N  # live
    assert (a.n_pop == 1).all() and (a.act >= 0).all() and (a.pid[np.arange(N), a.act] >= 0).all()


def test_a_learner_view_is_its_row_and_steps_that_robot_alone() -> None:
    together = OdneatSwarm(N, I, O, CFG, seed=9)
    apart = OdneatSwarm(N, I, O, CFG, seed=9)
    x, values, is_delta = task(120, 4)
    views = learners_of(apart)
    inboxes: list[list[GenomeMessage]] | None = None
    for t in range(120):
        out = together.act_all(x[t])
        sent_a = together.end_step_all(values[t], inboxes, is_delta=is_delta[t])
        outs, sent_b = [], []
        for i, le in enumerate(views):  # robot by robot: each end_step leaves the other rows alone
            outs.append(le.act(x[t, i]))
            if is_delta[t, i]:
                le.update_energy(delta=values[t, i])
            else:
                le.update_energy(energy=values[t, i])
            before = apart.ages.copy()
            sent_b.append(le.end_step(None if inboxes is None else inboxes[i]))
            changed = np.flatnonzero(apart.ages != before)
            assert changed.tolist() in ([i], [])  # [] only when robot i was just replaced (age back to 0)
        assert np.array_equal(out, np.array(outs))
        assert [observable(m) for m in sent_a] == [observable(m) for m in sent_b]
        inboxes = all_to_all(sent_a)
    assert together.stats() == apart.stats() == [le.stats for le in views]
    assert views[2].swarm is apart and views[2].row == 2 and views[2].robot_id == 2
    assert [m.genome_id for m in views[3].population] == [g.genome_id for g in apart.population_genomes(3)]
    assert len(apart.tabu_list(3)) == len(views[3].tabu)


def test_errors() -> None:
    with pytest.raises(TypeError, match="config must be an OdneatConfig"):
        OdneatSwarm(N, I, O, {"pop_max": 3}, 0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="robot_ids must be"):
        OdneatSwarm(2, I, O, OdneatConfig(), 0, robot_ids=[1, 1])
    with pytest.raises(TypeError, match="rng must be a numpy.random.Generator"):
        OdneatSwarm.from_generators([np.random.default_rng(0), 3], I, O, OdneatConfig())  # type: ignore[list-item]
    swarm = OdneatSwarm(N, I, O, OdneatConfig(), 0)
    with pytest.raises(TypeError, match="must be GenomeMessage"):
        swarm.end_step_all(None, [["not a genome"]] + [[] for _ in range(N - 1)])
    with pytest.raises(ValueError, match=r"received must be a bool array of shape \(0, 6\)"):
        swarm.end_step_packed(None, [], np.zeros((1, N), dtype=bool))
    with pytest.raises(TypeError, match="messages must be GenomeMessage, got str"):
        swarm.end_step_packed(None, ["x"], np.zeros((1, N), dtype=bool))  # type: ignore[list-item]
    e, d, x, out = np.zeros(N), np.zeros(N, dtype=bool), np.zeros((N, I)), np.zeros((N, O))
    for bad in ((e[:-1], d, x, out), (e, d.astype(np.int8), x, out), (e, d, x[:, :-1], out),
                (e, d, x, np.asfortranarray(np.zeros((N, O + 1)))), (e, d, x.tolist(), out)):
        with pytest.raises(ValueError, match="quiet_step: .* must be a C-contiguous"):
            swarm.quiet_step(*bad)  # type: ignore[arg-type]
    with pytest.raises(IndexError, match=r"robot must be a row index in \[0, 6\)"):
        swarm.population(N)
    with pytest.raises(IndexError, match="row index"):
        OdneatLearner.view(swarm, -1)


def test_the_removed_second_implementation_names_say_what_replaced_them() -> None:
    for name, match in (("CompiledSwarm", "merged into odneat.OdneatSwarm"), ("make_swarm", "no backend to choose"),
                        ("BACKENDS", "one implementation")):
        with pytest.raises(AttributeError, match=match):
            getattr(odneat, name)


def test_quiet_cycle_checks_its_arrays() -> None:
    """``odneat.kernels.quiet_cycle`` called directly (as a fused caller does): arrays too small for the robots or
    the networks, or an index past an array's end, raise ValueError before anything is written."""
    from odneat.kernels import quiet_cycle

    def ro(a: np.ndarray) -> np.ndarray:  # a copy as the swarm hands it (same writability: one compiled version)
        b = np.array(a)
        b.flags.writeable = a.flags.writeable
        return b

    e, d, x = np.full(N, 0.5), np.ones(N, dtype=bool), np.full((N, I), 0.25)
    a, b = OdneatSwarm(N, I, O, OdneatConfig(), 3), OdneatSwarm(N, I, O, OdneatConfig(), 3)
    want = np.zeros((N, O))
    assert a.quiet_step(np.zeros(N), d, x, want) == 0
    args = list(b.quiet_args())
    age = args[2].copy()
    out = np.zeros((N, O))
    assert quiet_cycle(np.zeros(N), d, *args[:12], x, out, *args[12:]) == 0
    assert out.tobytes() == want.tobytes() and (args[2] == age + 1).all()
    state = [ro(v) if isinstance(v, np.ndarray) else v for v in args]  # the swarm's arrays are not touched below
    k_act, k_pfit, k_bact, k_order, k_ptr, k_src, k_neval = 5, 6, 12, 13, 15, 16, 18
    ptr, n_eval = args[k_ptr], args[k_neval]
    e_edge = next(j for j in range(n_eval[0]) if ptr[0, j] < ptr[0, j + 1])  # a node with an input link

    def bad(match: str, values: np.ndarray = e, out: np.ndarray = out, **change: Any) -> None:
        s = list(state)
        for k, (idx, v) in change.items():
            arr = np.array(s[int(k[1:])])
            arr[idx] = v
            arr.flags.writeable = s[int(k[1:])].flags.writeable
            s[int(k[1:])] = arr
        before = [v.copy() for v in s if isinstance(v, np.ndarray)]
        with pytest.raises(ValueError, match="quiet_cycle: " + match):
            quiet_cycle(values, d, *s[:12], x, out, *s[12:])
        assert all((v == w).all() for v, w in zip([v for v in s if isinstance(v, np.ndarray)], before, strict=True))

    bad("values, is_delta", values=e[:-1])
    bad("every act", **{f"a{k_act}": (2, state[k_pfit].shape[1])})
    bad("every act", **{f"a{k_act}": (0, -1)})
    bad("out and the bank's arrays", out=np.zeros((N - 1, O)))
    bad("every n_eval", **{f"a{k_neval}": (1, state[k_order].shape[1] + 1)})
    bad("every n_eval", **{f"a{k_neval}": (1, -1)})
    bad("the pointers", **{f"a{k_ptr}": ((0, 1), state[k_src].shape[1] + 1)})
    bad("every order", **{f"a{k_order}": ((0, 0), state[k_bact].shape[1])})
    bad("every src", **{f"a{k_src}": ((0, ptr[0, e_edge]), state[k_bact].shape[1])})
    bad("every src", **{f"a{k_src}": ((0, ptr[0, e_edge]), -1)})
