"""Text as Windows tools write it: byte-order marks and CRLF line ends, read like plain text.

Every text file the user names (OBJ, ASCII STL, ASCII PLY, OFF, MEDIT, a
``.tgf`` or ``handles.json``) goes through this module before it is parsed:

* a UTF-8 byte-order mark (``EF BB BF``, what Notepad and several exporters
  write) is dropped; a UTF-16 file (``FF FE`` / ``FE FF``) is decoded as such;
* CRLF and lone CR line ends become ``\\n``.

Without it the mark glues itself to the first token (``\\ufeffv 0 0 0`` is not a
vertex line, so every face index is off by one) and ``json`` refuses the file.
"""

from __future__ import annotations

import codecs
from pathlib import Path

UTF8_BOM = codecs.BOM_UTF8
UTF16_BOMS = (codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)


def normalise_newlines(text: str) -> str:
    """CRLF and lone CR as ``\\n``."""
    return text.replace("\r\n", "\n").replace("\r", "\n") if "\r" in text else text


def decode(data: bytes, *, errors: str = "replace") -> str:
    """Text of a file's bytes: byte-order mark removed, line ends normalised.

    >>> decode(b"\\xef\\xbb\\xbfv 0 0 0\\r\\nv 1 0 0\\r\\n")
    'v 0 0 0\\nv 1 0 0\\n'
    """
    if data.startswith(UTF8_BOM):
        text = data[len(UTF8_BOM):].decode("utf-8", errors=errors)
    elif data.startswith(UTF16_BOMS):
        text = data.decode("utf-16", errors=errors)
    else:
        text = data.decode("utf-8", errors=errors)
    return normalise_newlines(text.lstrip("\ufeff"))


def is_utf16(data: bytes) -> bool:
    """True for a file that starts with a UTF-16 byte-order mark (text, despite its zero bytes)."""
    return data.startswith(UTF16_BOMS)


def read_text(path: str | Path) -> str:
    """A text file's contents as :func:`decode` reads them (strict UTF-8: bad bytes raise)."""
    return decode(Path(path).read_bytes(), errors="strict")


def without_bom(data: bytes) -> bytes:
    """The bytes after a UTF-8 byte-order mark (for formats parsed as bytes, e.g. PLY)."""
    return data[len(UTF8_BOM):] if data.startswith(UTF8_BOM) else data


def ascii_ply(data: bytes) -> bytes:
    """An ASCII PLY file's bytes with no byte-order mark and ``\\n`` line ends; a
    binary PLY is returned as it is (after the mark), its payload untouched."""
    data = without_bom(data)
    header_end = data.find(b"end_header")
    header = data[: header_end if header_end >= 0 else 1024]
    if b"format ascii" not in header:
        return data
    return data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
