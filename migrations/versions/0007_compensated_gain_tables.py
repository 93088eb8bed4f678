"""Compensated gain tables (issue 17): the compensation record and the diagnosis run a table came
from; and the gain table a person says was on the bike for a trial.

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-16 17:40:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0007"
down_revision = "0006"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("gain_tables") as batch:
        batch.add_column(sa.Column("compensation", sa.JSON(), nullable=True))
        batch.add_column(sa.Column("diagnosis_run_id", sa.Integer(), nullable=True))
        batch.create_foreign_key(op.f("fk_gain_tables_diagnosis_run_id_diagnosis_runs"), "diagnosis_runs",
                                 ["diagnosis_run_id"], ["id"])
        batch.create_index(op.f("ix_gain_tables_diagnosis_run_id"), ["diagnosis_run_id"], unique=False)
    op.create_table(
        "trial_gain_tables",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("trial_id", sa.Integer(), nullable=False),
        sa.Column("gain_table_id", sa.Integer(), nullable=True),
        sa.Column("comment", sa.Text(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("created_by", sa.Integer(), nullable=True),
        sa.ForeignKeyConstraint(["trial_id"], ["trials.id"], name=op.f("fk_trial_gain_tables_trial_id_trials")),
        sa.ForeignKeyConstraint(["gain_table_id"], ["gain_tables.id"], name=op.f("fk_trial_gain_tables_gain_table_id_gain_tables")),
        sa.ForeignKeyConstraint(["created_by"], ["users.id"], name=op.f("fk_trial_gain_tables_created_by_users")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_trial_gain_tables")),
    )
    op.create_index(op.f("ix_trial_gain_tables_trial_id"), "trial_gain_tables", ["trial_id"], unique=False)


def downgrade() -> None:
    op.drop_index(op.f("ix_trial_gain_tables_trial_id"), table_name="trial_gain_tables")
    op.drop_table("trial_gain_tables")
    with op.batch_alter_table("gain_tables") as batch:
        batch.drop_index(op.f("ix_gain_tables_diagnosis_run_id"))
        batch.drop_constraint(op.f("fk_gain_tables_diagnosis_run_id_diagnosis_runs"), type_="foreignkey")
        batch.drop_column("diagnosis_run_id")
        batch.drop_column("compensation")
