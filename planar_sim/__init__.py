"""planar_sim: planar terramechanic simulator and closed-loop host for qprover."""
