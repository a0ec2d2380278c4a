"""Explicable's web platform and command line; talks to `planner/` through `app.services`."""
