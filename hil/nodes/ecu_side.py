"""The ECU half of the closed loop, shared by `hil sim` and the brake-ECU node.

:class:`EcuSide` owns the controller state and its sampled view of the inputs. This module
never imports the plant's dynamics (the controller may use the plant's pure model functions
with its own parameter copy, see controller/params.py).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from controller.brake_controller import ControllerOutput, ControllerState, Measurements, step as controller_step
from controller.params import ControllerParams


@dataclass
class EcuSide:
    """Controller state plus its sampled view of the inputs."""

    params: ControllerParams
    state: ControllerState = field(default_factory=ControllerState)
    view: dict[str, float] = field(default_factory=dict)

    def update_inputs(self, values: dict[str, float]) -> None:
        self.view.update(values)

    def measurements(self) -> Measurements:
        return Measurements(**self.view)

    def tick(self) -> ControllerOutput:
        output, self.state = controller_step(self.measurements(), self.state, self.params)
        return output



def controller_trace_columns(command: ControllerOutput) -> dict[str, float]:
    """The controller-side trace.csv columns of one tick (see hil.run.runlog.TRACE_COLUMNS)."""
    return {
        "slip_ref_front": command.slip_ref_front,
        "slip_ref_rear": command.slip_ref_rear,
        "sliding_front": command.sliding_front,
        "sliding_rear": command.sliding_rear,
        "u_smc_x_front_nm": command.u_state_front_nm,
        "u_smc_x_rear_nm": command.u_state_rear_nm,
        "u_smc_s_front_nm": command.u_sliding_front_nm,
        "u_smc_s_rear_nm": command.u_sliding_rear_nm,
        "torque_net_front_nm": command.net_torque_front_nm,
        "torque_net_rear_nm": command.net_torque_rear_nm,
        "mode": float(int(command.mode)),
    }
