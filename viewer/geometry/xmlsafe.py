"""The XML of COLLADA and 3MF files, checked before any parser sees it.

Neither format needs a DTD, so a document with a DOCTYPE or ENTITY declaration is refused
outright: with no declaration there is no entity to expand (billion laughs) and no external
entity or DTD to fetch (XXE), whatever libxml2 the process holds (Mesa's libLLVM loads the
system's into the global symbol scope, and lxml imported after an EGL context binds to it)
and whatever options the reader (pycollada: `huge_tree=True`) parses with. The check runs on
the text as decoded from its encoding (BOM, UTF-16/32 without BOM, the declaration's
`encoding=`), and a document not in UTF-8 is handed on re-encoded as UTF-8, so the parser
reads exactly the characters that were checked.
"""

from __future__ import annotations

import codecs
import re

from viewer.errors import MeshError

# "<!DOCTYPE" or "<!ENTITY" anywhere (a comment or CDATA holding one is refused too: no real
# COLLADA or 3MF file writes one, and the rule is simplest to hold when it has no exception).
_PATTERN = r"<!\s*(?:DOCTYPE|ENTITY)"
_DECLARATION = re.compile(_PATTERN, re.IGNORECASE)
DECLARATION_BYTES = re.compile(_PATTERN.encode(), re.IGNORECASE)  # collada_pose.py's too
_XML_DECL = re.compile(r"^\ufeff?<\?xml[^>]*\?>")
_ENCODING = re.compile(rb"\bencoding\s*=\s*(?:\"([^\"]*)\"|'([^']*)')")
# Byte order marks, longest first (UTF-32 LE starts as UTF-16 LE does).
_BOMS = (
    (codecs.BOM_UTF32_LE, "utf-32-le"),
    (codecs.BOM_UTF32_BE, "utf-32-be"),
    (codecs.BOM_UTF8, "utf-8"),
    (codecs.BOM_UTF16_LE, "utf-16-le"),
    (codecs.BOM_UTF16_BE, "utf-16-be"),
)
# "<?" or "<" as the XML spec's appendix F detects them without a BOM.
_SIGNATURES = (
    (b"\x00\x00\x00\x3c", "utf-32-be"),
    (b"\x3c\x00\x00\x00", "utf-32-le"),
    (b"\x00\x3c\x00\x3f", "utf-16-be"),
    (b"\x3c\x00\x3f\x00", "utf-16-le"),
    (b"\x4c\x6f\xa7\x94", "cp500"),  # EBCDIC "<?xm"
)
_UTF8 = {"utf-8", "utf8", "utf_8"}


def _encoding(data: bytes, where: str) -> tuple[str, int]:
    """The document's encoding and how many bytes precede the text in it (a BOM, or an
    ASCII declaration of another encoding); 0 for UTF-8 without a BOM."""
    for bom, name in _BOMS:
        if data.startswith(bom):
            return name, len(bom)
    for sig, name in _SIGNATURES:
        if data.startswith(sig):
            return name, 0
    if not data.startswith(b"<?xml"):
        return "utf-8", 0
    decl = data[: data.find(b">") + 1] or data  # the whole declaration, however long
    m = _ENCODING.search(decl)
    if m is None:
        if b"encoding" in decl:  # written some way the parser may still read: not guessed
            raise MeshError(f"{where}: XML whose declared encoding cannot be read; re-export it")
        return "utf-8", 0
    declared = (m.group(1) or m.group(2) or b"").decode("latin-1")
    try:
        name = codecs.lookup(declared).name
    except LookupError:
        raise MeshError(
            f"{where}: XML in an unknown encoding {declared!r}; re-export it as UTF-8"
        ) from None
    # The declaration was read as ASCII bytes: the declared encoding applies after it, as
    # the parser switches there (the declaration itself is replaced by ours).
    return (name, 0) if name in _UTF8 else (name, len(decl))


def safe_xml(data: bytes, where: str) -> bytes:
    """`data` as UTF-8 XML bytes with no DTD; MeshError (one line) if it declares one.

    UTF-8 documents come back as they are (no copy); others decoded, checked and re-encoded."""
    name, skip = _encoding(data, where)
    if name in _UTF8 and skip == 0:
        if DECLARATION_BYTES.search(data):
            raise _refused(where)
        return data
    try:
        text = data[skip:].decode(name)
    except (UnicodeDecodeError, LookupError) as e:
        reason = getattr(e, "reason", str(e))
        raise MeshError(
            f"{where}: XML that is not valid {name.upper()} ({reason}); re-export it"
        ) from None
    if _DECLARATION.search(text):
        raise _refused(where)
    text = _XML_DECL.sub("", text, count=1).lstrip("\ufeff")
    return b'<?xml version="1.0" encoding="UTF-8"?>' + text.encode("utf-8", "surrogatepass")


def _refused(where: str) -> MeshError:
    return MeshError(
        f"{where}: XML with a DOCTYPE or ENTITY declaration (a DTD, which COLLADA and 3MF "
        "never need); refused unread, so no entity is expanded and nothing external is fetched"
    )


def parser_options(huge_tree: bool) -> dict[str, bool]:
    """lxml's options (XMLParser, iterparse) that resolve no entity, load no DTD and fetch
    nothing: a second guard behind `safe_xml`, the one source of them."""
    return {
        "resolve_entities": False,
        "no_network": True,
        "load_dtd": False,
        "dtd_validation": False,
        "attribute_defaults": False,
        "huge_tree": huge_tree,
    }


def safe_parser():  # noqa: ANN201 (lxml is optional: its type is not imported here)
    """An lxml parser with `parser_options`; `huge_tree` stays on, as COLLADA's float arrays
    need it."""
    from lxml import etree

    return etree.XMLParser(**parser_options(huge_tree=True))
