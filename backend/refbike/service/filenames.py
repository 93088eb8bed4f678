"""File names from uploads, and the ``Content-Disposition`` header that hands them back.

An uploaded name is the client's: it may carry folders (``../../x``, ``C:\\x``), decomposed
Unicode, control characters (LF splits a header, NUL cannot be stored in PostgreSQL text) or
bidirectional overrides that disguise an extension. Names are normalised to NFC with their folder
parts dropped, and refused (422 naming ``file``) when they hold control characters. Downloads send
an ASCII ``filename`` for old clients and the exact name as RFC 5987 ``filename*``.
"""

from __future__ import annotations

import unicodedata
from urllib.parse import quote

from refbike.service.problems import Problem

__all__ = ["MAX_FILENAME_CHARS", "clean_filename", "content_disposition", "unsafe_character"]

MAX_FILENAME_CHARS = 255
#: format characters that reorder or hide text (bidirectional embeddings, overrides, isolates, marks)
_BIDI = frozenset("\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069")


def unsafe_character(text: str) -> str | None:
    """The first control, surrogate, line-separator or bidi-override character of ``text`` (as
    ``U+XXXX``), or None."""
    for ch in text:
        if ch in _BIDI or unicodedata.category(ch) in ("Cc", "Cs", "Zl", "Zp"):
            return f"U+{ord(ch):04X}"
    return None


def clean_filename(name: str | None, default: str = "upload.log", field: str = "file") -> str:
    """The stored form of an uploaded file name: NFC, without folder parts, at most 255 characters.

    Raises
    ------
    Problem
        422 naming ``field`` if the name holds a control character, or is nothing but dots.
    """
    if not name:
        return default
    bad = unsafe_character(name)
    if bad is not None:
        raise Problem(422, "Invalid file name", f"the file name contains the control character {bad}", field)
    base = unicodedata.normalize("NFC", name).replace("\\", "/").rsplit("/", 1)[-1].strip()
    if not base:
        return default
    if set(base) == {"."}:
        raise Problem(422, "Invalid file name", f"{base!r} is not a file name", field)
    if len(base) > MAX_FILENAME_CHARS:
        stem, dot, ext = base.rpartition(".")
        keep = ext if dot and len(ext) <= 16 else ""
        base = (base[: MAX_FILENAME_CHARS - len(keep) - 1] + "." + keep) if keep else base[:MAX_FILENAME_CHARS]
    return base


def content_disposition(filename: str, disposition: str = "attachment") -> str:
    """``attachment; filename="<ASCII>"; filename*=UTF-8''<percent-encoded>`` for any stored name.

    Names stored before they were cleaned (with LF, NUL, quotes) still give a valid header: the
    ASCII form replaces every character outside printable ASCII, quotes and backslashes with ``_``.
    """
    ascii_name = "".join(c if 0x20 <= ord(c) < 0x7F and c not in '"\\' else "_" for c in filename) or "download"
    return f"{disposition}; filename=\"{ascii_name}\"; filename*=UTF-8''{quote(filename, safe='')}"
