"""The paper-literal reward must fail the small reaching test (``test_learn_reaching.py``; a
file of its own so that ``--dist loadfile`` trains the two at once): exp(-d) in metres, WR in
raw Mbps and no shaping give the learner no signal (strict xfail: the test breaks if the
literal reward ever passes the margin)."""

from __future__ import annotations

import pytest

import test_learn_reaching as reaching


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the literal reward gives no signal")
def test_ddqn_reaches_targets_with_the_paper_literal_reward(tmp_path):
    reaching.check_ddqn_reaches_targets(tmp_path, "paper_literal")
