"""The report's sentence on the dropper positions names a leader only where its interval
stands out of the others' (the catenary Sobol' study's span slopes against its nu)."""

from __future__ import annotations

from uqcat.report.sobol import sentence


def _block(total, total_conf, n_base=8):
    names = [f"dropper={i}" for i in range(1, len(total))] + ["support"]
    return {"first": dict.fromkeys(names, 0.0), "first_conf": dict.fromkeys(names, 0.1),
            "total": dict(zip(names, total, strict=True)),
            "total_conf": dict(zip(names, total_conf, strict=True)), "n_base": n_base}


TYPE = {"first": {"dropper_length": -0.04, "support_height": 0.85},
        "first_conf": {"dropper_length": 0.03, "support_height": 0.02},
        "total": {"dropper_length": 0.16, "support_height": 1.02},
        "total_conf": {"dropper_length": 0.02, "support_height": 0.07}, "n_base": 64}


def test_a_position_leads_only_out_of_the_others_intervals():
    # ss_max of the study: the supports 0.85 +/- 0.29, the next 0.11 +/- 0.06
    slopes = _block([0.11, 0.0, 0.08, 0.85], [0.06, 0.0, 0.04, 0.29])
    text = sentence("ss_max_permille", {"type": TYPE, "dropper": slopes}, None, None)
    assert "by position, support (total 0.85 ± 0.29) leads" in text
    # nu of the study: the largest total 0.27 +/- 0.25 among others up to 0.24 +/- 0.18
    nu = _block([0.20, 0.27, 0.24, 0.23], [0.16, 0.25, 0.18, 0.15])
    text = sentence("nu", {"type": TYPE, "dropper": nu}, None, None)
    assert "too wide to rank the groups (± 0.25 on the largest total, N = 8" in text
    assert "leads" not in text and " lead" not in text
    # two that stand out together
    two = _block([0.5, 0.45, 0.02, 0.01], [0.1, 0.1, 0.02, 0.02])
    assert "dropper=1 (total 0.50 ± 0.10) and dropper=2 (total 0.45 ± 0.10) lead" in sentence(
        "nu", {"type": TYPE, "dropper": two}, None, None)


def test_the_spans_outside_the_window_are_bounded_by_their_totals():
    # nu of the study's span grouping (8 base samples), spans 1-5 and 16-20 outside the
    # window [275, 825] m of 55 m spans: first-order indices as wide as the indices, totals
    # tight where they are small
    total = [0.00, 0.00, 0.02, 0.02, 0.05, 0.10, 0.14, 0.14, 0.20, 0.09, 0.12, 0.14, 0.06,
             0.17, 0.10, 0.01, 0.00, 0.00, 0.00, 0.00]
    conf = [0.00, 0.02, 0.01, 0.02, 0.04, 0.07, 0.09, 0.09, 0.44, 0.07, 0.08, 0.09, 0.08,
            0.09, 0.06, 0.01, 0.00, 0.00, 0.00, 0.00]
    names = [f"span={k}" for k in range(1, 21)]
    span = {"first": dict.fromkeys(names, 0.05), "first_conf": dict.fromkeys(names, 0.2),
            "total": dict(zip(names, total, strict=True)),
            "total_conf": dict(zip(names, conf, strict=True)), "n_base": 8}
    text = sentence("nu", {"type": TYPE, "span": span}, [275.0, 825.0], 55.0)
    assert "outside the measurement window no span's total index reaches above 0.09 (span 5" \
        in text
    # a span inside the window does not count, however large
    span["total_conf"]["span=9"] = 5.0
    assert "above 0.09 (span 5" in sentence("nu", {"type": TYPE, "span": span},
                                             [275.0, 825.0], 55.0)
    # no window stored: nothing said about it
    assert "window" not in sentence("nu", {"type": TYPE, "span": span}, None, None)
