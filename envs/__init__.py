"""MJX tasks. Each task: reset(key) -> State, step(State, action) -> State."""
