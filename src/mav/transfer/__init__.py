"""mav transfer: fly mav's controllers in a 6-DoF flight model (JSBSim) behind an autopilot
(docs/model.md §13).

``fdm`` wraps JSBSim (mav's own airframe ``mav_wing`` or any JSBSim model), ``autopilot`` holds
airspeed and tracks commanded turn rate and climb, ``mapping`` turns a network's rotation outputs
into the autopilot's commands, ``epoch`` flies one epoch of one MAV (static or evasive target), ``team`` one team epoch. Imports only mav.shared,
numpy and jsbsim.
"""

from mav.transfer.autopilot import Autopilot, AutopilotCommand
from mav.transfer.config import AutopilotConfig, Endings, FdmConfig, Units
from mav.transfer.epoch import ENDINGS, EpochResult, fly_epoch
from mav.transfer.fdm import Flight, TransferError
from mav.transfer.mapping import Rotations, command_from_outputs, fly_tick
from mav.transfer.team import TeamEpochResult, fly_team_epoch, matched_units

__all__ = ["ENDINGS", "Autopilot", "AutopilotCommand", "AutopilotConfig", "Endings", "EpochResult", "FdmConfig",
           "Flight", "Rotations", "TeamEpochResult", "TransferError", "Units", "command_from_outputs", "fly_epoch", "fly_team_epoch",
           "fly_tick", "matched_units"]
