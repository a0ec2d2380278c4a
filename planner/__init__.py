"""The explicable-planning method as a pure library: no web, no database.

Stages as modules, each with a verb for its entry point: `pddl` (parse), `grounding` (ground),
`validate`, `search`, `distances`, `learning`, `reconcile`, `study`.
"""
