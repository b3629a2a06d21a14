"""Scenario texts shared by the CLI tests."""

# A short J2-J6-only mission keeps the CLI tests fast (the physics is in test_simulation.py):
# 3 days are enough for the planner (about 40 m/s of dv in 3 days would not be; a 0.05 deg RAAN
# and 10 deg phase gap are).
SHORT_J2J6_MISSION = """
[window]
days = 3.0
[target]
raan_deg = 30.02
u_deg = 10.0
altitude_km = 747.5
i_deg = 98.381
[environment]
drag = "none"
srp = false
third_body = false
"""
