"""The real-time planner as a service: `imlectl serve` (server.py), its messages (protocol.py), one robot's
planning state (session.py), the replay load generator (replay.py) and the live view in Foxglove (live.py)."""
