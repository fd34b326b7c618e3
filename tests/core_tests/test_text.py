"""core.text: names printed on a terminal keep their letters and lose their control characters."""

import pytest

from core.text import printable


@pytest.mark.parametrize("name, shown", [
    ("walk_01", "walk_01"),
    ("Gehen für Bonn 名前", "Gehen für Bonn 名前"),
    ("walk\x1b[2J", "walk\\x1b[2J"),
    ("two\nlines\r", "two\\nlines\\r"),
    ("tab\tnul\x00del\x7f", "tab\\tnul\\x00del\\x7f"),
    ("c1\x9bcsi", "c1\\x9bcsi"),
])
def test_control_characters_are_escaped_and_letters_kept(name, shown):
    assert printable(name) == shown
    assert printable(shown) == shown
