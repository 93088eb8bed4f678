"""Parameter-set documents (the contract's JSON) checked and normalised before they are stored."""

from __future__ import annotations

from typing import Any

from refbike.dynamics.parameters import ParameterSet, parameter_set_from_dict

__all__ = ["parse_document", "parse_bicycle_document"]


def parse_document(doc: dict[str, Any]) -> tuple[ParameterSet, dict[str, Any]]:
    """Validate a contract document; returns the set and its normalised document."""
    clean = {k: v for k, v in doc.items() if v is not None}
    params = parameter_set_from_dict(clean)
    return params, params.to_dict()


def parse_bicycle_document(doc: dict[str, Any]) -> tuple[ParameterSet, dict[str, Any], list[dict[str, str]]]:
    """Validate a document to be saved as a bicycle (physically valid, see
    ``refbike.dynamics.physical``); returns the set, its normalised document and the warnings."""
    from refbike.dynamics.physical import check_physical

    params, warnings = check_physical({k: v for k, v in doc.items() if v is not None})
    return params, params.to_dict(), [{"field": w.field, "message": w.message} for w in warnings]
