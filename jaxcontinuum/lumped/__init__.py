"""Lumped spring/disc chains: the TakoBot wire-driven robot with sliding discs (seed 000)."""

from ._takobot import (
    stability as stability,
    STATUS_DISC_PAST_ROD_END as STATUS_DISC_PAST_ROD_END,
    status_message as status_message,
    STATUS_SPRING_SOLID as STATUS_SPRING_SOLID,
    STATUS_WIRE_SLACK as STATUS_WIRE_SLACK,
    TakoBot as TakoBot,
    TakoBotOutputs as TakoBotOutputs,
)
from ._wires import WIRE_NAMES as WIRE_NAMES
