"""The distributed agents' wire: Zenoh key expressions and payloads (docs/protocols/agents.md)."""
