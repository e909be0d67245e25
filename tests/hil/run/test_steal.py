"""hil.run.steal: the machine's steal time from /proc/stat, and over an interval."""
from __future__ import annotations

import os

from hil.run.steal import StealMeter, read_cpu_times

HZ = os.sysconf("SC_CLK_TCK")


def _stat(path, user, steal, idle=1000):
    # the kernel's order: user nice system idle iowait irq softirq steal guest guest_nice
    path.write_text(f"cpu  {user} 0 50 {idle} 0 0 0 {steal} 0 0\ncpu0 {user} 0 50 {idle} 0 0 0 {steal} 0 0\n"
                    "intr 12345\n")


def test_steal_and_total_come_from_the_cpu_line_in_user_hz(tmp_path):
    stat = tmp_path / "stat"
    _stat(stat, user=200, steal=30)
    steal_s, total_s = read_cpu_times(str(stat))
    assert steal_s == 30 / HZ
    assert total_s == (200 + 50 + 1000 + 30) / HZ


def test_a_stat_without_a_steal_column_or_unreadable_gives_none(tmp_path):
    old = tmp_path / "old"
    old.write_text("cpu  200 0 50 1000 0 0 0\n")          # a kernel before the steal column
    assert read_cpu_times(str(old)) is None
    garbled = tmp_path / "garbled"
    garbled.write_text("cpu  200 0 50 x 0 0 0 3\n")
    assert read_cpu_times(str(garbled)) is None
    assert read_cpu_times(str(tmp_path / "absent")) is None
    assert StealMeter(str(tmp_path / "absent")).stop() is None


def test_the_meter_gives_the_steal_of_its_interval_and_its_share_of_the_cpu_time(tmp_path):
    stat = tmp_path / "stat"
    _stat(stat, user=200, steal=30)
    meter = StealMeter(str(stat))
    _stat(stat, user=260, steal=70, idle=1100)            # 40 ticks stolen of 200 ticks of CPU time
    record = meter.stop()
    assert record["steal_ms"] == round(40 / HZ * 1e3, 3)
    assert record["cpu_s"] == round(200 / HZ, 3)
    assert record["share"] == 0.2
    assert record["wall_s"] >= 0.0


def test_this_machine_reads_a_steal_that_never_runs_backwards():
    first = read_cpu_times()
    if first is None:
        return   # no steal column here: the record is absent, as tested above
    record = StealMeter().stop()
    assert record is not None and record["steal_ms"] >= 0.0 and 0.0 <= record["share"] <= 1.0
