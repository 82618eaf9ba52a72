"""The pick cycle: the state machine a task planner runs and the rules a referee judges by."""
