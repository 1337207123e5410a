"""Text that enters an export's files, escaped by construction: one function per language.

Names in an export come from its configuration (a ``[[schedule]] label``, a
``[sets."NAME"]`` key, ``[model] states``) and may hold anything. Every string
written into a generated C source or header, the ``Makefile`` or the
``README.md`` passes exactly one of these functions (numbers are printed by
the generators themselves):

- :func:`c_comment`: the inside of a ``/* ... */`` comment. Only a fixed set
  of printable ASCII characters is kept; everything else, ``*``, ``/``,
  ``\\``, ``?`` (trigraphs), ``%`` and every control or non-ASCII character
  included, becomes ``%HH`` per UTF-8 byte. The result cannot close the
  comment, splice a line or start a new one.
- :func:`c_string`: a whole C string literal (quotes included) whose bytes are
  the text's UTF-8 bytes; everything outside printable ASCII, and ``"``,
  ``\\`` and ``?``, is a three-digit octal escape.
- :func:`make_comment`: the text of one ``# ...`` Makefile comment line, with
  the same kept characters as :func:`c_comment` (no ``\\`` that would continue
  the comment onto the next line, no ``$``, no newline).
- :func:`terminal`: one line the CLI prints (controls, ``ESC`` included, as ``U+XXXX``).
- :func:`markdown`: inline Markdown text (a heading, a paragraph, a table
  cell): ASCII punctuation that Markdown or HTML reads is backslash-escaped
  (``_`` between two letters or digits is left, it never marks emphasis there),
  control, format and line-separator characters are written as ``U+XXXX``.
"""

from __future__ import annotations

import string
import unicodedata

#: characters :func:`c_comment` and :func:`make_comment` keep as they are
PLAIN = frozenset(string.ascii_letters + string.digits + " _-.,:;=+()[]{}<>@~^'!&|")
#: ASCII punctuation :func:`markdown` escapes with a backslash
MARKDOWN_SPECIAL = frozenset("\\`*_{}[]<>#!|~&$")
#: characters :func:`c_string` writes as they are (printable ASCII but ``"``, ``\\``, ``?``)
C_LITERAL = frozenset(chr(c) for c in range(0x20, 0x7F)) - frozenset('"\\?')


def _percent(text: str) -> str:
    return "".join(ch if ch in PLAIN else "".join(f"%{b:02X}" for b in
                                                  ch.encode("utf-8", "surrogatepass"))
                   for ch in str(text))


def c_comment(text: str) -> str:
    """``text`` for the inside of a C ``/* ... */`` comment (module docstring)."""
    return _percent(text)


def make_comment(text: str) -> str:
    """``text`` for one Makefile comment line after ``#`` (module docstring)."""
    return _percent(text)


def c_string(text: str) -> str:
    """``text`` as a complete C string literal, quotes included (module docstring)."""
    body = "".join(ch if ch in C_LITERAL else "".join(f"\\{b:03o}" for b in
                                                      ch.encode("utf-8", "surrogatepass"))
                   for ch in str(text))
    return f'"{body}"'


def markdown(text: str) -> str:
    """``text`` as inline Markdown that renders as the text itself (module docstring)."""
    text = str(text)
    out = []
    for i, ch in enumerate(text):
        if ch == "_" and 0 < i < len(text) - 1 and text[i - 1].isalnum() \
                and text[i + 1].isalnum():
            out.append(ch)  # inside a word (alpha_implicit) it never marks emphasis
        elif ch in MARKDOWN_SPECIAL:
            out.append("\\" + ch)
        else:
            out.append(_visible(ch))
    return "".join(out)


def _visible(ch: str) -> str:
    if ch == " " or unicodedata.category(ch)[0] not in "CZ":
        return ch
    return f"U+{ord(ch):04X}"  # controls (newline, NUL, ESC), format (bidi overrides), separators


def terminal(text: str) -> str:
    """``text`` for one line on a terminal: control, format and separator characters as
    ``U+XXXX`` (no escape sequence, no line break reaches the terminal)."""
    return "".join(_visible(ch) for ch in str(text))
