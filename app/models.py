"""The platform's tables (SQLAlchemy 2 typed models). Created only by Alembic (`migrations/`).

What the database promises, in constraints rather than Python checks:
- one participant per (study, external participant id);
- one slot row per (plan, slot number): a plan has exactly `participants_per_plan` slots, and a
  slot holds at most one assignment at a time, so a plan is never over-assigned;
- one assignment per (participant, plan): nobody labels the same plan twice;
- one label and one "shown" record per (assignment, step); one answer per (participant, question).
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (
    JSON,
    CheckConstraint,
    DateTime,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    SmallInteger,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
    text,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

from app.clock import utcnow as utcnow  # re-exported: callers import it from here

NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


class UTCDateTime(TypeDecorator[datetime]):
    """A timestamp stored as UTC and read back timezone-aware on SQLite and PostgreSQL alike.

    SQLite keeps no zone; storing every value converted to UTC keeps its text comparisons
    (`lease_expires_at < :now`) correct.
    """

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime given to a UTC column")
        value = value.astimezone(UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


#: Ids are 32-bit serials on PostgreSQL (INTEGER on SQLite reads 64 bits and overflows past it):
#: a larger number names no row, and is "not found" without reaching the database.
MAX_ID = 2**31 - 1


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)
    type_annotation_map = {datetime: UTCDateTime, dict[str, Any]: JSON, list[Any]: JSON}


class Study(Base):
    """A study as researchers name it (`/s/{slug}`); its content lives in versions."""

    __tablename__ = "studies"
    __table_args__ = (CheckConstraint("current_phase IN ('train', 'test')", name="phase"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    slug: Mapped[str] = mapped_column(String(100), unique=True)
    is_open: Mapped[bool] = mapped_column(default=True)
    current_phase: Mapped[str] = mapped_column(String(10), default="train")
    # Bumped by every assignment claim: the UPDATE serializes concurrent claims of one study on
    # PostgreSQL (a row lock held to commit) so that each sees the previous one's choices.
    assignment_seq: Mapped[int] = mapped_column(Integer, default=0)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    versions: Mapped[list[StudyVersion]] = relationship(
        back_populates="study", order_by="StudyVersion.number"
    )


class StudyVersion(Base):
    """One import of a study package, with every text exactly as it was loaded."""

    __tablename__ = "study_versions"
    __table_args__ = (UniqueConstraint("study_id", "number"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="RESTRICT"))
    number: Mapped[int]
    content_hash: Mapped[str] = mapped_column(String(64))
    name: Mapped[str] = mapped_column(String(200))
    description: Mapped[str] = mapped_column(Text)
    instructions: Mapped[str] = mapped_column(Text)
    consent: Mapped[str] = mapped_column(Text)
    threshold: Mapped[float]
    settings: Mapped[dict[str, Any]]
    robot_text: Mapped[str] = mapped_column(Text)
    human_text: Mapped[str] = mapped_column(Text)
    mapping_text: Mapped[str] = mapped_column(Text)
    questionnaire_text: Mapped[str] = mapped_column(Text)
    questionnaire: Mapped[list[Any]]
    # The study.toml [train] / [test] texts: phase -> "consent" | "instructions" -> text.
    phase_texts: Mapped[dict[str, Any]] = mapped_column(default=dict, server_default="{}")
    source_path: Mapped[str] = mapped_column(Text)
    # wording.toml as imported ("" without one) and its [predicates] as [predicate, template]
    # pairs in file order (revision 0002).
    wording_text: Mapped[str] = mapped_column(Text, default="", server_default="")
    wording: Mapped[list[Any]] = mapped_column(default=list, server_default=text("'[]'"))
    imported_at: Mapped[datetime] = mapped_column(default=utcnow)
    # The package's files as a zip (`planner.package_files.zip_folder`), revision 0007; NULL for
    # versions imported before.
    package_zip: Mapped[bytes | None] = mapped_column(LargeBinary, default=None, deferred=True)

    study: Mapped[Study] = relationship(back_populates="versions")
    problems: Mapped[list[Problem]] = relationship(back_populates="version", order_by="Problem.id")
    plans: Mapped[list[Plan]] = relationship(back_populates="version", order_by="Plan.id")


class Problem(Base):
    __tablename__ = "problems"
    __table_args__ = (
        UniqueConstraint("study_version_id", "name"),
        CheckConstraint("split IN ('train', 'test')", name="split"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    study_version_id: Mapped[int] = mapped_column(ForeignKey("study_versions.id", ondelete="RESTRICT"))
    name: Mapped[str] = mapped_column(String(200))
    split: Mapped[str] = mapped_column(String(10))
    text: Mapped[str] = mapped_column(Text)

    version: Mapped[StudyVersion] = relationship(back_populates="problems")


class Plan(Base):
    """A robot plan participants label, with the animation precomputed by `planner.validate`.

    `animation` is `{"initial": [atom...], "goal": [atom...], "steps": [{"action": str,
    "added": [atom...], "deleted": [atom...]}...]}`, atoms as "(pred a b)".
    """

    __tablename__ = "plans"
    __table_args__ = (
        UniqueConstraint("study_version_id", "key"),
        CheckConstraint("phase IN ('train', 'test')", name="phase"),
        Index("ix_plans_version_phase", "study_version_id", "phase"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    study_version_id: Mapped[int] = mapped_column(ForeignKey("study_versions.id", ondelete="RESTRICT"))
    problem_id: Mapped[int] = mapped_column(ForeignKey("problems.id", ondelete="RESTRICT"))
    key: Mapped[str] = mapped_column(String(200))  # CandidatePlan.id, e.g. "lane-change-1.explicable"
    phase: Mapped[str] = mapped_column(String(10))
    steps: Mapped[list[Any]]
    cost: Mapped[int]
    text: Mapped[str] = mapped_column(Text)
    animation: Mapped[dict[str, Any]]

    version: Mapped[StudyVersion] = relationship(back_populates="plans")
    problem: Mapped[Problem] = relationship()


class Participant(Base):
    __tablename__ = "participants"
    __table_args__ = (
        UniqueConstraint("study_id", "external_id"),
        UniqueConstraint("study_id", "resume_code"),
        CheckConstraint("phase IN ('train', 'test')", name="phase"),
        CheckConstraint(
            "stage IN ('instructions', 'labelling', 'questionnaire', 'completed', 'no_places')",
            name="stage",
        ),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="RESTRICT"))
    study_version_id: Mapped[int] = mapped_column(ForeignKey("study_versions.id", ondelete="RESTRICT"))
    external_id: Mapped[str] = mapped_column(String(200))
    prolific_pid: Mapped[str | None] = mapped_column(String(200))
    prolific_study_id: Mapped[str | None] = mapped_column(String(200))
    prolific_session_id: Mapped[str | None] = mapped_column(String(200))
    # Bearer secret kept in the participant's cookie; form tokens are bound to it.
    session_token: Mapped[str] = mapped_column(String(64), unique=True)
    # What the participant types to continue on another device (shown on every page): a PID
    # alone, which anyone may know, never opens a session (migration 0003).
    resume_code: Mapped[str | None] = mapped_column(String(16))
    seed: Mapped[int] = mapped_column(Integer)
    phase: Mapped[str] = mapped_column(String(10))
    stage: Mapped[str] = mapped_column(String(20), default="instructions")
    completion_code: Mapped[str | None] = mapped_column(String(100))
    user_agent: Mapped[str | None] = mapped_column(String(500))
    consented_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None]
    completed_at: Mapped[datetime | None]

    study: Mapped[Study] = relationship()
    version: Mapped[StudyVersion] = relationship()
    assignments: Mapped[list[Assignment]] = relationship(
        back_populates="participant", order_by="Assignment.position"
    )


class Assignment(Base):
    """One plan given to one participant, at a position of their (seeded, shuffled) order.

    status: `active` while its slot lease is held, `completed` once its labels were submitted,
    `lapsed` when the lease expired and the slot went to someone else (its labels are kept).
    """

    __tablename__ = "assignments"
    __table_args__ = (
        UniqueConstraint("participant_id", "plan_id"),
        CheckConstraint("status IN ('active', 'completed', 'lapsed')", name="status"),
        CheckConstraint("position >= 1", name="position"),
        # Every "shown" and label checks that none of the participant's plans lapsed
        # (`step_rules`); without it PostgreSQL answered that by reading every assignment.
        Index("ix_assignments_lapsed", "participant_id", postgresql_where=text("status = 'lapsed'"),
              sqlite_where=text("status = 'lapsed'")),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id", ondelete="RESTRICT"))
    plan_id: Mapped[int] = mapped_column(ForeignKey("plans.id", ondelete="RESTRICT"))
    position: Mapped[int]
    status: Mapped[str] = mapped_column(String(10), default="active")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    completed_at: Mapped[datetime | None]

    participant: Mapped[Participant] = relationship(back_populates="assignments")
    plan: Mapped[Plan] = relationship()
    labels: Mapped[list[Label]] = relationship(order_by="Label.step")
    views: Mapped[list[StepShown]] = relationship(order_by="StepShown.step")


class PlanSlot(Base):
    """One of the k places a plan has; claimed by a conditional UPDATE (see services.assignment).

    Free when `assignment_id` is NULL, or when its lease expired before completion.
    """

    __tablename__ = "plan_slots"
    __table_args__ = (
        UniqueConstraint("plan_id", "slot_no"),
        UniqueConstraint("assignment_id"),
        CheckConstraint("slot_no >= 1", name="slot_no"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    plan_id: Mapped[int] = mapped_column(ForeignKey("plans.id", ondelete="RESTRICT"))
    slot_no: Mapped[int]
    assignment_id: Mapped[int | None] = mapped_column(ForeignKey("assignments.id", ondelete="RESTRICT"))
    lease_expires_at: Mapped[datetime | None]
    completed_at: Mapped[datetime | None]


class StepShown(Base):
    """When the animation first (and last) showed a step to the participant."""

    __tablename__ = "step_shown"
    __table_args__ = (UniqueConstraint("assignment_id", "step"), CheckConstraint("step >= 1", name="step"))

    id: Mapped[int] = mapped_column(primary_key=True)
    assignment_id: Mapped[int] = mapped_column(ForeignKey("assignments.id", ondelete="RESTRICT"))
    step: Mapped[int]
    first_shown_at: Mapped[datetime] = mapped_column(default=utcnow)
    last_shown_at: Mapped[datetime] = mapped_column(default=utcnow)


class Label(Base):
    """A participant's label of one action: 1 explicable, 0 inexplicable.

    `shown_at` copies when the step was first shown, `labelled_at` when it was first labelled,
    `updated_at` the last change; `changes` counts changes of mind before submission.
    """

    __tablename__ = "labels"
    __table_args__ = (
        UniqueConstraint("assignment_id", "step"),
        CheckConstraint("value IN (0, 1)", name="value"),
        CheckConstraint("step >= 1", name="step"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    assignment_id: Mapped[int] = mapped_column(ForeignKey("assignments.id", ondelete="RESTRICT"))
    step: Mapped[int]
    action: Mapped[str] = mapped_column(String(500))
    value: Mapped[int] = mapped_column(SmallInteger)
    shown_at: Mapped[datetime]
    labelled_at: Mapped[datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow)
    changes: Mapped[int] = mapped_column(Integer, default=0)


class QuestionnaireAnswer(Base):
    __tablename__ = "questionnaire_answers"
    __table_args__ = (UniqueConstraint("participant_id", "question_id"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id", ondelete="RESTRICT"))
    question_id: Mapped[str] = mapped_column(String(100))
    value: Mapped[str] = mapped_column(String(100))
    answered_at: Mapped[datetime] = mapped_column(default=utcnow)


# --- the researchers' and admins' console (accounts, sessions, human-model versions) -----------


class User(Base):
    """A researcher or admin of the console (participants have no account).

    `role`: a researcher reads every study and exports; an admin also changes studies. Accounts
    are disabled, never deleted, so that approvals keep naming who made them.
    """

    __tablename__ = "users"
    __table_args__ = (CheckConstraint("role IN ('admin', 'researcher')", name="role"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    email: Mapped[str] = mapped_column(String(254), unique=True)
    password_hash: Mapped[str] = mapped_column(String(200))
    role: Mapped[str] = mapped_column(String(20))
    is_active: Mapped[bool] = mapped_column(default=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    disabled_at: Mapped[datetime | None]
    last_login_at: Mapped[datetime | None]


class AdminSession(Base):
    """A console login. The cookie holds a random token; only its sha256 is stored, so a copy of
    the database does not let anyone in."""

    __tablename__ = "admin_sessions"

    id: Mapped[int] = mapped_column(primary_key=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="RESTRICT"), index=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    expires_at: Mapped[datetime]


class LoginFailure(Base):
    """One refused login, counted per account and per client address by the rate limits."""

    __tablename__ = "login_failures"
    __table_args__ = (
        Index("ix_login_failures_email_at", "email", "at"),
        Index("ix_login_failures_address_at", "address", "at"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    email: Mapped[str] = mapped_column(String(254))
    address: Mapped[str] = mapped_column(String(64))
    at: Mapped[datetime] = mapped_column(default=utcnow)


class HumanModelVersion(Base):
    """An approved M_H of a study, with where it came from. Rows are only ever inserted: the ORM
    refuses updates and deletes (see `_immutable`), and everything downstream names the number.

    `tallies` is question id -> option value -> count of the answers counted; `winners` the kept
    answers (question id -> option value) whose edits made `pddl` from the base M_H of
    `study_version_id`.
    """

    __tablename__ = "human_model_versions"
    __table_args__ = (UniqueConstraint("study_id", "number"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="RESTRICT"))
    number: Mapped[int]
    parent_id: Mapped[int | None] = mapped_column(ForeignKey("human_model_versions.id", ondelete="RESTRICT"))
    study_version_id: Mapped[int] = mapped_column(ForeignKey("study_versions.id", ondelete="RESTRICT"))
    pddl: Mapped[str] = mapped_column(Text)
    sha256: Mapped[str] = mapped_column(String(64))
    threshold: Mapped[float]
    kept: Mapped[list[Any]]
    dropped: Mapped[list[Any]]
    winners: Mapped[dict[str, Any]]
    tallies: Mapped[dict[str, Any]]
    answers_counted: Mapped[int]
    participants_counted: Mapped[int]
    approved_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="RESTRICT"))
    approved_by: Mapped[str] = mapped_column(String(254))
    approved_at: Mapped[datetime] = mapped_column(default=utcnow)


def _immutable(mapper: Any, connection: Any, target: HumanModelVersion) -> None:
    raise ValueError(f"human-model version {target.number} is immutable: approve a new version instead")


from sqlalchemy import event  # noqa: E402

event.listen(HumanModelVersion, "before_update", _immutable)
event.listen(HumanModelVersion, "before_delete", _immutable)


# ------------------------------------------------------------------ jobs (issue 11: the loop)

JOB_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled")
#: Statuses after which a job or task never changes again.
JOB_FINISHED = ("succeeded", "failed", "cancelled")


class Job(Base):
    """Long work (retraining, generation, ...) tracked as a row: what the dashboard and CLI show.

    A job is split into tasks (`JobTask`, one per test problem for generation) so that several
    workers share it; its `progress` is the mean of its tasks'. `backend` says who runs the
    tasks: `worker` (the SQLite worker process the server starts), `procrastinate` (PostgreSQL
    queue workers, `explicable worker`) or `foreground` (a CLI process, with a terminal bar).
    `result` holds what the job produced, partial when it was cancelled or a task failed.
    """

    __tablename__ = "jobs"
    __table_args__ = (
        CheckConstraint("status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')", name="status"),
        CheckConstraint("backend IN ('worker', 'procrastinate', 'foreground')", name="backend"),
        Index("ix_jobs_status", "status"),
        Index("ix_jobs_study_kind", "study_id", "kind"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(40))
    study_id: Mapped[int | None] = mapped_column(ForeignKey("studies.id", ondelete="RESTRICT"))
    parameters: Mapped[dict[str, Any]]
    status: Mapped[str] = mapped_column(String(12), default="queued")
    backend: Mapped[str] = mapped_column(String(20))
    progress: Mapped[float] = mapped_column(default=0.0)
    progress_text: Mapped[str] = mapped_column(String(500), default="")
    log: Mapped[str] = mapped_column(Text, default="")
    result: Mapped[dict[str, Any] | None]
    error: Mapped[str | None] = mapped_column(Text)
    started_by: Mapped[str | None] = mapped_column(String(200))
    cancel_requested: Mapped[bool] = mapped_column(default=False)
    # The job this one repeats (a rerun after a failure or a cancel).
    rerun_of: Mapped[int | None] = mapped_column(ForeignKey("jobs.id", ondelete="RESTRICT"))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None]
    finished_at: Mapped[datetime | None]

    tasks: Mapped[list[JobTask]] = relationship(back_populates="job", order_by="JobTask.position")


class JobTask(Base):
    """One unit of a job that one worker runs (`key`: e.g. the test problem's name).

    `worker` is `host:pid` of the process that claimed it; with `heartbeat_at` it tells a task
    whose process died (server killed, machine lost) from one that is still running.
    """

    __tablename__ = "job_tasks"
    __table_args__ = (
        UniqueConstraint("job_id", "key"),
        CheckConstraint("status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')", name="status"),
        Index("ix_job_tasks_status", "status"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("jobs.id", ondelete="RESTRICT"))
    key: Mapped[str] = mapped_column(String(200))
    position: Mapped[int]
    status: Mapped[str] = mapped_column(String(12), default="queued")
    progress: Mapped[float] = mapped_column(default=0.0)
    progress_text: Mapped[str] = mapped_column(String(500), default="")
    worker: Mapped[str | None] = mapped_column(String(200))
    result: Mapped[dict[str, Any] | None]
    error: Mapped[str | None] = mapped_column(Text)
    started_at: Mapped[datetime | None]
    finished_at: Mapped[datetime | None]
    heartbeat_at: Mapped[datetime | None]

    job: Mapped[Job] = relationship(back_populates="tasks")


class ModelVersion(Base):
    """A trained explicability model kept in the database: its signed bytes and what it rests on.

    `model_bytes` and `metadata_json` are exactly the two files `explicable train` writes
    (model.pkl and metadata.json, signed and verified by `planner.learning`); `report` holds
    the R^2 table, samples per problem and the predicted-vs-observed pairs the page plots.
    `human_version` names the human-model version the features were computed against (None: the
    study's base human.pddl). Generation uses the most recently approved version.
    """

    __tablename__ = "model_versions"
    __table_args__ = (
        UniqueConstraint("study_id", "number"),
        CheckConstraint("phase IN ('train', 'test')", name="phase"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="RESTRICT"))
    number: Mapped[int]
    algorithm: Mapped[str] = mapped_column(String(40))
    phase: Mapped[str] = mapped_column(String(10))
    human_version: Mapped[int | None]
    human_model_hash: Mapped[str] = mapped_column(String(64))
    training_set_hash: Mapped[str] = mapped_column(String(64))
    samples: Mapped[int]
    model_bytes: Mapped[bytes] = mapped_column(LargeBinary)
    metadata_json: Mapped[str] = mapped_column(Text)
    report: Mapped[dict[str, Any]]
    job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id", ondelete="RESTRICT"))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    approved_at: Mapped[datetime | None]
    approved_by: Mapped[str | None] = mapped_column(String(200))


class Publication(Base):
    """A test phase made from a generation job: which job and model produced which plans.

    `plans` maps each test problem to the keys of its plans in the study version
    (`{"explicable": key, "optimal": key}`; one key twice when the pick is the optimal plan, which
    is then shown once). The latest publication of a study version is its test phase.
    """

    __tablename__ = "publications"

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="RESTRICT"))
    study_version_id: Mapped[int] = mapped_column(ForeignKey("study_versions.id", ondelete="RESTRICT"))
    job_id: Mapped[int] = mapped_column(ForeignKey("jobs.id", ondelete="RESTRICT"))
    model_version: Mapped[int]
    human_version: Mapped[int | None]
    plans: Mapped[dict[str, Any]]
    published_by: Mapped[str | None] = mapped_column(String(200))
    published_at: Mapped[datetime] = mapped_column(default=utcnow)
