"""MapLite planning (thesis 3.3.4-3.3.5): route planner with fast replanning, mission FSM, variational planner."""
