"""Executing plans: a run's options and hooks (options), one episode of goals through a
controller (episode), calling the controller as untrusted code with a time limit
(untrusted), closed-loop recovery (recovery) and tasks of several placements
(sequence), the report it produces (report), filming (filming), and the jobs a user
runs: oracle, imagine and instruction (pipeline) and the collection of demonstrations
(collect)."""
