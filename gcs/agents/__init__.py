"""Distributed agents: each robot's controller in its own process, talking over Zenoh.

`core` runs one robot's row of the team's controllers from what it heard; `keys` names the
Zenoh key space of a run; `agent` is the `gcs agent` process; `station` the planner, observer
and logbook side of `gcs run --distributed`. The wire is documented in
docs/protocols/agents.md.
"""
