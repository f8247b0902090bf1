"""Advice names what its reader can set (issue 23): the argument for a Python caller, the flag on the command line.

Through the command line itself: tests/test_two_step.py (a spurious fixed point: "--method lm" in
what `optcal calibrate` prints) and tests/test_hostile_classes.py (the rehearsal's "lower
--elbow-stiffness"); through Python: the tests of those messages' Python wording.
"""

from __future__ import annotations

from optcal.app.cli import _FLAGS
from optcal.option_words import option, worded_as_flags
from optcal.results.noise_check import CHI2_FAR, noise_check, noise_verdict


def test_an_option_is_an_argument_for_python_and_a_flag_on_the_command_line():
    assert option("method", "lm") == "method='lm'"
    assert option("pool_size") == "pool_size"
    assert option("session", False) == "session=False"
    with worded_as_flags(_FLAGS):
        assert option("method", "lm") == "--method lm"
        assert option("pool_size") == "--pool"
        assert option("session", False) == "optcal plan --no-session"  # a switch: its own flag
        assert option("unchecked", True) == "--unchecked"
        assert option("not_a_flag", 3) == "not_a_flag=3"  # no flag sets it: the argument
    assert option("method", "lm") == "method='lm'"  # the block ends, the words with it


def test_the_same_rule_in_the_words_of_each_reader():
    far_above = noise_check(2.0 * CHI2_FAR, 500)
    python = noise_verdict(far_above, outliers_flagged=True)
    with worded_as_flags(_FLAGS):
        cli = noise_verdict(far_above, outliers_flagged=True)
    assert python.level == cli.level == "warn"
    assert python.actions == ("rerun with loss='huber'",) and cli.actions == ("rerun with --loss huber",)
    assert python.text.replace("loss='huber'", "--loss huber") == cli.text
