import argparse

import pytest

from agents.cli import integer, number


def test_integer_takes_its_range_and_refuses_the_rest_by_range():
    parse = integer(1, 5)
    assert parse("1") == 1 and parse("5") == 5
    for text in ("0", "6", "2.5", "x", ""):
        with pytest.raises(argparse.ArgumentTypeError, match=r"allowed: an integer in \[1, 5\]"):
            parse(text)


def test_number_takes_its_range_and_refuses_nan_and_the_open_end():
    closed, open_ = number(0.0, 1.0), number(0.0, 10.0, lo_open=True, unit="s")
    assert closed("0") == 0.0 and closed("1") == 1.0 and open_("10") == 10.0
    with pytest.raises(argparse.ArgumentTypeError, match=r"'0'; allowed: \(0, 10\] s"):
        open_("0")
    for text in ("nan", "inf", "-0.1", "1.01", "x"):
        with pytest.raises(argparse.ArgumentTypeError, match=r"allowed: \[0, 1\]"):
            closed(text)


@pytest.mark.parametrize(
    "script, flag, value",
    [
        ("benchmarks/table1.py", "--cases", "0"),
        ("benchmarks/table1.py", "--processes", "0"),
        ("benchmarks/table1.py", "--symmetric-fraction", "2"),
        ("benchmarks/table1.py", "--agents", "1"),
        ("benchmarks/policy_speed.py", "--repeats", "0"),
        ("benchmarks/policy_speed.py", "--rounds", "0"),
        ("benchmarks/orca_speed.py", "--sizes", "0"),
        ("benchmarks/training_speed.py", "--agents", "1"),
        ("examples/compare_policies.py", "--random", "-1"),
        ("benchmarks/norm_tradeoff.py", "--norm-penalties", "0.5"),
        ("benchmarks/norm_tradeoff.py", "--windows", "0"),
        ("benchmarks/norm_tradeoff.py", "--cases", "0"),
    ],
)
def test_the_scripts_refuse_values_out_of_range_by_flag(
    script, flag, value, run_script, monkeypatch, tmp_path
):
    monkeypatch.chdir(tmp_path)  # anything written would land here
    code, err = run_script(script, flag, value)
    assert code == 2
    assert f"error: argument {flag}: '{value}'; allowed: " in err
    assert not any(tmp_path.iterdir())
