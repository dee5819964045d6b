"""Everything python-can and cantools: DBC + user signals (dbc), signal map (signalmap), decoding (decoder), the
output frame (encoder) with E2E Profile 1 (e2e), opening buses (bus), simulated traffic (simtraffic)."""
