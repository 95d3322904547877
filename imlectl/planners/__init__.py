"""Planners behind one protocol: `plan(ctx, generator=None) -> Plan`."""
