"""The paper's experiment protocol for swarm-relay: the ``swarm-relay`` CLI, sweeps, the results store, the report
and the reference's results.

* :mod:`swarm_relay.cli`: the ``swarm-relay`` console script (``run``, ``sweep``, ``report``, ``reproduce``,
  ``train-ppo``, ...).
* :mod:`swarm_relay.sweep`: a sweep spec (controllers x arenas x robot counts x runs), its worker pool and fidelity
  modes; resumable, one atomic record per run.
* :mod:`swarm_relay.results`: the results store (JSON lines keyed by run, versioned by the env and code).
* :mod:`swarm_relay.report`: tables, statistics and plots from results files.
* :mod:`swarm_relay.reference`: the reference simulator's results (docs/task.md §6), shipped as data.
* :mod:`swarm_relay.video`, :mod:`swarm_relay.warmup`: episode videos; compiling kernels once before a sweep.

It builds on the env (:mod:`swarm_relay_env`) and the controllers (:mod:`baselines`), which never import it.
"""
