"""Test your own controller with pytest: the rig as a fixture, and assertions that explain themselves.

Installed with the package as the pytest plugin ``brake_hil`` (entry point ``pytest11``), so any
test suite gets the fixture ``hil_rig`` without a conftest::

    from hil.testing import assert_stable, assert_stops_within

    def test_my_law_stops_on_wet(hil_rig):
        result = hil_rig.run("emergency", controller="mypkg.ctl:make", surface="wet")
        assert_stops_within(result, 1.02)
        assert_stable(result)

``hil_rig.run(scenario, controller=None, **options)`` returns the run's
:class:`hil.run.result.RunResult` (``options``: the :class:`hil.run.config.RunConfig` fields,
``surface``, ``seed``, ``disturbance_nm``, ``noise``, ``bus``, ``clock``, ``time_scale``, ...;
default lockstep on python-can's ``virtual`` bus, or the bus of ``--hil-bus``). ``controller`` is a
spec (``"proposed"``, ``"mypkg.ctl:make"``, an entry point name) or the factory itself. Every run
gets a run folder (``--hil-keep-runs DIR`` keeps them there, with their reports). The assertions
fail with the run folder and the run's key figures.
"""
from hil.testing.asserts import (HilAssertionError, assert_no_controller_faults, assert_no_friction, assert_stable,
                                 assert_stops_within)
from hil.testing.rig import HilRig

__all__ = ["HilRig", "HilAssertionError", "assert_stops_within", "assert_stable", "assert_no_friction",
           "assert_no_controller_faults"]
