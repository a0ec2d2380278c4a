"""The Prolific launch: N participants walking the whole study over loopback, plain form posts.

    python bench/load.py --db sqlite                      # 200 arriving at once, no pause
    python bench/load.py --db postgresql --participants 500 --spread 60
    python bench/load.py --db sqlite --spread 10 --think 1-3
    python bench/load.py --db sqlite --kill-at 20          # SIGKILL the server 20 s in, restart it

It makes a fresh database (a SQLite file, or its own PostgreSQL database on 127.0.0.1:5432,
dropped afterwards), imports a copy of studies/car whose `participants_per_plan` gives exactly
enough places for N participants, starts `explicable serve` on a free loopback port and sends
every participant through consent, instructions, each plan (every step shown, every action
labelled, submit), the questionnaire and the completion page, each with its own cookies, the
way a browser without JavaScript would (plus the JSON "shown"/label posts plan.js makes).
A request answered 503 is counted and retried after its Retry-After, as a person would.

Then the same number of clients hit /healthz at once (the baseline: the cheapest request the
server answers, at the same concurrency, same process, same machine), and two probes measure
/healthz throughout the flow: one on the client's event loop, one from a process of its own (the
first also waits for the client's busy loop). It prints requests per second, p50/p95/p99 of the study link, the
label POST and the plan submit against /healthz, the errors by status, and checks the database:
exactly the acknowledged labels, submits and answers are stored, no plan has more than k
participants, nobody has a plan twice. Exit status 1 if a check fails.
"""

from __future__ import annotations

import argparse
import asyncio
import multiprocessing
import multiprocessing.synchronize
import os
import random
import re
import shutil
import signal
import socket
import ssl
import subprocess
import sys
import tempfile
import time
import uuid
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import httpx2

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
PG_ADMIN = "host=127.0.0.1 port=5432 user=postgres dbname=test"
CSRF = re.compile(r'name="csrf" value="([^"]+)"')
PLAN_KEY = re.compile(r'name="plan" value="([^"]+)"')
STEP = re.compile(r'class="step[ "]')
QUESTION = re.compile(r'name="(q-[^"]+)" value="([^"]+)"')
# One TLS context for every client: httpx builds (and loads the CA bundle into) a new one per
# client otherwise, about 30 ms of the client's CPU each, so 200 arrivals "at once" cost the
# client 6 s before its first request and every latency measured meanwhile included that wait.
TLS = ssl.create_default_context()


# --- measurements --------------------------------------------------------------------------------


@dataclass
class Stats:
    """Latencies per request kind, statuses, and what the server acknowledged."""

    latencies: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    statuses: Counter[str] = field(default_factory=Counter)
    labels: dict[tuple[str, str, int], int] = field(default_factory=dict)  # (pid, plan key, step) -> value
    submits: set[tuple[str, str]] = field(default_factory=set)
    answers: dict[str, dict[str, str]] = field(default_factory=dict)
    finished: int = 0
    no_places: int = 0
    requests: int = 0

    def note(self, kind: str, seconds: float, status: int | str) -> None:
        self.latencies[kind].append(seconds)
        self.requests += 1
        if status not in (200, 303):
            self.statuses[f"{kind} {status}"] += 1


def percentile(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


# --- one participant -----------------------------------------------------------------------------


class Participant:
    def __init__(self, base: str, slug: str, pid: str, stats: Stats, think: tuple[float, float]) -> None:
        self.client = httpx2.AsyncClient(base_url=base, timeout=120, follow_redirects=False, verify=TLS,
                                        limits=httpx2.Limits(max_connections=1))
        self.slug, self.pid, self.stats, self.think = slug, pid, stats, think
        # The cookies, kept here as a browser keeps them (every request of the flow is under the
        # participant cookie's path /s/<slug>): httpx's own jar (http.cookiejar) matched domain
        # and path per request at ~0.1 ms of the client's CPU, which the healthz clients,
        # without cookies, never pay.
        self.cookies: dict[str, str] = {}

    async def pause(self) -> None:
        if self.think[1] > 0:
            await asyncio.sleep(random.uniform(*self.think))

    async def send(self, kind: str, method: str, url: str, **kwargs: object) -> httpx2.Response:
        """One request, retried on 503 (after Retry-After) and while the server is down."""
        extra = dict(kwargs.pop("headers", None) or {})  # type: ignore[call-overload]
        for _ in range(600):
            headers = dict(extra)
            if self.cookies:
                headers["Cookie"] = "; ".join(f"{name}={value}" for name, value in self.cookies.items())
            started = time.perf_counter()
            try:
                response = await self.client.request(method, url, headers=headers, **kwargs)  # type: ignore[arg-type]
            except httpx2.TransportError as error:
                self.stats.note(kind, time.perf_counter() - started, type(error).__name__)
                await asyncio.sleep(0.5)
                continue
            self.stats.note(kind, time.perf_counter() - started, response.status_code)
            self.keep_cookies(response)
            if response.status_code == 503:
                await asyncio.sleep(float(response.headers.get("retry-after", "1")))
                continue
            return response
        raise RuntimeError(f"{self.pid}: {kind} never succeeded")

    def keep_cookies(self, response: httpx2.Response) -> None:
        """Take the response's Set-Cookie headers into `cookies` (and out of httpx's jar)."""
        set_cookies = response.headers.get_list("set-cookie")
        if not set_cookies:
            return
        for header in set_cookies:
            pair, _, attributes = header.partition(";")
            name, _, value = pair.strip().partition("=")
            if "max-age=0" in attributes.lower().replace(" ", ""):
                self.cookies.pop(name, None)
            else:
                self.cookies[name] = value.strip('"')
        self.client.cookies.clear()

    async def get_page(self, kind: str, url: str) -> httpx2.Response:
        response = await self.send(kind, "GET", url)
        while response.status_code == 303:
            response = await self.send("page", "GET", response.headers["location"])
        if response.status_code != 200:
            raise RuntimeError(f"{self.pid}: GET {url} -> {response.status_code} {response.text[:200]}")
        return response

    async def post(self, kind: str, url: str, data: dict[str, str], *, json: bool = False) -> httpx2.Response:
        headers = {"Accept": "application/json"} if json else {}
        response = await self.send(kind, "POST", url, data=data, headers=headers)
        if response.status_code not in (200, 303):
            raise RuntimeError(f"{self.pid}: POST {url} -> {response.status_code} {response.text[:200]}")
        return response

    async def walk(self) -> None:
        try:
            await self._walk()
        finally:
            await self.client.aclose()

    async def _walk(self) -> None:
        params = f"PROLIFIC_PID={self.pid}&STUDY_ID=load&SESSION_ID=s-{self.pid}"
        consent = await self.get_page("link", f"/s/{self.slug}?{params}")
        await self.pause()
        r = await self.post("consent", f"/s/{self.slug}/consent", {
            "csrf": CSRF.search(consent.text).group(1), "decision": "consent",  # type: ignore[union-attr]
            "PROLIFIC_PID": self.pid, "STUDY_ID": "load", "SESSION_ID": f"s-{self.pid}"})
        instructions = await self.get_page("page", r.headers["location"])
        await self.pause()
        r = await self.post("start", f"/s/{self.slug}/start", {"csrf": CSRF.search(instructions.text).group(1)})  # type: ignore[union-attr]
        page = await self.get_page("page", r.headers["location"])
        while "/plans/" in str(page.url):
            page = await self.label_plan(page)
        if str(page.url).endswith("/full"):
            self.stats.no_places += 1
            return
        if str(page.url).endswith("/questionnaire"):
            answers: dict[str, str] = {}
            for name, value in QUESTION.findall(page.text):
                answers.setdefault(name, value)
            await self.pause()
            r = await self.post("questionnaire", f"/s/{self.slug}/questionnaire",
                                {"csrf": CSRF.search(page.text).group(1), **answers})  # type: ignore[union-attr]
            self.stats.answers[self.pid] = {k.removeprefix("q-"): v for k, v in answers.items()}
            page = await self.get_page("page", r.headers["location"])
        if "completion code" in page.text:
            self.stats.finished += 1

    async def label_plan(self, page: httpx2.Response) -> httpx2.Response:
        url = page.url.path
        token = CSRF.search(page.text).group(1)  # type: ignore[union-attr]
        key = PLAN_KEY.search(page.text).group(1)  # type: ignore[union-attr]
        steps = len(STEP.findall(page.text))
        labels: dict[str, str] = {}
        for step in range(1, steps + 1):
            await self.pause()
            await self.post("shown", f"{url}/shown", {"csrf": token, "plan": key, "step": str(step)}, json=True)
            value = random.choice("01")
            await self.pause()
            r = await self.post("label", f"{url}/labels", {"csrf": token, "plan": key, "step": str(step),
                                                           "value": value}, json=True)
            if r.json().get("saved"):
                self.stats.labels[(self.pid, key, step)] = int(value)
            labels[f"label-{step}"] = value
        await self.pause()
        r = await self.post("submit", url, {"csrf": token, "plan": key, **labels})
        self.stats.submits.add((self.pid, key))
        return await self.get_page("page", r.headers["location"])


# --- the server ------------------------------------------------------------------------------------


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def cli(env: dict[str, str], *args: str) -> None:
    result = subprocess.run([str(BIN / "explicable"), *args], env=env, cwd=REPO, capture_output=True, text=True)
    if result.returncode != 0:
        raise SystemExit(f"explicable {' '.join(args)} failed: {result.stderr}")


def load_study(folder: Path, participants: int) -> tuple[Path, int, int]:
    """studies/car with just enough places for `participants`: (package, k, train plans)."""
    package = folder / "car"
    shutil.copytree(REPO / "studies" / "car", package)
    train = {p.stem for p in (package / "problems" / "train").glob("*.pddl")}
    plans = sum(1 for p in (package / "plans").glob("*.plan") if p.name.split(".", 1)[0] in train)
    toml = package / "study.toml"
    n = int(re.search(r"plans_per_participant = (\d+)", toml.read_text()).group(1))  # type: ignore[union-attr]
    k = -(-participants * n // plans)
    toml.write_text(re.sub(r"participants_per_plan = \d+", f"participants_per_plan = {k}", toml.read_text()))
    return package, k, plans


class Server:
    def __init__(self, env: dict[str, str], port: int, workers: int, log: Path) -> None:
        self.env, self.port, self.workers, self.log = env, port, workers, log
        self.process: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        with open(self.log, "ab") as log:
            self.process = subprocess.Popen(
                [str(BIN / "explicable"), "serve", "--port", str(self.port), "--workers", str(self.workers),
                 "--no-access-log"], env=self.env, cwd=REPO, stdout=log, stderr=subprocess.STDOUT,
                start_new_session=True)
        SERVER_PID[:] = [self.process.pid]
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx2.get(f"http://127.0.0.1:{self.port}/healthz", timeout=2).status_code == 200:
                    return
            except httpx2.HTTPError:
                pass
            time.sleep(0.2)
        raise SystemExit(f"server did not start: {self.log.read_text()[-2000:]}")

    def kill(self) -> None:
        """SIGKILL the whole server (every worker): no shutdown, no flush."""
        if self.process is not None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait()

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGTERM)
            try:
                self.process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.kill()


def cpu_seconds() -> dict[str, float]:
    """CPU time used so far by the server (its process group: every worker), by PostgreSQL's
    processes, and by this client: where a run's time goes on a machine they share."""
    tick = os.sysconf("SC_CLK_TCK")
    totals = {"server": 0.0, "postgres": 0.0}
    group = os.getpgid(SERVER_PID[0]) if SERVER_PID else None
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            raw = (entry / "stat").read_text()
        except OSError:
            continue
        name = raw[raw.index("(") + 1:raw.rindex(")")]
        fields = raw[raw.rindex(")") + 2:].split()
        used = (int(fields[11]) + int(fields[12])) / tick  # utime, stime
        if group is not None and int(fields[2]) == group:
            totals["server"] += used
        elif name.startswith("postgres"):
            totals["postgres"] += used
    totals["client"] = time.process_time()
    return totals


SERVER_PID: list[int] = []


def cpu_line(what: str, before: dict[str, float], after: dict[str, float], requests: int) -> str:
    per = {key: (after[key] - before[key]) * 1000 / max(1, requests) for key in after}
    return (f"  CPU per request, {what}: server {per['server']:.2f} ms, client {per['client']:.2f} ms, "
            f"postgres {per['postgres']:.2f} ms")


# --- phases ---------------------------------------------------------------------------------------


async def probe_health(base: str, stop: asyncio.Event, samples: list[float], failures: Counter[str]) -> None:
    async with httpx2.AsyncClient(base_url=base, timeout=30, verify=TLS) as client:
        while not stop.is_set():
            started = time.perf_counter()
            try:
                r = await client.get("/healthz")
                if r.status_code != 200:
                    failures[str(r.status_code)] += 1
            except httpx2.HTTPError as error:
                failures[type(error).__name__] += 1
            samples.append(time.perf_counter() - started)
            await asyncio.sleep(0.25)


def probe_in_own_process(base: str, stop: multiprocessing.synchronize.Event, results: multiprocessing.Queue) -> None:
    """/healthz every 0.25 s from a process of its own, as a load balancer's probe would: the
    in-client probe's figures also hold its wait for the client's own busy event loop."""
    samples: list[float] = []
    failures: Counter[str] = Counter()
    with httpx2.Client(base_url=base, timeout=30, verify=TLS) as client:
        while not stop.is_set():
            started = time.perf_counter()
            try:
                r = client.get("/healthz")
                if r.status_code != 200:
                    failures[str(r.status_code)] += 1
            except httpx2.HTTPError as error:
                failures[type(error).__name__] += 1
            samples.append(time.perf_counter() - started)
            stop.wait(0.25)
    results.put((samples, failures))


async def flow_phase(base: str, slug: str, participants: int, spread: float, think: tuple[float, float],
                     stats: Stats, server: Server,
                     kill_at: float | None) -> tuple[float, list[float], Counter[str], list[float]]:
    stop, probe, probe_failures = asyncio.Event(), [], Counter()  # type: ignore[var-annotated]
    prober = asyncio.create_task(probe_health(base, stop, probe, probe_failures))
    run = uuid.uuid4().hex[:6]

    async def arrive(i: int) -> None:
        await asyncio.sleep(spread * i / max(1, participants - 1) if spread else 0)
        await Participant(base, slug, f"load{run}{i:05d}", stats, think).walk()

    async def killer() -> None:
        assert kill_at is not None
        await asyncio.sleep(kill_at)
        print(f"  SIGKILL server at {kill_at:.0f} s; restarting", flush=True)
        await asyncio.to_thread(server.kill)
        await asyncio.to_thread(server.start)

    spawn = multiprocessing.get_context("spawn")
    outside_stop, outside_results = spawn.Event(), spawn.Queue()
    outside = spawn.Process(target=probe_in_own_process, args=(base, outside_stop, outside_results), daemon=True)
    outside.start()
    started = time.perf_counter()
    tasks = [asyncio.create_task(arrive(i)) for i in range(participants)]
    extra = [asyncio.create_task(killer())] if kill_at is not None else []
    results = await asyncio.gather(*tasks, return_exceptions=True)
    elapsed = time.perf_counter() - started
    await asyncio.gather(*extra)
    stop.set()
    await prober
    outside_stop.set()
    outside_probe, outside_failures = await asyncio.to_thread(outside_results.get, timeout=60)
    outside.join(10)
    for result in results:
        if isinstance(result, BaseException):
            stats.statuses[f"participant failed: {str(result)[:120]}"] += 1
    return elapsed, probe, probe_failures + outside_failures, outside_probe


async def health_phase(base: str, concurrency: int, per_client: int) -> tuple[float, list[float], Counter[str]]:
    latencies: list[float] = []
    errors: Counter[str] = Counter()

    async def hammer() -> None:
        async with httpx2.AsyncClient(base_url=base, timeout=60, verify=TLS,
                                     limits=httpx2.Limits(max_connections=1)) as client:
            for _ in range(per_client):
                started = time.perf_counter()
                r = await client.get("/healthz")
                latencies.append(time.perf_counter() - started)
                if r.status_code != 200:
                    errors[str(r.status_code)] += 1

    started = time.perf_counter()
    await asyncio.gather(*(hammer() for _ in range(concurrency)))
    return time.perf_counter() - started, latencies, errors


# --- the database afterwards ----------------------------------------------------------------------


def check_database(url: str, stats: Stats, k: int) -> list[str]:
    from sqlalchemy import create_engine, func, select
    from sqlalchemy.orm import Session

    from app.models import Assignment, Label, Participant, Plan, QuestionnaireAnswer

    problems: list[str] = []
    engine = create_engine(url)
    with Session(engine) as s:
        stored = {(pid, key, step): value for pid, key, step, value in s.execute(
            select(Participant.external_id, Plan.key, Label.step, Label.value)
            .join(Assignment, Assignment.participant_id == Participant.id)
            .join(Plan, Plan.id == Assignment.plan_id).join(Label, Label.assignment_id == Assignment.id))}
        lost = {key for key in stats.labels if key not in stored}
        changed = {key for key, value in stats.labels.items() if key in stored and stored[key] != value}
        unacknowledged = set(stored) - set(stats.labels)
        if lost or changed:
            problems.append(f"{len(lost)} acknowledged labels missing, {len(changed)} with another value")
        if unacknowledged:
            problems.append(f"{len(unacknowledged)} labels stored that no response acknowledged")
        completed = set(s.execute(select(Participant.external_id, Plan.key)
                                  .join(Assignment, Assignment.participant_id == Participant.id)
                                  .join(Plan, Plan.id == Assignment.plan_id)
                                  .where(Assignment.status == "completed")).all())
        if missing := stats.submits - {tuple(row) for row in completed}:
            problems.append(f"{len(missing)} acknowledged submits not completed")
        holders = s.execute(select(Assignment.plan_id, func.count()).where(Assignment.status != "lapsed")
                            .group_by(Assignment.plan_id)).all()
        if over := [plan for plan, count in holders if count > k]:
            problems.append(f"{len(over)} plans with more than k={k} participants")
        twice = s.execute(select(Assignment.participant_id, Assignment.plan_id, func.count())
                          .group_by(Assignment.participant_id, Assignment.plan_id).having(func.count() > 1)).all()
        if twice:
            problems.append(f"{len(twice)} participants with a plan twice")
        answers: dict[str, dict[str, str]] = defaultdict(dict)
        for pid, qid, value in s.execute(select(Participant.external_id, QuestionnaireAnswer.question_id,
                                                QuestionnaireAnswer.value)
                                         .join(Participant, Participant.id == QuestionnaireAnswer.participant_id)):
            answers[pid][qid] = value
        if {pid: a for pid, a in answers.items()} != stats.answers:
            problems.append("questionnaire answers differ from the acknowledged ones")
        print(f"  database: {len(stored)} labels ({len(stats.labels)} acknowledged), {len(completed)} completed "
              f"plans ({len(stats.submits)} acknowledged), {len(answers)} questionnaires, max holders per plan "
              f"{max((c for _, c in holders), default=0)} of k={k}")
    engine.dispose()
    return problems


# --- main -----------------------------------------------------------------------------------------


def make_database(kind: str, folder: Path) -> tuple[str, str | None]:
    if kind == "sqlite":
        return f"sqlite:///{folder / 'load.db'}", None
    import psycopg

    name = f"explicable_load_{uuid.uuid4().hex[:10]}"
    with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    return f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}", name


def drop_database(name: str | None) -> None:
    if name is None:
        return
    import psycopg

    with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def parse_think(text: str) -> tuple[float, float]:
    low, _, high = text.partition("-")
    return float(low), float(high or low)


def summary_line(name: str, values: list[float]) -> str:
    ms = [v * 1000 for v in values]
    return (f"  {name:<14} n={len(ms):>6}  p50 {percentile(ms, .5):8.1f} ms  p95 {percentile(ms, .95):8.1f} ms  "
            f"p99 {percentile(ms, .99):8.1f} ms")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--db", choices=["sqlite", "postgresql"], default="sqlite")
    parser.add_argument("--participants", type=int, default=200)
    parser.add_argument("--spread", type=float, default=0.0, help="arrivals spread evenly over this many seconds")
    parser.add_argument("--think", type=parse_think, default=(0.0, 0.0), help="pause between actions, e.g. 1-3")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--kill-at", type=float, default=None, help="SIGKILL the server this many seconds in")
    parser.add_argument("--health-requests", type=int, default=20, help="/healthz requests per baseline client")
    args = parser.parse_args()

    folder = Path(tempfile.mkdtemp(prefix="explicable-load-"))
    url, pg_name = make_database(args.db, folder)
    try:
        # PYTHONPATH: the server (an installed console script) imports this tree's `app`, not the
        # one the virtualenv was installed from (a git worktree sharing another checkout's .venv).
        env = {**os.environ, "DATABASE_URL": url, "ENVIRONMENT": "test", "SECRET_KEY": "load-" + "k" * 40,
               "NEW_PARTICIPANTS_PER_ADDRESS": "0",
               "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
        package, k, plans = load_study(folder, args.participants)
        cli(env, "db", "upgrade")
        cli(env, "study", "import", str(package))
        server = Server(env, free_port(), args.workers, folder / "server.log")
        server.start()
        base = f"http://127.0.0.1:{server.port}"
        print(f"load: {args.participants} participants, {'at once' if not args.spread else f'over {args.spread:.0f} s'}, "
              f"think {args.think[0]:g}-{args.think[1]:g} s, {args.db}, {args.workers} worker(s), study car "
              f"({plans} training plans, k={k})", flush=True)
        try:
            stats = Stats()
            cpu_start = cpu_seconds()
            elapsed, probe, probe_failures, outside_probe = asyncio.run(flow_phase(
                base, "car", args.participants, args.spread, args.think, stats, server, args.kill_at))
            cpu_flow = cpu_seconds()
            health_elapsed, health, health_errors = asyncio.run(
                health_phase(base, args.participants, args.health_requests))
            cpu_health = cpu_seconds()
        finally:
            server.stop()
        flow_rps = stats.requests / elapsed
        health_rps = len(health) / health_elapsed
        print(f"  flow: {stats.requests} requests in {elapsed:.1f} s = {flow_rps:.0f} req/s; "
              f"{stats.finished} finished, {stats.no_places} found no places")
        print(f"  /healthz baseline ({args.participants} clients at once): {len(health)} requests in "
              f"{health_elapsed:.1f} s = {health_rps:.0f} req/s; flow/healthz = {flow_rps / health_rps:.2f}")
        if args.kill_at is None:  # a restarted server's CPU is not counted from the start
            print(cpu_line("flow", cpu_start, cpu_flow, stats.requests))
        print(cpu_line("/healthz", cpu_flow, cpu_health, len(health)))
        print(summary_line("study link", stats.latencies["link"]))
        print(summary_line("label POST", stats.latencies["label"]))
        print(summary_line("submit", stats.latencies["submit"]))
        print(summary_line("shown POST", stats.latencies["shown"]))
        print(summary_line("/healthz", health))
        print(summary_line("healthz probe", probe) + f"  max {max(probe, default=0) * 1000:.0f} ms during the flow"
              " (from the client's event loop)")
        print(summary_line("healthz probe", outside_probe) + f"  max {max(outside_probe, default=0) * 1000:.0f} ms "
              "during the flow (from a process of its own)")
        errors = stats.statuses + Counter({f"healthz {k}": v for k, v in (health_errors + probe_failures).items()})
        five = sum(v for key, v in errors.items() if key.split()[-1].startswith("5"))
        print(f"  errors by status: {dict(errors) or 'none'} ({five} 5xx)")
        problems = check_database(url, stats, k)
        for problem in problems:
            print(f"  CHECK FAILED: {problem}")
        if not problems:
            print("  checks: every acknowledged label, submit and answer stored; no plan over k; no plan twice")
        return 1 if problems or any(key.startswith("participant failed") for key in errors) else 0
    finally:
        drop_database(pg_name)
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    raise SystemExit(main())
