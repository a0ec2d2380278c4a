"""The narrow layer between the web routes and `planner/`: importing studies, animation data,
assignment and the participant's writes. Routes never touch `planner/` directly."""
