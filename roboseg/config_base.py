"""Base class for typed, validated configuration sections.

Each library module defines the section it needs (units in every field's description); ``roboseg_app.config``
assembles them into one root model and handles YAML files and command-line overrides.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class Section(BaseModel):
    """A config section: unknown keys are errors, assignments are validated, instances are plain data."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)
