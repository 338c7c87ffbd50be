"""The generated reference pages of docs/ are the code's: topics and every node's parameters."""

import pytest

from pam_joint_control.tooling.reference_tables import DOCS, PAGES, REGENERATE


@pytest.mark.parametrize("name", sorted(PAGES))
def test_reference_page_is_current(name):
    assert (DOCS / name).read_text() == PAGES[name](), f"regenerate: {REGENERATE}"
