"""The tbsnav services (perception, grounding, planning, gateway), the router and the command line."""
