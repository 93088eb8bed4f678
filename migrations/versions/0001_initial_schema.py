"""Initial schema: accounts, bicycles and designs as revisions, gain tables, devices, trials, jobs.

Revision ID: 0001
Revises: (none)
Create Date: 2026-12-12 16:49:23.958978
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0001'
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:

    op.create_table('login_failures',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('username', sa.String(length=64), nullable=False),
    sa.Column('client', sa.String(length=64), nullable=False),
    sa.Column('at', sa.DateTime(timezone=True), nullable=False),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_login_failures'))
    )
    with op.batch_alter_table('login_failures', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_login_failures_at'), ['at'], unique=False)
        batch_op.create_index(batch_op.f('ix_login_failures_client'), ['client'], unique=False)
        batch_op.create_index(batch_op.f('ix_login_failures_username'), ['username'], unique=False)

    op.create_table('users',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('username', sa.String(length=64), nullable=False),
    sa.Column('password_hash', sa.String(length=255), nullable=False),
    sa.Column('role', sa.String(length=16), nullable=False),
    sa.Column('active', sa.Boolean(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_users')),
    sa.UniqueConstraint('username', name=op.f('uq_users_username'))
    )
    op.create_table('api_tokens',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('token_hash', sa.String(length=64), nullable=False),
    sa.Column('name', sa.String(length=128), nullable=False),
    sa.Column('user_id', sa.Integer(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('expires_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('revoked_at', sa.DateTime(timezone=True), nullable=True),
    sa.ForeignKeyConstraint(['user_id'], ['users.id'], name=op.f('fk_api_tokens_user_id_users')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_api_tokens')),
    sa.UniqueConstraint('token_hash', name=op.f('uq_api_tokens_token_hash'))
    )
    with op.batch_alter_table('api_tokens', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_api_tokens_user_id'), ['user_id'], unique=False)

    op.create_table('auth_sessions',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('token_hash', sa.String(length=64), nullable=False),
    sa.Column('csrf_token', sa.String(length=64), nullable=False),
    sa.Column('user_id', sa.Integer(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('expires_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('revoked_at', sa.DateTime(timezone=True), nullable=True),
    sa.ForeignKeyConstraint(['user_id'], ['users.id'], name=op.f('fk_auth_sessions_user_id_users')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_auth_sessions')),
    sa.UniqueConstraint('token_hash', name=op.f('uq_auth_sessions_token_hash'))
    )
    with op.batch_alter_table('auth_sessions', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_auth_sessions_user_id'), ['user_id'], unique=False)

    op.create_table('bicycles',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('name', sa.String(length=200), nullable=False),
    sa.Column('head_version', sa.Integer(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('created_by', sa.Integer(), nullable=True),
    sa.ForeignKeyConstraint(['created_by'], ['users.id'], name=op.f('fk_bicycles_created_by_users')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_bicycles'))
    )
    op.create_table('devices',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('name', sa.String(length=200), nullable=False),
    sa.Column('serial_url', sa.String(length=500), nullable=False),
    sa.Column('notes', sa.Text(), nullable=False),
    sa.Column('retired', sa.Boolean(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('created_by', sa.Integer(), nullable=True),
    sa.ForeignKeyConstraint(['created_by'], ['users.id'], name=op.f('fk_devices_created_by_users')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_devices')),
    sa.UniqueConstraint('name', name=op.f('uq_devices_name'))
    )
    op.create_table('jobs',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('kind', sa.String(length=32), nullable=False),
    sa.Column('params', sa.JSON(), nullable=False),
    sa.Column('status', sa.String(length=16), nullable=False),
    sa.Column('progress', sa.Float(), nullable=False),
    sa.Column('message', sa.Text(), nullable=False),
    sa.Column('cancel_requested', sa.Boolean(), nullable=False),
    sa.Column('result', sa.JSON(), nullable=True),
    sa.Column('error', sa.JSON(), nullable=True),
    sa.Column('worker', sa.String(length=128), nullable=True),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('started_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('finished_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('created_by', sa.Integer(), nullable=True),
    sa.ForeignKeyConstraint(['created_by'], ['users.id'], name=op.f('fk_jobs_created_by_users')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_jobs'))
    )
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_jobs_status'), ['status'], unique=False)

    op.create_table('trials',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('filename', sa.String(length=500), nullable=False),
    sa.Column('content', sa.LargeBinary(), nullable=False),
    sa.Column('sha256', sa.String(length=64), nullable=False),
    sa.Column('size', sa.Integer(), nullable=False),
    sa.Column('kind', sa.String(length=16), nullable=True),
    sa.Column('controller', sa.String(length=16), nullable=True),
    sa.Column('speed_mps', sa.Double(), nullable=True),
    sa.Column('frequency_hz', sa.Double(), nullable=True),
    sa.Column('meta', sa.JSON(), nullable=False),
    sa.Column('review_status', sa.String(length=16), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('created_by', sa.Integer(), nullable=True),
    sa.ForeignKeyConstraint(['created_by'], ['users.id'], name=op.f('fk_trials_created_by_users')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_trials')),
    sa.UniqueConstraint('sha256', name=op.f('uq_trials_sha256'))
    )
    op.create_table('analyses',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('trial_id', sa.Integer(), nullable=False),
    sa.Column('job_id', sa.Integer(), nullable=True),
    sa.Column('params', sa.JSON(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('created_by', sa.Integer(), nullable=True),
    sa.ForeignKeyConstraint(['created_by'], ['users.id'], name=op.f('fk_analyses_created_by_users')),
    sa.ForeignKeyConstraint(['job_id'], ['jobs.id'], name=op.f('fk_analyses_job_id_jobs')),
    sa.ForeignKeyConstraint(['trial_id'], ['trials.id'], name=op.f('fk_analyses_trial_id_trials')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_analyses'))
    )
    with op.batch_alter_table('analyses', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_analyses_trial_id'), ['trial_id'], unique=False)

    op.create_table('bicycle_revisions',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('bicycle_id', sa.Integer(), nullable=False),
    sa.Column('version', sa.Integer(), nullable=False),
    sa.Column('document', sa.JSON(), nullable=False),
    sa.Column('message', sa.Text(), nullable=False),
    sa.Column('restored_from', sa.Integer(), nullable=True),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('created_by', sa.Integer(), nullable=True),
    sa.ForeignKeyConstraint(['bicycle_id'], ['bicycles.id'], name=op.f('fk_bicycle_revisions_bicycle_id_bicycles')),
    sa.ForeignKeyConstraint(['created_by'], ['users.id'], name=op.f('fk_bicycle_revisions_created_by_users')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_bicycle_revisions')),
    sa.UniqueConstraint('bicycle_id', 'version', name=op.f('uq_bicycle_revisions_bicycle_id'))
    )
    with op.batch_alter_table('bicycle_revisions', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_bicycle_revisions_bicycle_id'), ['bicycle_id'], unique=False)

    op.create_table('designs',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('name', sa.String(length=200), nullable=False),
    sa.Column('bicycle_id', sa.Integer(), nullable=False),
    sa.Column('head_version', sa.Integer(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('created_by', sa.Integer(), nullable=True),
    sa.ForeignKeyConstraint(['bicycle_id'], ['bicycles.id'], name=op.f('fk_designs_bicycle_id_bicycles')),
    sa.ForeignKeyConstraint(['created_by'], ['users.id'], name=op.f('fk_designs_created_by_users')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_designs'))
    )
    with op.batch_alter_table('designs', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_designs_bicycle_id'), ['bicycle_id'], unique=False)

    op.create_table('trial_reviews',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('trial_id', sa.Integer(), nullable=False),
    sa.Column('status', sa.String(length=16), nullable=False),
    sa.Column('comment', sa.Text(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('created_by', sa.Integer(), nullable=True),
    sa.ForeignKeyConstraint(['created_by'], ['users.id'], name=op.f('fk_trial_reviews_created_by_users')),
    sa.ForeignKeyConstraint(['trial_id'], ['trials.id'], name=op.f('fk_trial_reviews_trial_id_trials')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_trial_reviews'))
    )
    with op.batch_alter_table('trial_reviews', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_trial_reviews_trial_id'), ['trial_id'], unique=False)

    op.create_table('design_revisions',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('design_id', sa.Integer(), nullable=False),
    sa.Column('version', sa.Integer(), nullable=False),
    sa.Column('plant_revision_id', sa.Integer(), nullable=False),
    sa.Column('changes', sa.JSON(), nullable=False),
    sa.Column('dependent', sa.JSON(), nullable=False),
    sa.Column('solve_at', sa.JSON(), nullable=False),
    sa.Column('status', sa.String(length=16), nullable=False),
    sa.Column('reference', sa.JSON(), nullable=True),
    sa.Column('dependent_values', sa.JSON(), nullable=True),
    sa.Column('residual', sa.Float(), nullable=True),
    sa.Column('feasible', sa.Boolean(), nullable=True),
    sa.Column('violations', sa.JSON(), nullable=False),
    sa.Column('message', sa.Text(), nullable=False),
    sa.Column('restored_from', sa.Integer(), nullable=True),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('created_by', sa.Integer(), nullable=True),
    sa.ForeignKeyConstraint(['created_by'], ['users.id'], name=op.f('fk_design_revisions_created_by_users')),
    sa.ForeignKeyConstraint(['design_id'], ['designs.id'], name=op.f('fk_design_revisions_design_id_designs')),
    sa.ForeignKeyConstraint(['plant_revision_id'], ['bicycle_revisions.id'], name=op.f('fk_design_revisions_plant_revision_id_bicycle_revisions')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_design_revisions')),
    sa.UniqueConstraint('design_id', 'version', name=op.f('uq_design_revisions_design_id'))
    )
    with op.batch_alter_table('design_revisions', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_design_revisions_design_id'), ['design_id'], unique=False)

    op.create_table('diagnosis_runs',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('design_revision_id', sa.Integer(), nullable=True),
    sa.Column('trial_ids', sa.JSON(), nullable=False),
    sa.Column('job_id', sa.Integer(), nullable=True),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('created_by', sa.Integer(), nullable=True),
    sa.ForeignKeyConstraint(['created_by'], ['users.id'], name=op.f('fk_diagnosis_runs_created_by_users')),
    sa.ForeignKeyConstraint(['design_revision_id'], ['design_revisions.id'], name=op.f('fk_diagnosis_runs_design_revision_id_design_revisions')),
    sa.ForeignKeyConstraint(['job_id'], ['jobs.id'], name=op.f('fk_diagnosis_runs_job_id_jobs')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_diagnosis_runs'))
    )
    op.create_table('gain_tables',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('name', sa.String(length=200), nullable=False),
    sa.Column('content_hash', sa.String(length=64), nullable=False),
    sa.Column('design_revision_id', sa.Integer(), nullable=True),
    sa.Column('speeds', sa.JSON(), nullable=False),
    sa.Column('F_total', sa.JSON(), nullable=False),
    sa.Column('G', sa.JSON(), nullable=False),
    sa.Column('notes', sa.Text(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('created_by', sa.Integer(), nullable=True),
    sa.ForeignKeyConstraint(['created_by'], ['users.id'], name=op.f('fk_gain_tables_created_by_users')),
    sa.ForeignKeyConstraint(['design_revision_id'], ['design_revisions.id'], name=op.f('fk_gain_tables_design_revision_id_design_revisions')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_gain_tables')),
    sa.UniqueConstraint('content_hash', name=op.f('uq_gain_tables_content_hash'))
    )
    op.create_table('pushes',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('device_id', sa.Integer(), nullable=False),
    sa.Column('gain_table_id', sa.Integer(), nullable=False),
    sa.Column('user_id', sa.Integer(), nullable=True),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('finished_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('outcome', sa.String(length=16), nullable=False),
    sa.Column('detail', sa.Text(), nullable=False),
    sa.ForeignKeyConstraint(['device_id'], ['devices.id'], name=op.f('fk_pushes_device_id_devices')),
    sa.ForeignKeyConstraint(['gain_table_id'], ['gain_tables.id'], name=op.f('fk_pushes_gain_table_id_gain_tables')),
    sa.ForeignKeyConstraint(['user_id'], ['users.id'], name=op.f('fk_pushes_user_id_users')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_pushes'))
    )
    with op.batch_alter_table('pushes', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_pushes_device_id'), ['device_id'], unique=False)




def downgrade() -> None:

    with op.batch_alter_table('pushes', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_pushes_device_id'))

    op.drop_table('pushes')
    op.drop_table('gain_tables')
    op.drop_table('diagnosis_runs')
    with op.batch_alter_table('design_revisions', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_design_revisions_design_id'))

    op.drop_table('design_revisions')
    with op.batch_alter_table('trial_reviews', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_trial_reviews_trial_id'))

    op.drop_table('trial_reviews')
    with op.batch_alter_table('designs', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_designs_bicycle_id'))

    op.drop_table('designs')
    with op.batch_alter_table('bicycle_revisions', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_bicycle_revisions_bicycle_id'))

    op.drop_table('bicycle_revisions')
    with op.batch_alter_table('analyses', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_analyses_trial_id'))

    op.drop_table('analyses')
    op.drop_table('trials')
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_jobs_status'))

    op.drop_table('jobs')
    op.drop_table('devices')
    op.drop_table('bicycles')
    with op.batch_alter_table('auth_sessions', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_auth_sessions_user_id'))

    op.drop_table('auth_sessions')
    with op.batch_alter_table('api_tokens', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_api_tokens_user_id'))

    op.drop_table('api_tokens')
    op.drop_table('users')
    with op.batch_alter_table('login_failures', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_login_failures_username'))
        batch_op.drop_index(batch_op.f('ix_login_failures_client'))
        batch_op.drop_index(batch_op.f('ix_login_failures_at'))

    op.drop_table('login_failures')

