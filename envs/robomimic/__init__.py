"""robomimic's Lift / Can / Square on MJX: a Panda under robosuite's OSC_POSE, robomimic observation keys."""
