"""Controllers, experiment protocol and CLI for swarm-relay."""
