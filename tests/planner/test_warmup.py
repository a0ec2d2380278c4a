"""The numba warm-up (`python -m planner.warmup`, run by `make install`) and the time limit on a
cold cache: a user's first `explicable plan --time-limit 1` must not pay for compilation.

Both cases run in subprocesses: numba's dispatchers keep what a process compiled, so only a
fresh process shows what the warm-up leaves for later calls to compile."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from ipc_benchmarks import REPO, ipc_instance

from planner.warmup import STAMP_NAME

# Runs in a fresh process: the compiled specialisations of every kernel after the warm-up, then
# after a workload of the kinds production runs (larger tasks than the warm-up's, tables that
# grow, every heuristic and model kind); prints the ones the workload added.
_WORKLOAD = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
import numpy as np
from numba.core.registry import CPUDispatcher
from planner import compiled_model, compiled_search, incremental, warmup
from planner.search import blind_kernel, kernels, packed

def compiled():
    return {(m.__name__, name, str(sig)) for m in (kernels, blind_kernel, packed, compiled_search, compiled_model,
                                                    incremental)
            for name, d in vars(m).items() if isinstance(d, CPUDispatcher) for sig in d.signatures}

warmup.run()
before = compiled()

from sklearn.ensemble import RandomForestRegressor
from sklearn.tree import DecisionTreeRegressor
from ipc_benchmarks import ipc_instance
from reconcile_fixtures import grid_tasks
from planner.compiled_model import compile_model
from planner.grounding import ground
from planner.pddl import load_domain, load_problem
from planner.reconcile import ReconcileBudget, SearchInput, expected_plans, reconcile
from planner.search import all_optimal_plans, optimal_plan

inst = ipc_instance("gripper/prob03")
domain = load_domain(inst.domain)
task = ground(domain, load_problem(inst.problem, domain))
for h in ("lmcut", "hmax", "blind"):
    optimal_plan(task, heuristic=h, time_limit=30.0)
all_optimal_plans(task, limit=5, time_limit=30.0)
robot, human = grid_tasks(4, 3, beacon_goal=True)
plans, complete = expected_plans(human)
rng = np.random.default_rng(1)
X = rng.random((200, 3)); y = -X.sum(axis=1) + 0.1 * rng.random(200)
for est in (RandomForestRegressor(n_estimators=20, random_state=0).fit(X, y), DecisionTreeRegressor().fit(X, y)):
    inp = SearchInput(robot, human, compile_model(est), plans, expected_complete=complete)
    reconcile(inp, max_cost=12, budget=ReconcileBudget(max_nodes=200_000, time_limit=60.0))
print(json.dumps(sorted(map(list, compiled() - before))))
"""


def test_after_the_warm_up_a_production_workload_compiles_nothing_more() -> None:
    """Every kernel specialisation that real searches need is one the warm-up compiled (and so
    cached): a specialisation it missed would be compiled inside a user's time limit."""
    tests = Path(__file__).resolve().parent
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tests), str(tests.parent)])}
    r = subprocess.run([sys.executable, "-c", _WORKLOAD, str(REPO)], capture_output=True, text=True, cwd=REPO,
                       env=env, timeout=600, check=False)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1]) == []


def test_the_time_limit_holds_when_the_kernels_are_not_compiled_yet(tmp_path: Path) -> None:
    """A fresh numba cache (as after a plain `pip install`, without `make install`'s warm-up):
    compiling LM-cut takes seconds, the backstop still ends the command at its time limit, with
    exit 3 naming --time-limit (or a plan, on a machine fast enough to compile within it)."""
    inst = ipc_instance("blocks/probBLOCKS-6-0")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    code = "from app.cli import main; main()"
    r = subprocess.run([sys.executable, "-c", code, "plan", str(inst.domain), str(inst.problem),
                        "--time-limit", "1", "--json"], capture_output=True, text=True, cwd=REPO, env=env,
                       timeout=120, check=False)
    assert r.returncode in (0, 3), r.stderr
    out = json.loads(r.stdout)
    if r.returncode == 3:
        assert (out["status"], out["stopped_by"], out["plan"]) == ("timeout", "--time-limit", None)
    # The limit plus the backstop's 0.2 s grace, and slack for a loaded machine (the signal is
    # handled between two steps of numba's compiler, some of which are long calls into LLVM).
    # Without the backstop this took 4.6 s on an idle machine, some 20 s on a loaded one.
    assert out["seconds"] < 3.0, out
    assert "Traceback" not in r.stderr


# In a fresh process on the given cache: flush stale caches if asked, call one cached kernel,
# print numba's cache hits and misses for it.
_CALL = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
from planner import warmup
from planner.search import kernels
flushed = warmup.flush_stale_caches() if sys.argv[2] == "flush" else None
kernels._now()
print(json.dumps({"flushed": flushed, "hits": sum(kernels._now.stats.cache_hits.values()),
                  "misses": sum(kernels._now.stats.cache_misses.values())}))
"""


def test_a_changed_kernel_module_empties_the_caches_that_could_hold_its_old_code(tmp_path: Path) -> None:
    """numba keys a cache entry on its own file only, and compiled_search inlines other modules'
    functions: when any kernel module's source hash differs from the one the last warm-up left,
    every kernel's cached code is dropped and compiled again; when none changed, nothing is."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}

    def call(mode: str) -> dict[str, int]:
        r = subprocess.run([sys.executable, "-c", _CALL, str(REPO), mode], capture_output=True, text=True, cwd=REPO,
                           env=env, timeout=300, check=False)
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]

    first = call("flush")
    assert first["flushed"] > 0 and first["misses"] == 1  # no stamp yet: flushed, then compiled
    assert call("flush") == {"flushed": 0, "hits": 1, "misses": 0}  # nothing changed: the cache serves
    stamps = list((tmp_path / "numba").rglob(STAMP_NAME))
    assert stamps
    for stamp in stamps:  # as after an edit of, say, compiled_states.py
        stamp.write_text("0" * 64 + "\n", encoding="utf-8")
    assert call("none") == {"flushed": None, "hits": 1, "misses": 0}  # numba alone keeps the old code
    again = call("flush")
    assert again["flushed"] == first["flushed"] and again["hits"] == 0 and again["misses"] == 1
