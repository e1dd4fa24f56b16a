"""MapLite planning (thesis 3.3.4-3.3.5): road graph (A*), fast replanning (Algorithm 1), mission FSM,
variational planner."""
