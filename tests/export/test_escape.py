"""Text from a config enters an export's files only escaped: C comments, C strings, Make, Markdown.

Random text (with ``*/``, newlines, backslashes, quotes, ``$``, backticks, NUL,
trigraphs and non-ASCII) goes through each escaper; the results are checked
for what could leave the comment, literal or line, and a C program holding
the escaped text in a comment and a literal is compiled and run: the literal
holds exactly the text's UTF-8 bytes and the code around the comment is intact.
"""

from __future__ import annotations

import subprocess

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hcmpc.compilation import find_compiler
from hcmpc.export.escape import PLAIN, c_comment, c_string, make_comment, markdown, terminal

#: the characters that have broken generated text before, mixed into random text
HOSTILE = ["*/", "/*", "\n", "\r", "\\", '"', "'", "$", "`", "\x00", "??/", "|", "#", "<", ">",
           "\u202e", "\u2028", "é", "ü", "\U0001f600", "%", "*", "/", "?", "\t", "{", "}"]
TEXT = st.lists(st.one_of(st.sampled_from(HOSTILE), st.text(max_size=8)), max_size=12).map("".join)


@given(TEXT)
def test_c_comment_keeps_plain_characters_only(text):
    out = c_comment(text)
    assert set(out) <= PLAIN | set("%0123456789ABCDEF")
    assert "*/" not in out and "/*" not in out and "\\" not in out and "??" not in out
    assert "\n" not in out and "\x00" not in out


@given(TEXT)
def test_make_comment_is_one_line_without_backslash_or_dollar(text):
    out = make_comment(text)
    assert "\n" not in out and "\r" not in out and "\\" not in out and "$" not in out


@given(TEXT)
def test_c_string_is_one_literal_of_plain_ascii(text):
    out = c_string(text)
    assert out.startswith('"') and out.endswith('"')
    body = out[1:-1]
    assert all(0x20 <= ord(ch) < 0x7F for ch in body)
    assert '"' not in body.replace('\\"', "") and "??" not in body
    # every backslash starts a three-digit octal escape
    i = 0
    while (i := body.find("\\", i)) >= 0:
        assert body[i + 1 : i + 4].isdigit() and set(body[i + 1 : i + 4]) <= set("01234567")
        i += 4


@given(TEXT)
def test_markdown_is_one_line_with_the_active_characters_escaped(text):
    out = markdown(text)
    assert "\n" not in out and "\r" not in out and "\x00" not in out and "\u202e" not in out
    for ch in "`|<>[]":  # code spans, table cells, HTML, links: each preceded by a backslash
        assert out.count(ch) == out.count("\\" + ch)


@given(st.one_of(TEXT, st.text().map(lambda t: t + "\x1b[2J\x07")))
def test_terminal_text_has_no_control_or_format_character(text):
    import unicodedata

    out = terminal(text)
    assert all(ch == " " or unicodedata.category(ch)[0] not in "CZ" for ch in out)
    assert "\x1b" not in out and "\n" not in out


def _program(texts: list[str]) -> str:
    lines = ["#include <stdio.h>", "#include <string.h>"]
    for i, text in enumerate(texts):
        lines.append(f"/* {c_comment(text)} */ static const char S{i}[] = {c_string(text)};")
    lines.append("int main(void) {")
    for i in range(len(texts)):
        lines.append(f"    fwrite(S{i}, 1, sizeof S{i} - 1, stdout); fputc(0xff, stdout);")
    lines.append("    return 42; }")
    return "\n".join(lines) + "\n"


@pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(TEXT, min_size=1, max_size=8))
def test_escaped_text_compiles_and_round_trips_through_c(tmp_path, texts):
    source = tmp_path / "t.c"
    source.write_text(_program(texts), encoding="ascii")  # escaped text is plain ASCII
    binary = tmp_path / "t"
    subprocess.run([find_compiler(), "-std=c99", "-Wall", "-Werror", "-Wno-unused-const-variable",
                    "-o", str(binary), str(source)], check=True, capture_output=True)
    run = subprocess.run([str(binary)], capture_output=True, check=False)
    assert run.returncode == 42  # main survived every comment
    parts = run.stdout.split(b"\xff")[:-1]
    assert parts == [t.encode("utf-8", "surrogatepass") for t in texts]
