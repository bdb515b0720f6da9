"""Executing plans: one episode of goals through a controller (episode), calling the
controller as untrusted code with a time limit (untrusted), the report it produces
(report), and the three user-facing jobs, oracle, imagine and instruction (pipeline)."""
