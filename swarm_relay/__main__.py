"""``python -m swarm_relay``: the ``swarm-relay`` CLI."""

from swarm_relay.cli import main

raise SystemExit(main())
