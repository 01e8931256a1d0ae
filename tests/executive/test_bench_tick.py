"""The tick benchmark runs the default tree held mid-cycle (figures are measured, not asserted)."""
from executive.bench_tick import tick_overhead


def test_tick_overhead_reaches_the_held_stage_and_reports_figures():
    figures = tick_overhead(ticks=50)
    assert figures["held_at"] == "Pick" and figures["n"] == 50 and figures["nodes"] > 20
    assert 0 < figures["median_ms"] <= figures["p90_ms"]


def test_tick_overhead_with_the_console_attached_has_a_page_watching_every_tick():
    figures = tick_overhead(ticks=50, console=True)
    assert figures["held_at"] == "Pick" and figures["n"] == 50
    assert 0 < figures["median_ms"] <= figures["p90_ms"]
