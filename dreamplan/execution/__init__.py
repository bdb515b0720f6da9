"""Executing plans: one episode of goals through a controller (episode), the report it
produces (report), and the three user-facing jobs, oracle, imagine and instruction (pipeline)."""
