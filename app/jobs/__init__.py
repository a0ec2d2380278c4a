"""Long work as tracked jobs: the same job code for every backend.

- `registry`: the job kinds (what a job of a kind splits into, runs per task, and concludes).
- `context`: what a running task sees: progress, log, cancellation.
- `runner`: claims a task, runs it with a watcher thread (heartbeat, progress, cancel), stores
  the outcome and concludes the job when its last task ends; also the foreground run of the CLI.
- `recovery`: marks the tasks of dead processes failed, with the reason.
- `sqlite_worker`: the worker process `explicable serve` starts on SQLite.
- `queue`: the procrastinate app (PostgreSQL), its one task and `explicable worker`.
"""
