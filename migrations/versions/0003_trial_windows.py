"""Trial windows a person adjusted (immutable rows, the newest wins).

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-12 18:15:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "trial_windows",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("trial_id", sa.Integer(), nullable=False),
        sa.Column("windows", sa.JSON(), nullable=True),
        sa.Column("originals", sa.JSON(), nullable=False),
        sa.Column("comment", sa.Text(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("created_by", sa.Integer(), nullable=True),
        sa.ForeignKeyConstraint(["trial_id"], ["trials.id"], name=op.f("fk_trial_windows_trial_id_trials")),
        sa.ForeignKeyConstraint(["created_by"], ["users.id"], name=op.f("fk_trial_windows_created_by_users")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_trial_windows")),
    )
    op.create_index(op.f("ix_trial_windows_trial_id"), "trial_windows", ["trial_id"], unique=False)


def downgrade() -> None:
    op.drop_index(op.f("ix_trial_windows_trial_id"), table_name="trial_windows")
    op.drop_table("trial_windows")
