"""Control: the controller seam (base), plugin discovery (registry), the conformance check
every controller must pass (conformance) and the scripted expert that turns true block poses
into end-effector goals (expert)."""
