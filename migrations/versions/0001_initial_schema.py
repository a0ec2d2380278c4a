"""Initial schema: studies, versions, problems, plans, slots, participants, assignments, labels.

Timestamps are UTC (app.models.UTCDateTime stores them so on SQLite).

Revision ID: 0001
Revises:
Create Date: 2026-12-12 08:37:03.923694
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = '0001'
down_revision: str | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table('studies',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('slug', sa.String(length=100), nullable=False),
    sa.Column('is_open', sa.Boolean(), nullable=False),
    sa.Column('current_phase', sa.String(length=10), nullable=False),
    sa.Column('assignment_seq', sa.Integer(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.CheckConstraint("current_phase IN ('train', 'test')", name=op.f('ck_studies_phase')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_studies')),
    sa.UniqueConstraint('slug', name=op.f('uq_studies_slug'))
    )
    op.create_table('study_versions',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('study_id', sa.Integer(), nullable=False),
    sa.Column('number', sa.Integer(), nullable=False),
    sa.Column('content_hash', sa.String(length=64), nullable=False),
    sa.Column('name', sa.String(length=200), nullable=False),
    sa.Column('description', sa.Text(), nullable=False),
    sa.Column('instructions', sa.Text(), nullable=False),
    sa.Column('consent', sa.Text(), nullable=False),
    sa.Column('threshold', sa.Double(), nullable=False),
    sa.Column('settings', sa.JSON(), nullable=False),
    sa.Column('robot_text', sa.Text(), nullable=False),
    sa.Column('human_text', sa.Text(), nullable=False),
    sa.Column('mapping_text', sa.Text(), nullable=False),
    sa.Column('questionnaire_text', sa.Text(), nullable=False),
    sa.Column('questionnaire', sa.JSON(), nullable=False),
    sa.Column('source_path', sa.Text(), nullable=False),
    sa.Column('imported_at', sa.DateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['study_id'], ['studies.id'], name=op.f('fk_study_versions_study_id_studies'), ondelete='RESTRICT'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_study_versions')),
    sa.UniqueConstraint('study_id', 'number', name=op.f('uq_study_versions_study_id_number'))
    )
    op.create_table('participants',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('study_id', sa.Integer(), nullable=False),
    sa.Column('study_version_id', sa.Integer(), nullable=False),
    sa.Column('external_id', sa.String(length=200), nullable=False),
    sa.Column('prolific_pid', sa.String(length=200), nullable=True),
    sa.Column('prolific_study_id', sa.String(length=200), nullable=True),
    sa.Column('prolific_session_id', sa.String(length=200), nullable=True),
    sa.Column('session_token', sa.String(length=64), nullable=False),
    sa.Column('seed', sa.Integer(), nullable=False),
    sa.Column('phase', sa.String(length=10), nullable=False),
    sa.Column('stage', sa.String(length=20), nullable=False),
    sa.Column('completion_code', sa.String(length=100), nullable=True),
    sa.Column('user_agent', sa.String(length=500), nullable=True),
    sa.Column('consented_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('started_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('completed_at', sa.DateTime(timezone=True), nullable=True),
    sa.CheckConstraint("phase IN ('train', 'test')", name=op.f('ck_participants_phase')),
    sa.CheckConstraint("stage IN ('instructions', 'labelling', 'questionnaire', 'completed', 'no_places')", name=op.f('ck_participants_stage')),
    sa.ForeignKeyConstraint(['study_id'], ['studies.id'], name=op.f('fk_participants_study_id_studies'), ondelete='RESTRICT'),
    sa.ForeignKeyConstraint(['study_version_id'], ['study_versions.id'], name=op.f('fk_participants_study_version_id_study_versions'), ondelete='RESTRICT'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_participants')),
    sa.UniqueConstraint('session_token', name=op.f('uq_participants_session_token')),
    sa.UniqueConstraint('study_id', 'external_id', name=op.f('uq_participants_study_id_external_id'))
    )
    op.create_table('problems',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('study_version_id', sa.Integer(), nullable=False),
    sa.Column('name', sa.String(length=200), nullable=False),
    sa.Column('split', sa.String(length=10), nullable=False),
    sa.Column('text', sa.Text(), nullable=False),
    sa.CheckConstraint("split IN ('train', 'test')", name=op.f('ck_problems_split')),
    sa.ForeignKeyConstraint(['study_version_id'], ['study_versions.id'], name=op.f('fk_problems_study_version_id_study_versions'), ondelete='RESTRICT'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_problems')),
    sa.UniqueConstraint('study_version_id', 'name', name=op.f('uq_problems_study_version_id_name'))
    )
    op.create_table('plans',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('study_version_id', sa.Integer(), nullable=False),
    sa.Column('problem_id', sa.Integer(), nullable=False),
    sa.Column('key', sa.String(length=200), nullable=False),
    sa.Column('phase', sa.String(length=10), nullable=False),
    sa.Column('steps', sa.JSON(), nullable=False),
    sa.Column('cost', sa.Integer(), nullable=False),
    sa.Column('text', sa.Text(), nullable=False),
    sa.Column('animation', sa.JSON(), nullable=False),
    sa.CheckConstraint("phase IN ('train', 'test')", name=op.f('ck_plans_phase')),
    sa.ForeignKeyConstraint(['problem_id'], ['problems.id'], name=op.f('fk_plans_problem_id_problems'), ondelete='RESTRICT'),
    sa.ForeignKeyConstraint(['study_version_id'], ['study_versions.id'], name=op.f('fk_plans_study_version_id_study_versions'), ondelete='RESTRICT'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_plans')),
    sa.UniqueConstraint('study_version_id', 'key', name=op.f('uq_plans_study_version_id_key'))
    )
    with op.batch_alter_table('plans', schema=None) as batch_op:
        batch_op.create_index('ix_plans_version_phase', ['study_version_id', 'phase'], unique=False)

    op.create_table('questionnaire_answers',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('participant_id', sa.Integer(), nullable=False),
    sa.Column('question_id', sa.String(length=100), nullable=False),
    sa.Column('value', sa.String(length=100), nullable=False),
    sa.Column('answered_at', sa.DateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['participant_id'], ['participants.id'], name=op.f('fk_questionnaire_answers_participant_id_participants'), ondelete='RESTRICT'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_questionnaire_answers')),
    sa.UniqueConstraint('participant_id', 'question_id', name=op.f('uq_questionnaire_answers_participant_id_question_id'))
    )
    op.create_table('assignments',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('participant_id', sa.Integer(), nullable=False),
    sa.Column('plan_id', sa.Integer(), nullable=False),
    sa.Column('position', sa.Integer(), nullable=False),
    sa.Column('status', sa.String(length=10), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('completed_at', sa.DateTime(timezone=True), nullable=True),
    sa.CheckConstraint("status IN ('active', 'completed', 'lapsed')", name=op.f('ck_assignments_status')),
    sa.CheckConstraint('position >= 1', name=op.f('ck_assignments_position')),
    sa.ForeignKeyConstraint(['participant_id'], ['participants.id'], name=op.f('fk_assignments_participant_id_participants'), ondelete='RESTRICT'),
    sa.ForeignKeyConstraint(['plan_id'], ['plans.id'], name=op.f('fk_assignments_plan_id_plans'), ondelete='RESTRICT'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_assignments')),
    sa.UniqueConstraint('participant_id', 'plan_id', name=op.f('uq_assignments_participant_id_plan_id'))
    )
    op.create_table('labels',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('assignment_id', sa.Integer(), nullable=False),
    sa.Column('step', sa.Integer(), nullable=False),
    sa.Column('action', sa.String(length=500), nullable=False),
    sa.Column('value', sa.SmallInteger(), nullable=False),
    sa.Column('shown_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('labelled_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('updated_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('changes', sa.Integer(), nullable=False),
    sa.CheckConstraint('step >= 1', name=op.f('ck_labels_step')),
    sa.CheckConstraint('value IN (0, 1)', name=op.f('ck_labels_value')),
    sa.ForeignKeyConstraint(['assignment_id'], ['assignments.id'], name=op.f('fk_labels_assignment_id_assignments'), ondelete='RESTRICT'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_labels')),
    sa.UniqueConstraint('assignment_id', 'step', name=op.f('uq_labels_assignment_id_step'))
    )
    op.create_table('plan_slots',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('plan_id', sa.Integer(), nullable=False),
    sa.Column('slot_no', sa.Integer(), nullable=False),
    sa.Column('assignment_id', sa.Integer(), nullable=True),
    sa.Column('lease_expires_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('completed_at', sa.DateTime(timezone=True), nullable=True),
    sa.CheckConstraint('slot_no >= 1', name=op.f('ck_plan_slots_slot_no')),
    sa.ForeignKeyConstraint(['assignment_id'], ['assignments.id'], name=op.f('fk_plan_slots_assignment_id_assignments'), ondelete='RESTRICT'),
    sa.ForeignKeyConstraint(['plan_id'], ['plans.id'], name=op.f('fk_plan_slots_plan_id_plans'), ondelete='RESTRICT'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_plan_slots')),
    sa.UniqueConstraint('assignment_id', name=op.f('uq_plan_slots_assignment_id')),
    sa.UniqueConstraint('plan_id', 'slot_no', name=op.f('uq_plan_slots_plan_id_slot_no'))
    )
    op.create_table('step_shown',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('assignment_id', sa.Integer(), nullable=False),
    sa.Column('step', sa.Integer(), nullable=False),
    sa.Column('first_shown_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('last_shown_at', sa.DateTime(timezone=True), nullable=False),
    sa.CheckConstraint('step >= 1', name=op.f('ck_step_shown_step')),
    sa.ForeignKeyConstraint(['assignment_id'], ['assignments.id'], name=op.f('fk_step_shown_assignment_id_assignments'), ondelete='RESTRICT'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_step_shown')),
    sa.UniqueConstraint('assignment_id', 'step', name=op.f('uq_step_shown_assignment_id_step'))
    )


def downgrade() -> None:
    op.drop_table('step_shown')
    op.drop_table('plan_slots')
    op.drop_table('labels')
    op.drop_table('assignments')
    op.drop_table('questionnaire_answers')
    with op.batch_alter_table('plans', schema=None) as batch_op:
        batch_op.drop_index('ix_plans_version_phase')

    op.drop_table('plans')
    op.drop_table('problems')
    op.drop_table('participants')
    op.drop_table('study_versions')
    op.drop_table('studies')
