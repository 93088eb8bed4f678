"""Parameter-set documents (the contract's JSON) checked and normalised before they are stored."""

from __future__ import annotations

from typing import Any

from refbike.dynamics.parameters import ParameterSet, parameter_set_from_dict

__all__ = ["parse_document"]


def parse_document(doc: dict[str, Any]) -> tuple[ParameterSet, dict[str, Any]]:
    """Validate a contract document; returns the set and its normalised document."""
    clean = {k: v for k, v in doc.items() if v is not None}
    params = parameter_set_from_dict(clean)
    return params, params.to_dict()
